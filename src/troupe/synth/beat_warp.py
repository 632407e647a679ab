"""Fitting a mocap clip to music for ``troupe data build``: kinematic beats, the beat alignment,
the time warp, mirroring and formation placement (the method is in :mod:`troupe.synth.build`).

Legend: ``t`` frames, ``n`` dancers; times in frames at ``fps`` unless a name says seconds.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d

from troupe import skeleton
from troupe.data import gdance
from troupe.motion import joint_speed_minima
from troupe.synth import choreo_synth

SKIP_COST = 0.5  # score lost per kinematic beat left off the music's beats (a match gains 1)
RATE_COST = 0.1  # score lost per unit of |log rate|, so rates near 1 win ties
MAX_SKIP_KINEMATIC = 4  # consecutive pairs are at most this many kinematic beats apart ...
MAX_SKIP_MUSIC = 8  # ... and this many music beats apart
MAX_START_CROP_S = 1.0  # at most this much of a clip's start is left out
WARP_SMOOTH_S = 0.1  # Gaussian sigma (s) on the warp's rate
MIN_SEPARATION = 0.6  # m between any two dancers' roots


def kinematic_beats(smpl_poses: np.ndarray, root_trans: np.ndarray, fps: float) -> np.ndarray:
    """Kinematic beats of one dancer: frames (k,) int64 where the mean joint speed has a local minimum.

    ``smpl_poses`` (t, 72), ``root_trans`` (t, 3) m.
    """
    return joint_speed_minima(skeleton.smpl_to_joints(smpl_poses, root_trans), fps)


def align_beats(kin: np.ndarray, music: np.ndarray, music_frames: int, fps: float,
                max_change: float) -> list[tuple[float, float]]:
    """Pairs (music frame, clip frame) of kinematic beats placed on music beats (see the module docstring).

    ``kin`` (k,) increasing clip frames, ``music`` (m,) increasing frames from the start of
    the music segment, which lasts ``music_frames``. The warp starts at music frame 0 with
    clip frame s0 = first pair's clip frame - its music frame, clipped to [0, MAX_START_CROP_S
    seconds], and runs at rate 1 after the last pair. Returns the pairs in order (empty
    when no beat can be placed).
    """
    kin, music = np.asarray(kin, dtype=np.float64), np.asarray(music, dtype=np.float64)
    k, m = len(kin), len(music)
    if k == 0 or m == 0:
        return []
    lo, hi = 1.0 - max_change - 1e-9, 1.0 + max_change + 1e-9
    max_start = MAX_START_CROP_S * fps
    score = np.full((k, m), -np.inf)  # best score of a pairing whose last pair is (kin j, music i)
    back_j = np.full((k, m), -1, dtype=np.int64)
    back_i = np.full((k, m), -1, dtype=np.int64)
    for j in range(k):
        s0 = np.clip(kin[j] - music, 0.0, max_start)
        rate = np.where(music > 0, (kin[j] - s0) / np.maximum(music, 1e-9), 1.0)
        skipped = (kin[None, :j] >= s0[:, None]).sum(1)  # beats shown before the first pair
        score[j] = np.where((rate >= lo) & (rate <= hi), 1.0 - SKIP_COST * skipped, -np.inf)
        for dj in range(1, min(MAX_SKIP_KINEMATIC, j) + 1):
            for di in range(1, min(MAX_SKIP_MUSIC, m - 1) + 1):
                rate = (kin[j] - kin[j - dj]) / (music[di:] - music[:m - di])
                gain = 1.0 - SKIP_COST * (dj - 1) - RATE_COST * np.abs(np.log(rate))
                cand = np.where((rate >= lo) & (rate <= hi), score[j - dj, :m - di] + gain, -np.inf)
                better = cand > score[j, di:]
                score[j, di:][better] = cand[better]
                back_j[j, di:][better] = j - dj
                back_i[j, di:][better] = np.arange(m - di)[better]
    # after the last pair the rate is 1: kinematic beats there that still have music are skipped
    room = (music_frames - 1) - music
    shown = np.searchsorted(kin, kin[:, None] + room[None, :], side="right")
    final = score - SKIP_COST * np.maximum(shown - np.arange(1, k + 1)[:, None], 0)
    if not np.isfinite(final).any():
        return []
    j, i = np.unravel_index(int(np.argmax(final)), final.shape)
    pairs = []
    while j >= 0:
        pairs.append((float(music[i]), float(kin[j])))
        j, i = back_j[j, i], back_i[j, i]
    return pairs[::-1]


def warp_times(pairs: list[tuple[float, float]], clip_frames: int, music_frames: int, fps: float,
               max_change: float) -> np.ndarray:
    """Clip frame to show at each output frame: times (u,), increasing, 0 <= times <= clip_frames - 1.

    Piecewise linear through ``pairs`` (rate 1 before, from s0, and after), its rate
    smoothed with a Gaussian of WARP_SMOOTH_S and clipped to 1 +- ``max_change``; u is
    where the clip or the music ends, whichever is first.
    """
    if pairs:
        u = np.array([0.0] + [p[0] for p in pairs])
        s = np.array([np.clip(pairs[0][1] - pairs[0][0], 0.0, MAX_START_CROP_S * fps)] + [p[1] for p in pairs])
    else:
        u, s = np.array([0.0]), np.array([0.0])
    frames = np.arange(music_frames, dtype=np.float64)
    rate = np.ones(music_frames)
    segment = np.searchsorted(u, frames[:-1], side="right") - 1  # rate of [f, f + 1)
    inside = segment < len(u) - 1
    seg = segment[inside]
    rate[:-1][inside] = (s[seg + 1] - s[seg]) / (u[seg + 1] - u[seg])
    rate = np.clip(gaussian_filter1d(rate, WARP_SMOOTH_S * fps, mode="nearest"), 1 - max_change, 1 + max_change)
    times = s[0] + np.concatenate(([0.0], np.cumsum(rate[:-1])))
    return times[times <= clip_frames - 1 + 1e-9]


def warp_clip(smpl_poses: np.ndarray, root_trans: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The clip (t, 72) / (t, 3) played at ``times`` (u,) clip frames (slerp / linear)."""
    return gdance.sample_motion(smpl_poses, root_trans, times)


