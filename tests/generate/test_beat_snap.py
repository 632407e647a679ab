"""Beat snapping (troupe.generate.beat_snap) and the decoder's root sway (troupe.model.global_motion.root_sway)."""

import numpy as np
import pytest
import torch

from troupe import metrics
from troupe.generate import beat_snap
from troupe.generate.generator import DanceGenerator
from troupe.model.global_motion import MAX_SWAY_SPEED, SWAY_SMOOTH_S, root_bounce, root_sway
from troupe.synth import music_synth

FPS = 30


def pulsing_dance(frames: int, period: int, offset: int, dancers: int = 1) -> np.ndarray:
    """Joints (n, frames, 24, 3) moving along x with speed 1 - cos, slowest at offset + k * period."""
    t = np.arange(frames, dtype=np.float64)
    speed = 1.0 - np.cos(2 * np.pi * (t - offset) / period)  # minima at offset + k period
    x = np.concatenate(([0.0], np.cumsum(speed[:-1]))) / FPS  # speed[k] moves frame k to k + 1
    joints = np.zeros((dancers, frames, 24, 3))
    joints[..., 0] = x[None, :, None]
    joints[..., 1] = np.linspace(0.0, 1.7, 24)[None, None, :]
    return joints


def test_anchors_pair_near_beats_keep_the_ends_and_skip_far_ones():
    a = beat_snap.snap_anchors(np.array([33, 57, 75, 91]), np.array([30, 60, 90]), 120, FPS)
    # 75 is 15 frames from any beat (max 0.15 s = 4.5 frames): left alone
    assert a.tolist() == [[0, 0], [30, 33], [60, 57], [90, 91], [119, 119]]
    # a pair that would need the playback rate beyond its limit is dropped
    a = beat_snap.snap_anchors(np.array([14]), np.array([10]), 120, FPS, max_rate_change=0.2)
    assert a.tolist() == [[0, 0], [119, 119]]
    # no beats or too few frames: the identity
    assert beat_snap.snap_anchors(np.zeros(0), np.array([30]), 120, FPS).tolist() == [[0, 0], [119, 119]]


def test_each_kinematic_beat_serves_one_music_beat():
    a = beat_snap.snap_anchors(np.array([31]), np.array([29, 33]), 120, FPS, max_rate_change=0.5)
    assert a[:, 1].tolist().count(31) == 1


def test_times_are_monotone_within_the_rate_limit_and_resample_interpolates():
    times = beat_snap.snap_times(np.array([33, 57, 91]), np.array([30, 60, 90]), 120, FPS)
    assert times[0] == 0 and times[-1] == 119 and times[30] == 33 and times[60] == 57
    rate = np.diff(times)
    assert rate.min() > 1 - beat_snap.MAX_RATE_CHANGE - 1e-9 and rate.max() < 1 + beat_snap.MAX_RATE_CHANGE + 1e-9
    x = np.arange(10, dtype=np.float32)[:, None] * np.array([1.0, -2.0], dtype=np.float32)
    out = beat_snap.resample(x, np.array([0.0, 2.5, 9.0]))
    assert out.dtype == np.float32 and np.allclose(out, [[0, 0], [2.5, -5], [9, -18]])


def test_snapping_puts_off_beat_motion_on_the_beat():
    frames, period = 300, 15  # 2 beats per second
    beats = np.arange(period, frames - 1, period)
    late = pulsing_dance(frames, period, offset=3)  # every slow moment 0.1 s after its beat
    before = metrics.beat_align_bailando(late, beats, FPS).mean()
    after = metrics.beat_align_bailando(beat_snap.snap_joints(late, beats, FPS), beats, FPS).mean()
    assert before < 0.3 and after > 0.8
    # motion already on the beat moves by at most half a frame: here the slowest step is the one
    # from the beat's frame to the next, so its time is half a frame after the beat
    on = pulsing_dance(frames, period, offset=0)[0]
    kin = beat_snap.kinematic_beat_times(on, FPS)
    assert len(kin) == len(beats) and np.allclose(kin - beats, 0.5, atol=1e-3)
    times = beat_snap.dancer_times(on, beats, FPS)
    assert np.abs(times - np.arange(frames)).max() <= 0.6  # the cubic bends a little between anchors


