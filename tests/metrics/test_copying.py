"""troupe.metrics.copying: replays are flagged, recombined and unrelated dances are not."""

import numpy as np
import pytest
from scipy.spatial.distance import cdist

from troupe import skeleton
from troupe.metrics import copying

FPS = 30
T = 180  # 6 s clips


def _smooth_dance(n: int, t: int, seed: int) -> np.ndarray:
    """Joints (n, t, 24, 3) m of n dancers in random smooth motion: every pose angle a sum of three
    sinusoids of 0.3-2 Hz, the root turning and travelling slowly."""
    rng = np.random.default_rng(seed)
    time = np.arange(t) / FPS
    freq = rng.uniform(0.3, 2.0, (n, 1, 72, 3))
    phase = rng.uniform(0, 2 * np.pi, (n, 1, 72, 3))
    amp = rng.uniform(0.05, 0.35, (n, 1, 72, 3))
    poses = (amp * np.sin(2 * np.pi * freq * time[None, :, None, None] + phase)).sum(-1)
    poses[..., :3] = 0.0
    poses[..., 1] = rng.uniform(-np.pi, np.pi, (n, 1)) + rng.uniform(-1, 1, (n, 1)) * time  # yaw, turning
    trans = np.zeros((n, t, 3))
    trans[..., 0] = rng.uniform(-3, 3, (n, 1)) + 0.3 * np.sin(time * rng.uniform(0.2, 0.6, (n, 1)))
    trans[..., 1] = 0.9
    trans[..., 2] = rng.uniform(-3, 3, (n, 1)) + 0.3 * np.cos(time * rng.uniform(0.2, 0.6, (n, 1)))
    return skeleton.smpl_to_joints(poses, trans)


@pytest.fixture(scope="module")
def database():
    """Three groups of three dancers, 6 s each."""
    return [_smooth_dance(3, T, seed) for seed in range(3)]


def _turned(joints: np.ndarray, yaw: float, shift) -> np.ndarray:
    rot = np.array([[np.cos(yaw), 0, np.sin(yaw)], [0, 1, 0], [-np.sin(yaw), 0, np.cos(yaw)]])
    return (joints.astype(np.float64) @ rot.T + np.asarray(shift, dtype=np.float64)).astype(np.float32)


def test_window_features_ignore_where_and_which_way_a_dance_is_danced(database):
    joints = database[0]
    feats, dancer, start = copying.window_features(joints, FPS)
    per_dancer = (T - 15) // 3 + 1
    assert feats.shape == (3 * per_dancer, 6 * 70) and feats.dtype == np.float32
    assert list(copying.sample_offsets(FPS)) == [0, 3, 6, 9, 12, 14]
    assert np.array_equal(dancer, np.repeat(np.arange(3), per_dancer))
    assert np.array_equal(start[:per_dancer], np.arange(0, T - 14, 3))
    moved, *_ = copying.window_features(_turned(joints, 2.1, [4.0, 0.0, -1.5]), FPS)
    assert np.abs(moved - feats).max() < 1e-4
    assert copying.window_features(joints[:, :10], FPS)[0].shape == (0, 420)  # shorter than a window


@pytest.mark.parametrize("offset", [0, 1])
def test_a_replayed_database_dancer_is_one_run_as_long_as_the_dance(database, offset):
    copy = _turned(database[1][2:3, offset:], 1.3, [3.0, 0.0, -2.0])  # elsewhere, facing elsewhere
    report = copying.copy_report([copy], database, FPS)
    windows = (T - offset - 15) // 3 + 1
    assert report["windows"] == windows and report["runs"] == 1 and report["share_chained"] == 1.0
    assert report["run_s_max"] == pytest.approx(0.5 + (windows - 1) * 0.1)
    assert report["run_s_max"] > (T - offset) / FPS - 0.2
    assert report["share_in_long_runs"] == 1.0
    if offset == 0:
        assert report["nearest_rms_m_median"] < 1e-5


