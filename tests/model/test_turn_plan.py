"""The turn plan (ModelConfig.turn_plan): heading, half-turns and bins, the decoder's plan input, the
prior's turn head and its loss term, and generation handing each window the heading it was left at."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.config import preset
from troupe.model import turns
from troupe.model.losses import pdvae_loss
from troupe.model.pdvae import PDVAE
from troupe.motion import MotionLayout

TINY = preset("tiny")
SMALL = dataclasses.replace(TINY.model, window=32, conv_kernel=7, width=32, ff=64, phase_channels=8)


def _yaw_rot6d(yaw: torch.Tensor) -> torch.Tensor:
    """Headings (...) -> 6D rotations (..., 6) of a pure turn about the vertical axis."""
    aa = torch.zeros(*yaw.shape, 3)
    aa[..., 1] = yaw
    return skeleton.matrix_to_6d(skeleton.axis_angle_to_matrix(aa))


def test_heading_unwraps_a_spin_and_halves_split_the_turn():
    t = 40
    yaw = torch.linspace(0.0, 3 * math.pi, t) + 0.3  # one and a half turns, counter-clockwise
    heading = turns.unwrapped_heading(_yaw_rot6d(yaw))
    torch.testing.assert_close(heading, yaw, atol=1e-4, rtol=0)
    halves = turns.half_turns(heading)
    torch.testing.assert_close(halves.sum(), torch.tensor(3 * math.pi), atol=1e-4, rtol=0)
    torch.testing.assert_close(halves[0], yaw[t // 2] - yaw[0], atol=1e-4, rtol=0)


def test_bins_round_to_45_degrees_and_clamp():
    deg = torch.tensor([0.0, 20.0, 25.0, -90.0, 180.0, 360.0, -2000.0])
    bins = turns.turn_bins(torch.deg2rad(deg))
    assert bins.tolist() == [16, 16, 17, 14, 20, 24, 0]
    assert turns.NUM_TURN_BINS == 33
    back = torch.rad2deg(turns.bin_turns(bins))
    assert back.tolist() == pytest.approx([0.0, 0.0, 45.0, -90.0, 180.0, 360.0, -720.0], abs=1e-4)


def test_window_turns_take_segments_in_proportion():
    seg = torch.tensor([[1.0, 2.0, 4.0, 8.0]])
    hop = 10
    torch.testing.assert_close(turns.window_turns(seg, 10, hop), torch.tensor([[2.0, 4.0]]))  # on the grid
    # starting 3 frames into segment 1: 0.7 of it and 0.3 of segment 2, then 0.7 of 2 and 0.3 of 3
    torch.testing.assert_close(turns.window_turns(seg, 13, hop), torch.tensor([[0.7 * 2 + 0.3 * 4, 0.7 * 4 + 0.3 * 8]]))
    assert turns.segments_of(10, 20, hop) == [(1, 0), (2, 1)]
    assert turns.segments_of(13, 20, hop) == [(1, 0), (2, 1), (3, 1)]  # segment 2: 3 frames in half 0, 7 in 1


def test_plan_features_layout():
    f = turns.plan_features(torch.tensor([math.pi / 2]), torch.tensor([[math.pi, -2 * math.pi]]))
    torch.testing.assert_close(f, torch.tensor([[1.0, 0.0, 1.0, -2.0]]), atol=1e-6, rtol=0)


def _batch(cfg, b=2, m=3, seed=0):
    g = torch.Generator().manual_seed(seed)
    t = cfg.window
    poses = torch.randn(b, m, t, 72, generator=g) * 0.2
    poses[..., :3] = 0.0
    yaw = torch.linspace(0, math.pi, t).expand(b, m, t)  # everyone turns half a turn over the window
    poses[..., 1] = yaw
    trans = torch.randn(b, m, t, 3, generator=g) * 0.05 + torch.tensor([0.0, 0.95, 0.0])
    motion = MotionLayout(fps=cfg.fps).pack(poses, trans)
    music = torch.randn(b, t, cfg.music_dim, generator=g)
    return motion, music


def test_a_fresh_plan_input_leaves_the_decoder_as_it_was():
    """The plan projection starts at zero: the same weights decode the same with and without it."""
    torch.manual_seed(0)
    plain = PDVAE(SMALL).eval()
    planned = PDVAE(dataclasses.replace(SMALL, turn_plan=True)).eval()
    missing, unexpected = planned.load_state_dict(plain.state_dict(), strict=False)
    assert not unexpected and missing and all(k.startswith(("decoder.plan_in", "prior.turn_head")) for k in missing)
    motion, music = _batch(SMALL)
    with torch.no_grad():
        a = plain(motion, music).recon
        b = planned(motion, music).recon
    torch.testing.assert_close(a, b, atol=1e-5, rtol=1e-5)
    # once trained (here: set), the plan changes the decoding
    with torch.no_grad():
        planned.decoder.plan_in.weight.normal_(0.0, 0.5)
        assert (planned(motion, music).recon - a).abs().max() > 1e-3


def test_turn_plan_loss_is_the_cross_entropy_of_the_datas_bins():
    model = PDVAE(dataclasses.replace(SMALL, turn_plan=True)).train()
    motion, music = _batch(SMALL)
    mask = torch.tensor([[True, True, False], [True, True, True]])
    out = model(motion, music, torch.Generator().manual_seed(0), mask)
    assert out.turn_logits.shape == (2, 2, turns.NUM_TURN_BINS) and out.turns.shape == (2, 3, 2)
    # each half of the window turns a quarter turn: bin +2 steps of 45 degrees
    assert (turns.turn_bins(out.turns) == turns.TURN_MAX_STEPS + 2).all()
    res = pdvae_loss(model, out, mask, TINY.loss, step=0)
    # every real dancer's two halves (2 of track 0's, 3 of track 1's) against the track's logits
    real = torch.cat([out.turn_logits[0]] * 2 + [out.turn_logits[1]] * 3)
    expect = torch.nn.functional.cross_entropy(real, torch.full((10,), turns.TURN_MAX_STEPS + 2))
    torch.testing.assert_close(res.terms["turn_plan"], expect, atol=1e-5, rtol=1e-5)
    res.total.backward()
    assert model.prior.turn_head[0].weight.grad.abs().sum() > 0
    assert "turn_plan" not in pdvae_loss(PDVAE(SMALL), PDVAE(SMALL)(motion, music), mask, TINY.loss, 0).terms
    with pytest.raises(ValueError, match="turn plan"):
        PDVAE(SMALL).prior.turn_logits(torch.zeros(1, 4, SMALL.width))


@pytest.fixture(scope="module")
def planned_checkpoint(tiny_checkpoint, tmp_path_factory):
    """The generation tests' tiny checkpoint with a turn plan whose prior always turns a quarter turn
    per half-window."""
    from troupe.train.checkpoint import read_checkpoint

    ckpt = read_checkpoint(tiny_checkpoint)
    info = dict(ckpt["troupe"])
    info["config"] = {**info["config"], "model": {**info["config"]["model"], "turn_plan": True}}
    cfg = dataclasses.replace(preset("tiny").model, **info["config"]["model"])
    model = PDVAE(cfg)
    model.load_state_dict({k[len("model."):]: v for k, v in ckpt["state_dict"].items() if k.startswith("model.")},
                          strict=False)
    with torch.no_grad():
        head = model.prior.turn_head[-1]
        head.weight.zero_()
        head.bias.fill_(-10.0)
        head.bias[turns.TURN_MAX_STEPS + 2] = 10.0
    path = tmp_path_factory.mktemp("plan") / "planned.ckpt"
    torch.save({"state_dict": {f"model.{k}": v for k, v in model.state_dict().items()}, "troupe": info,
                "global_step": 0}, path)
    return path


def test_generation_draws_the_priors_turns_and_hands_the_heading_on(planned_checkpoint, tmp_path, monkeypatch):
    from troupe.generate.generator import DanceGenerator
    from troupe.synth import music_synth

    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 8.0, seed=3), song)
    gen = DanceGenerator.from_checkpoint(planned_checkpoint)
    seen = []
    original = gen._turn_plan

    def spy(*args):
        seen.append(original(*args))
        return seen[-1]

    monkeypatch.setattr(gen, "_turn_plan", spy)
    # without the beat snap (it re-times each dancer, so frame s would no longer be where window s began)
    dance = gen.generate(song, dancers=3, seed=0, duration=6.0, beat_snap=False, foot_lock=False)
    assert np.isfinite(dance.joints).all()
    w = gen.cfg.window
    plans = torch.cat([p.reshape(-1, turns.PLAN_DIM) for p in seen])
    # every window is planned to turn a quarter turn in each half (the prior's only bin), for every dancer
    torch.testing.assert_close(plans[:, 2:], torch.full_like(plans[:, 2:], 0.5), atol=1e-5, rtol=0)
    # the first window starts facing +z, each later one facing where the dance was at its first frame
    from troupe.generate.windows import window_starts

    starts = window_starts(int(6.0 * gen.cfg.fps), w)
    assert len(seen) == len(starts) > 2
    facing = skeleton.sixd_heading(skeleton.axis_angle_to_6d(torch.from_numpy(dance.smpl_poses[:, :, :3])))
    for s, plan in zip(starts, seen):
        want = torch.zeros(3) if s == 0 else facing[:, s]
        torch.testing.assert_close(plan[:, 0], torch.sin(want), atol=0.05, rtol=0)
        torch.testing.assert_close(plan[:, 1], torch.cos(want), atol=0.05, rtol=0)
