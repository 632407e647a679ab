"""``ModelConfig.start_heading``: the decoder reads the heading its window starts at, and generation hands
each window the heading the windows before left the dancer at."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.config import preset
from troupe.generate.generator import DanceGenerator
from troupe.generate.windows import window_starts
from troupe.metrics import motion
from troupe.model.pdvae import PDVAE
from troupe.music import audio
from troupe.synth import music_synth


def _cfg(start_heading: bool, window: int = 40):
    tiny = preset("tiny").model
    return dataclasses.replace(tiny, window=window, width=32, ff=64, phase_channels=8, start_heading=start_heading)


def _yaw_6d(yaw: torch.Tensor) -> torch.Tensor:
    """6D rotations (..., 6) about +y by ``yaw`` radians: the first two rows of the matrix."""
    c, s, z, o = torch.cos(yaw), torch.sin(yaw), torch.zeros_like(yaw), torch.ones_like(yaw)
    return torch.stack((c, z, s, z, o, z), dim=-1)


def test_sixd_heading_is_the_heading_the_motion_metrics_measure():
    aa = torch.randn(500, 3) * 1.5
    want = motion.heading(skeleton.axis_angle_to_matrix(aa).numpy()[None].astype(np.float64))[0]
    got = skeleton.sixd_heading(skeleton.axis_angle_to_6d(aa) * 3.0).numpy()  # any scale of the 6 numbers
    diff = np.angle(np.exp(1j * (got - want)))
    assert np.abs(diff).max() < 1e-4


def test_the_zero_start_projection_leaves_the_decoder_as_it_was_and_training_can_move_it():
    torch.manual_seed(0)
    old, new = PDVAE(_cfg(False)).eval(), PDVAE(_cfg(True)).eval()
    missing = new.load_state_dict(old.state_dict(), strict=False).missing_keys
    assert sorted(missing) == ["decoder.heading_in.bias", "decoder.heading_in.weight"]
    curve, kv = torch.randn(1, 3, 40, 16), old.decoder.music_kv(torch.randn(1, 40, 32))
    facing = torch.tensor([[0.0, 1.0, math.pi]])
    torch.testing.assert_close(new.decoder(curve, kv, facing), old.decoder(curve, kv), rtol=0, atol=0)
    with torch.no_grad():
        new.decoder.heading_in.weight.normal_()
    a, b = new.decoder(curve, kv, facing), new.decoder(curve, kv, torch.zeros(1, 3))
    assert torch.equal(a[:, 0], b[:, 0])  # heading 0 is heading 0
    assert not torch.allclose(a[:, 2], b[:, 2], atol=1e-3)  # facing back is not facing front


def test_training_reads_the_heading_of_each_window_s_first_frame():
    model = PDVAE(_cfg(True))
    yaw0 = torch.tensor([[0.3, -2.0]])
    frames = yaw0[..., None] + 0.05 * torch.arange(40)  # (1, 2, 40): turning from yaw0
    rot6d = skeleton.axis_angle_to_6d(torch.zeros(1, 2, 40, 24, 3))
    rot6d[..., 0, :] = _yaw_6d(frames)
    packed = model.layout.pack_6d(rot6d, torch.zeros(1, 2, 40, 3))
    torch.testing.assert_close(model.start_heading(packed), yaw0, atol=1e-5, rtol=0)


@pytest.mark.parametrize("start_heading", [True, False])
def test_generation_hands_a_turn_on_from_window_to_window(tmp_path, monkeypatch, start_heading):
    """A stand-in decoder that turns each window 0.6 degrees a frame from the heading it is handed: with
    start_heading the dance keeps turning through every window (0.6 degrees a frame over the whole track);
    without, every window starts facing front again, so the heading never gets past one window's turn."""
    torch.manual_seed(0)
    model = PDVAE(_cfg(start_heading))
    rate, w = math.radians(0.6), model.cfg.window
    seen: list[torch.Tensor] = []
    rot = model.layout.slices["rot6d"]

    def turning(curve, kv, heading=None):
        b, m, t = curve.shape[:3]
        start = torch.zeros(b, m) if heading is None else heading
        seen.append(start.clone())
        out = torch.zeros(b, m, t, model.cfg.motion_dim)
        out[..., rot] = _yaw_6d(torch.zeros(b, m, t, 24)).reshape(b, m, t, -1)
        out[..., rot.start:rot.start + 6] = _yaw_6d(start[..., None] + rate * torch.arange(t))
        return out

    monkeypatch.setattr(model.decoder, "forward", turning)
    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 8.0, seed=3), song)
    feats = audio.music_features(song, fps=model.cfg.fps)
    dance = DanceGenerator(model).generate(feats, dancers=3, seed=0, foot_lock=False, beat_snap=False,
                                           sway=False, ground=False, precision="fp32")
    yaw = motion.heading(motion.root_rotations(dance.smpl_poses))  # (3, t) unwrapped
    t = yaw.shape[1]
    starts = window_starts(t, w)
    handed = []  # per window, every dancer's handed heading (dancers are decoded a colour at a time)
    for h in seen:
        if not handed or handed[-1].shape[1] == 3:
            handed.append(h)
        else:
            handed[-1] = torch.cat((handed[-1], h), dim=1)
    assert len(handed) == len(starts) > 3 and handed[-1].shape == (1, 3)
    torch.testing.assert_close(handed[0], torch.zeros(1, 3))
    if start_heading:
        for s, h in zip(starts[1:], handed[1:]):  # the stand-in ignores the latent: every dancer turns alike
            np.testing.assert_allclose(np.angle(np.exp(1j * (h[0].numpy() - yaw[0, s]))), 0, atol=math.radians(1))
        np.testing.assert_allclose(yaw[:, -1] - yaw[:, 0], rate * (t - 1), atol=math.radians(3))
    else:
        assert all(torch.equal(h, torch.zeros(1, 3)) for h in handed)
        assert np.ptp(yaw, axis=1).max() < rate * w


def test_train_only_takes_a_module_inside_a_part_by_its_dotted_path():
    model = PDVAE(_cfg(True))
    got = model.parts_parameters(("decoder.heading_in",))
    assert [p.shape for p in got] == [(32, 2), (32,)]
    assert len(model.parts_parameters(("decoder", "decoder.heading_in"))) == len(list(model.decoder.parameters()))
    with pytest.raises(ValueError, match="no model part 'decoder.heading'"):
        model.parts_parameters(("decoder.heading",))
    with pytest.raises(ValueError, match="no model part 'decodr.heading_in'"):
        model.parts_parameters(("decodr.heading_in",))
