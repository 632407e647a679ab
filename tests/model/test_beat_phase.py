"""The beat-phase features of the music embedding and the model options that use them."""

import math

import pytest
import torch

from troupe.config import ModelConfig, TrainConfig, preset
from troupe.errors import TroupeError
from troupe.model.layers import beat_phase_features
from troupe.model.pdvae import PDVAE
from troupe.music.audio import FEATURE_SLICES
from troupe.train.trainer import lr_factor


def _beats(t, frames):
    b = torch.zeros(t)
    b[list(frames)] = 1.0
    return b


def _phi(feats):
    """Beat phase in [0, 1) back from the (sin, cos) of one cycle per beat."""
    return torch.remainder(torch.atan2(feats[..., 0], feats[..., 1]) / (2 * math.pi), 1.0)


def test_beat_phase_is_zero_on_beats_and_rises_linearly_between_them():
    f = beat_phase_features(_beats(60, [10, 20, 40]))
    assert f.shape == (60, 4)
    phi = _phi(f)
    for b in (10, 20, 40):
        assert phi[b].item() == pytest.approx(0.0, abs=1e-6) or phi[b].item() == pytest.approx(1.0, abs=1e-6)
    assert phi[15].item() == pytest.approx(0.5, abs=1e-6)  # half way between beats 10 and 20
    assert phi[25].item() == pytest.approx(0.25, abs=1e-6)  # a quarter of the 20-frame interval 20..40
    # the second pair is the doubled angle
    torch.testing.assert_close(f[:, 2], torch.sin(4 * math.pi * phi), atol=1e-5, rtol=0)
    torch.testing.assert_close(f[:, 3], torch.cos(4 * math.pi * phi), atol=1e-5, rtol=0)


def test_beat_phase_extrapolates_outside_the_beats_and_is_zero_without_beats():
    f = beat_phase_features(_beats(60, [10, 20, 30]))  # mean interval 10
    phi = _phi(f)
    assert phi[5].item() == pytest.approx(0.5, abs=1e-6)  # before the first beat
    assert phi[35].item() == pytest.approx(0.5, abs=1e-6)  # after the last
    assert _phi(beat_phase_features(_beats(40, [20])))[20 + 15 // 2].item() == pytest.approx(7 / 15, abs=1e-6)
    assert torch.equal(beat_phase_features(torch.zeros(2, 30)), torch.zeros(2, 30, 4))


def test_overlapping_windows_agree_on_the_beat_phase():
    beats = _beats(200, range(7, 200, 14))
    whole = beat_phase_features(beats)
    for start in (0, 30, 60, 80):
        part = beat_phase_features(beats[start:start + 120])
        torch.testing.assert_close(part, whole[start:start + 120], atol=1e-5, rtol=0)


def test_the_beat_phase_reaches_the_music_embedding_only_with_beat_phase():
    """Moving the beats changes the embedding through the beat projection alone when the plain
    projection of the beat column is zeroed: with beat_phase it changes, without it does not."""
    cfg = preset("tiny").model
    assert cfg.beat_phase and cfg.quadrature
    torch.manual_seed(0)
    music = torch.randn(2, cfg.window, cfg.music_dim)
    music[..., FEATURE_SLICES["beats"]] = 0.0
    music[:, ::15, FEATURE_SLICES["beats"]] = 1.0
    moved = music.clone()
    moved[..., FEATURE_SLICES["beats"]] = 0.0
    moved[:, 5::15, FEATURE_SLICES["beats"]] = 1.0
    for flag in (True, False):
        model = PDVAE(ModelConfig(**{**cfg.__dict__, "beat_phase": flag})).eval()
        model.music_norm.fit(music.reshape(-1, cfg.music_dim))
        with torch.no_grad():
            model.music.proj.weight[:, FEATURE_SLICES["beats"]] = 0.0
            change = (model.embed_music(music) - model.embed_music(moved)).abs().max().item()
        assert (change > 1e-3) if flag else (change == 0.0)


def test_checkpoint_configs_without_the_new_keys_build_the_paper_architecture():
    old = preset("tiny").to_dict()
    del old["model"]["quadrature"], old["model"]["beat_phase"]
    del old["optim"]["schedule"], old["optim"]["warmup_steps"], old["optim"]["min_lr_fraction"]
    cfg = TrainConfig.from_dict(old)
    assert not cfg.model.quadrature and not cfg.model.beat_phase and cfg.optim.schedule == "constant"
    model = PDVAE(cfg.model)
    assert model.decoder.curve_in.in_features == cfg.model.phase_channels
    assert PDVAE(preset("tiny").model).decoder.curve_in.in_features == 2 * cfg.model.phase_channels
    assert not preset("paper").model.quadrature  # the paper preset stays the paper's architecture


def test_learning_rate_schedule():
    assert lr_factor(0, "constant", 0, 100, 0.1) == 1.0
    assert lr_factor(4, "cosine", 10, 100, 0.1) == pytest.approx(0.5)
    assert lr_factor(10, "cosine", 10, 100, 0.1) == pytest.approx(1.0)
    assert lr_factor(55, "cosine", 10, 100, 0.1) == pytest.approx(0.55)
    assert lr_factor(100, "cosine", 10, 100, 0.1) == pytest.approx(0.1)
    assert lr_factor(500, "cosine", 10, 100, 0.1) == pytest.approx(0.1)
    steps = [lr_factor(s, "cosine", 10, 100, 0.1) for s in range(10, 101)]
    assert all(a >= b for a, b in zip(steps, steps[1:]))
    with pytest.raises(TroupeError, match="unknown learning-rate schedule 'linear'"):
        lr_factor(0, "linear", 0, 100, 0.1)