def test_the_warp_is_smooth_keeps_its_anchors_and_never_leaves_the_rate_limit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        beats = np.sort(rng.choice(np.arange(5, 295), 25, replace=False))
        kin = np.sort(rng.uniform(1, 298, 30))
        a = beat_snap.snap_anchors(kin, beats, 300, FPS)
        times = beat_snap.warp_times(a, 300)
        assert np.allclose(times[a[:, 0].astype(int)], a[:, 1])
        rate = np.diff(times)
        assert rate.min() >= 1 - beat_snap.MAX_RATE_CHANGE - 1e-9 and rate.max() <= 1 + beat_snap.MAX_RATE_CHANGE + 1e-9
    # where the cubic is free to, the rate changes gradually (a straight warp jumps 0.2 at the anchor)
    times = beat_snap.warp_times(np.array([[0, 0], [100, 110], [299, 299]], dtype=float), 300)
    assert np.abs(np.diff(times, 2)).max() < 0.01


def test_root_sway_is_the_fast_part_of_the_velocity():
    t = torch.arange(300, dtype=torch.float64) / FPS
    travel = torch.stack((0.4 * t, -0.2 * t), dim=-1)  # constant velocity: no sway
    assert root_sway(travel, FPS).abs().max() < 1e-9
    wobble = 0.05 * torch.sin(2 * np.pi * 2.0 * t)  # a 2 Hz side step on top of the travel
    path = travel + torch.stack((wobble, torch.zeros_like(t)), dim=-1)
    sway = root_sway(path[None], FPS)[0]
    true = 0.05 * 2 * np.pi * 2.0 * torch.cos(2 * np.pi * 2.0 * t)
    inner = slice(30, 270)
    # a backward difference lags half a frame: cos(2 pi 2 Hz / 60 fps) = 0.978
    assert torch.corrcoef(torch.stack((sway[inner, 0], true[inner])))[0, 1] > 0.97
    assert sway[inner, 1].abs().max() < 1e-9
    assert root_sway(torch.zeros(1, 2), FPS).shape == (1, 2)
    # a one-frame glitch of 20 cm does not become a 6 m/s spike
    glitch = travel.clone()
    glitch[150, 0] += 0.2
    assert root_sway(glitch, FPS).norm(dim=-1).max() <= MAX_SWAY_SPEED + 1e-9


def test_root_bounce_is_the_fast_part_of_the_height():
    t = torch.arange(300, dtype=torch.float64) / FPS
    slow = 0.9 + 0.1 * t / t[-1]  # rising slowly over 10 s: no bounce (the half-second ends
    flat = root_bounce(slow, FPS)  # average one-sided, so there a trend leaves a little)
    assert flat[15:-15].abs().max() < 1e-9 and flat.abs().max() < 3e-3
    bob = 0.03 * torch.sin(2 * np.pi * 2.0 * t)  # a 2 Hz bounce on top
    bounce = root_bounce((slow + bob)[None], FPS)[0]
    inner = slice(30, 270)
    assert torch.corrcoef(torch.stack((bounce[inner], bob[inner])))[0, 1] > 0.99
    # the 50 ms Gaussian keeps exp(-2 pi^2 sigma^2 f^2) = 82 % of a 2 Hz bounce
    kept = np.exp(-2 * np.pi ** 2 * SWAY_SMOOTH_S ** 2 * 2.0 ** 2)
    assert abs(bounce[inner].std() / bob[inner].std() - kept) < 0.03
    assert root_bounce(torch.ones(1), FPS).shape == (1,)


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("snap") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("hiphop", 6.0, seed=2), path)
    return path


def test_generation_snaps_and_sways_by_default_and_both_can_be_turned_off(tiny_checkpoint, song):
    gen = DanceGenerator.from_checkpoint(tiny_checkpoint)
    plain = gen.generate(song, dancers=3, seed=1, beat_snap=False, sway=False)
    snapped = gen.generate(song, dancers=3, seed=1, sway=False)
    swayed = gen.generate(song, dancers=3, seed=1, beat_snap=False)
    assert snapped.meta["beat_snap"] and not plain.meta["beat_snap"] and swayed.meta["sway"]
    for d in (snapped, swayed):
        assert d.joints.shape == plain.joints.shape and np.isfinite(d.joints).all()
        assert not np.allclose(d.joints, plain.joints)
    # snapping re-times the dance, it does not move where on the floor it starts (foot locking,
    # after snapping, may set the first frame's root height differently for re-timed contacts)
    assert np.allclose(snapped.root_trans[:, 0, [0, 2]], plain.root_trans[:, 0, [0, 2]], atol=1e-4)
