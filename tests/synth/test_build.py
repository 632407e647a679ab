"""``troupe data build``: beat alignment, time warps, formations, and a dataset built from
BVH clips and synthetic music that the AIOZ-GDance loader reads, better on the beat than
the clips it came from."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema
from test_bvh import smpl_bvh_text

from troupe import skeleton
from troupe.cli.main import main
from troupe.data import gdance
from troupe.errors import TroupeError
from troupe.music import feature_cache
from troupe.synth import beat_warp, build, choreo_synth, music_synth

FPS = 30


def beat_alignment(joints: np.ndarray, music_beats: np.ndarray, sigma: float = 3.0) -> float:
    """BAS of one dancer (t, 24, 3): mean over kinematic beats (minima of the smoothed mean
    joint speed) of exp(-d^2 / (2 sigma^2)), d the frames to the nearest music beat."""
    speed = gaussian_filter1d(np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(-1), 2.0)
    kin = argrelextrema(speed, np.less)[0] + 1
    d = np.abs(kin[:, None] - np.asarray(music_beats)[None, :]).min(1)
    return float(np.exp(-(d**2) / (2 * sigma**2)).mean())


# ----------------------------------------------------------------------------- units
def test_align_beats_puts_every_beat_on_the_music():
    music = 10.0 + 18.0 * np.arange(20)  # 100 BPM
    kin = 5.0 + 16.5 * np.arange(22)  # the clip runs 9 % fast
    pairs = beat_warp.align_beats(kin, music, 370, FPS, 0.15)
    assert len(pairs) >= 19
    times = beat_warp.warp_times(pairs, 370, 370, FPS, 0.15)
    rate = np.diff(times)
    assert rate.min() >= 0.85 - 1e-9 and rate.max() <= 1.15 + 1e-9
    shown = np.interp(kin, times, np.arange(len(times)))  # output frame of each kinematic beat
    inside = (kin > times[0]) & (kin < times[-1])
    assert np.abs(shown[inside][:, None] - music[None]).min(1).max() < 1.0
    # a tighter bound cannot absorb a 9 % tempo difference
    assert len(beat_warp.align_beats(kin, music, 370, FPS, 0.02)) < 4


def test_align_beats_can_dance_at_half_time():
    music = 18.0 * np.arange(1, 20)
    kin = 36.0 * np.arange(1, 10) + 1.0
    pairs = beat_warp.align_beats(kin, music, 360, FPS, 0.15)
    assert len(pairs) == 9 and all(m in music for m, _ in pairs)
    assert np.all(np.diff([m for m, _ in pairs]) == 36)  # every other music beat


def test_kinematic_beats_of_a_swing():
    t = np.arange(120)
    poses = np.zeros((120, 72), dtype=np.float32)
    poses[:, 3 * skeleton.JOINT_INDEX["l_shoulder"] + 2] = np.sin(2 * np.pi * t / 20)  # period 20 frames
    beats = beat_warp.kinematic_beats(poses, np.zeros((120, 3), dtype=np.float32), FPS)
    assert np.allclose(np.diff(beats), 10, atol=1)  # the arm stops at both ends of its swing
    phase = (beats - 5) % 10
    assert np.all(np.minimum(phase, 10 - phase) <= 1)


def test_formation_keeps_dancers_apart_and_mirror_is_an_involution():
    rng = np.random.default_rng(0)
    t = np.linspace(0, 2 * np.pi, 50)
    swing = np.stack([2.0 * np.cos(t), np.ones_like(t), np.zeros_like(t)], -1)  # 2 m to either side
    placed, spacing = beat_warp.place_in_formation(np.stack([swing, swing * [-1, 1, 1]] * 2), "line", rng)
    xz = placed[..., [0, 2]]
    gaps = np.linalg.norm(xz[:, None] - xz[None], axis=-1)[~np.eye(4, dtype=bool)]
    assert gaps.min() >= beat_warp.MIN_SEPARATION and spacing > choreo_synth.SLOT_DISTANCE
    poses = rng.normal(size=(5, 72)).astype(np.float32)
    trans = rng.normal(size=(5, 3)).astype(np.float32)
    again = beat_warp.mirror(*beat_warp.mirror(poses, trans))
    np.testing.assert_allclose(again[0], poses)
    np.testing.assert_allclose(again[1], trans)


def test_build_refuses_bad_input(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(TroupeError, match="no .bvh files"):
        build.build_dataset(tmp_path / "empty", tmp_path / "empty", tmp_path / "out", progress=False)
    (tmp_path / "out").mkdir()
    (tmp_path / "out" / "x").write_text("x")
    with pytest.raises(TroupeError, match="pass --overwrite"):
        build.build_dataset(tmp_path / "empty", tmp_path / "empty", tmp_path / "out", progress=False)
    assert main(["data", "build", "--motion", str(tmp_path / "nope"), "--music", str(tmp_path),
                 "--out", str(tmp_path / "o2")]) == 2
    with pytest.raises(SystemExit):
        main(["data", "build", "--motion", "a", "--music", "b", "--out", "c", "--dancers", "3-1"])


# ----------------------------------------------------------------------------- end to end
@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """Three mocap clips (latin dances at 100 BPM, played back at an uneven, faster pace, one
    of them at 60 fps) and two tracks at 100 and 104 BPM."""
    root = tmp_path_factory.mktemp("build")
    (root / "mocap").mkdir()
    (root / "songs").mkdir()
    clips = []
    for k in range(3):
        track = music_synth.synthesize("latin", 14.0, seed=20 + k, tempo_bpm=100, sr=8000)
        dance = choreo_synth.dance_for_track(track, 1, seed=k, fps=FPS)
        u = np.arange(360, dtype=np.float64)
        times = 1.1 * u + 2.0 * np.sin(2 * np.pi * u / 120 + k)  # 10 % faster, +-10 % wobble
        poses, trans = gdance.sample_motion(dance.smpl_poses[0], dance.root_trans[0], times)
        clips.append((poses, trans))
        if k == 0:  # written at 60 fps: every frame and the halfway points
            poses60, trans60 = gdance.sample_motion(poses, trans, np.arange(2 * len(poses) - 1) / 2)
            text = smpl_bvh_text(poses60, trans60, fps=60, order="YXZ")
        else:
            text = smpl_bvh_text(poses, trans, fps=FPS, order="ZXY")
        (root / "mocap" / f"clip{k}.bvh").write_text(text)
    for k, bpm in enumerate((100, 104)):
        music_synth.write_wav(music_synth.synthesize("house", 12.0, seed=30 + k, tempo_bpm=bpm, sr=16000),
                              root / "songs" / f"song{k}.wav")
    return root, clips


def test_built_dataset_loads_and_is_on_the_beat(inputs):
    root, clips = inputs
    out = root / "dataset"
    assert main(["data", "build", "--motion", str(root / "mocap"), "--music", str(root / "songs"), "--out", str(out),
                 "--dancers", "2-3", "--groups", "5", "--seed", "1", "--max-tempo-change", "0.15", "--quiet"]) == 0
    assert sorted(p.name for p in root.iterdir()) == ["dataset", "mocap", "songs"]  # no temporary folder left
    info = json.loads((out / "build_info.json").read_text())
    assert {c["rig"] for c in info["clips"]} == {"smpl"}
    splits = {r["split"] for r in info["groups"]}
    assert splits == {"train", "val", "test"}
    by_split = {}
    for r in info["groups"]:
        by_split.setdefault(r["split"], set()).update(r["clips"])
    assert not by_split["train"] & (by_split["val"] | by_split["test"])  # splits by clip

    built = []
    for split in ("train", "val", "test"):
        for seq in gdance.load_split(out, split, progress=False):
            assert 2 <= seq.num_dancers <= 3 and seq.num_frames >= 4 * FPS
            joints = seq.joints()
            xz = seq.root_trans[..., [0, 2]]
            gaps = np.linalg.norm(xz[:, None] - xz[None], axis=-1)[~np.eye(seq.num_dancers, dtype=bool)]
            assert gaps.min() >= beat_warp.MIN_SEPARATION - 1e-6
            assert joints[..., 1].min() > -0.1  # on the floor, not under it
            built += [beat_alignment(joints[i], seq.music.beat_frames) for i in range(seq.num_dancers)]
    assert len(built) >= 10

    # the same clips, unwarped, against the same tracks
    songs = [feature_cache.cached_music_features(p) for p in sorted((root / "songs").iterdir())]
    raw = [beat_alignment(skeleton.smpl_to_joints(p, t), s.beat_frames) for p, t in clips for s in songs]
    assert np.mean(built) > np.mean(raw) + 0.2, (np.mean(built), np.mean(raw))
    try:
        from troupe.metrics.beat import beat_align_fact
    except ImportError:
        return
    fact_built, fact_raw = [], []
    for split in ("train", "val", "test"):
        for seq in gdance.load_split(out, split, progress=False):
            fact_built += list(beat_align_fact(seq.joints(), seq.music.beat_frames, FPS))
    for p, t in clips:
        for s in songs:
            fact_raw += list(beat_align_fact(skeleton.smpl_to_joints(p, t), s.beat_frames, FPS))
    assert np.mean(fact_built) > np.mean(fact_raw) + 0.2  # the metric troupe evaluates with agrees