def mirror(smpl_poses: np.ndarray, root_trans: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The dance mirrored across the x = 0 plane: (t, 72), (t, 3) -> same shapes."""
    rot = smpl_poses.reshape(len(smpl_poses), skeleton.NUM_JOINTS, 3)[:, list(skeleton.MIRROR)].copy()
    rot[..., 1:] *= -1.0
    trans = root_trans.copy()
    trans[:, 0] *= -1.0
    return rot.reshape(len(rot), -1), trans


def place_in_formation(root_trans: np.ndarray, formation: str, rng: np.random.Generator) -> tuple[np.ndarray, float]:
    """Root paths (n, u, 3) recentred on formation slots, widened until every two dancers stay
    MIN_SEPARATION apart; returns the new paths and the slot spacing used (m)."""
    n = root_trans.shape[0]
    local = root_trans.copy()
    local[..., [0, 2]] -= local[..., [0, 2]].mean(axis=1, keepdims=True)
    order = rng.permutation(n)
    spacing = choreo_synth.SLOT_DISTANCE
    for _ in range(40):
        slots = choreo_synth.formation_slots(formation, n, spacing)[order]
        placed = local.copy()
        placed[..., 0] += slots[:, None, 0]
        placed[..., 2] += slots[:, None, 1]
        xz = placed[..., [0, 2]]
        gaps = np.linalg.norm(xz[:, None] - xz[None, :], axis=-1) + np.eye(n)[..., None] * 1e9
        if n == 1 or gaps.min() >= MIN_SEPARATION:
            return placed, spacing
        spacing *= 1.25
    return placed, spacing