def test_a_dance_of_one_second_pieces_of_different_clips_has_runs_of_about_a_second(database):
    rng = np.random.default_rng(11)
    clips = [(g, d) for g in range(3) for d in range(3)]
    pieces = [database[g][d, s:s + 30] for (g, d), s in zip(clips, rng.integers(0, T - 30, len(clips)))]
    dance = np.concatenate(pieces)[None]  # 9 s: nine 1-s pieces, each from another clip
    report = copying.copy_report([dance], database, FPS)
    run_s, _ = _runs(dance, database)
    assert (run_s >= 1.0 - 1e-9).sum() == len(pieces)  # each piece one run of its six inner windows or more
    assert run_s.max() <= 1.5
    assert 0.5 <= report["share_chained"] <= 1.0
    assert 0.5 <= report["run_s_median"] <= 1.3


def _runs(dance, database):
    hop = copying.default_hop(FPS)
    q, q_owner, q_start = copying.window_features(dance, FPS)
    refs = [copying.window_features(g, FPS) for g in database]
    ref = np.concatenate([r[0] for r in refs])
    ref_owner = np.concatenate([r[1] + 3 * i for i, r in enumerate(refs)])
    ref_start = np.concatenate([r[2] for r in refs])
    nearest, _ = copying.nearest_windows(q, ref)
    return copying.copied_runs(q_owner, q_start, ref_owner, ref_start, nearest, hop, fps=FPS)


def test_an_unrelated_dance_has_short_runs(database):
    report = copying.copy_report([_smooth_dance(4, T, seed=99)], database, FPS)
    assert report["windows"] == 4 * 56
    assert report["run_s_median"] == 0.5 and report["run_s_p95"] <= 1.0 and report["run_s_max"] <= 1.5
    assert report["share_in_long_runs"] < 0.1 and report["nearest_rms_m_median"] > 0.02
    # chance pairs are common (about half the windows here), chance runs of a second are not


def test_nearest_windows_is_exact_in_chunks_of_any_size():
    rng = np.random.default_rng(0)
    ref, query = rng.normal(size=(300, 40)), rng.normal(size=(257, 40))
    query[:5] = ref[[7, 0, 299, 7, 150]]  # exact hits
    truth = cdist(query, ref)
    row_bytes = 4 * 300 + 8 * copying.CANDIDATES * 40  # one query's distances and candidates
    for chunk in (1, 10 * row_bytes, copying.CHUNK_BYTES):  # one query a chunk, ten (the last 7), all at once
        index, distance = copying.nearest_windows(query.astype(np.float32), ref.astype(np.float32), chunk)
        assert np.array_equal(index, truth.argmin(1))
        assert np.allclose(distance, truth.min(1), atol=1e-5)
    assert list(index[:5]) == [7, 0, 299, 7, 150] and np.allclose(distance[:5], 0)
    small, _ = copying.nearest_windows(query, ref[:3])  # fewer references than candidates
    assert np.array_equal(small, truth[:, :3].argmin(1))


def test_copied_runs_follow_one_clip_within_the_tolerance():
    hop = 3
    q_owner = np.array([0, 0, 0, 0, 0, 0, 1, 1])
    q_start = np.array([0, 3, 6, 9, 15, 18, 0, 3])  # dancer 0 skips 12: two stretches
    ref_owner = np.array([5, 5, 5, 5, 6, 6])
    ref_start = np.array([0, 3, 8, 11, 3, 6])
    nearest = np.array([0, 1, 2, 4, 4, 5, 4, 5])
    # 0->3 (+3), 3->8 (+5: within 2), 8 -> clip 6 (break); gap; 3->6; dancer 1: 3->6
    order = np.random.default_rng(1).permutation(len(q_owner))  # any order of windows
    run_s, share = copying.copied_runs(q_owner[order], q_start[order], ref_owner, ref_start, nearest[order], hop,
                                       fps=30)
    assert np.allclose(run_s, [0.7, 0.5, 0.6, 0.6])
    assert share == pytest.approx(7 / 8)
    strict, _ = copying.copied_runs(q_owner, q_start, ref_owner, ref_start, nearest, hop, tolerance_frames=1,
                                    fps=30)
    assert np.allclose(strict, [0.6, 0.5, 0.5, 0.6, 0.6])
    empty, share = copying.copied_runs(np.zeros(0), np.zeros(0), ref_owner, ref_start, np.zeros(0, int), hop)
    assert len(empty) == 0 and np.isnan(share)
