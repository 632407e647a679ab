"""Copy measure: does a dance recombine a motion database, or replay it?

For every short window of a generated dance (:data:`WINDOW_S`, 15 frames at 30 fps, starting every
:data:`HOP_S`, 3 frames) the nearest window of the database is found; a **copied run** is a maximal
chain of consecutive windows of one generated dancer whose nearest database windows follow one database
clip frame by frame. A dance stitched from short pieces has short runs; a replayed clip is one run as long
as the dance. Real dances that are not in the database give the chance level (their nearest windows also
chain now and then by chance).

The definitions, with every choice made:

* **window features** (:func:`window_features`): per frame, the joints relative to the pelvis
  (joints 1..23 less joint 0; the root's own travel is left out) and the pelvis height above the floor
  (y, m), every frame of :data:`SAMPLE_S` (0.1 s) of the window and its last frame (6 frames at 30 fps:
  6 x 70 = 420 numbers); the window is turned about y so that the hips' left-right axis (``l_hip`` less
  ``r_hip``, :data:`troupe.skeleton.JOINT_INDEX`) at its first frame lies along +x, i.e. the dancer faces
  +z as in the SMPL rest pose. So a window is the same wherever on the floor and whichever way it is
  danced; the turn *within* the window is kept, it is part of the motion.
* **nearest window** (:func:`nearest_windows`): exact Euclidean nearest neighbour in that space.
* **chained** (:func:`copied_runs`): windows i and i + 1 of one generated dancer, starting ``hop`` frames
  apart, are chained when their nearest database windows belong to the same clip (one dancer of one group)
  and the second starts ``hop`` +- ``tolerance_frames`` frames after the first. Every maximal chain is a
  run, a lone window included; a run of k windows covers ``window_s + (k - 1) hop / fps`` seconds (a lone
  window: ``window_s``).
* **share chained**: the share of windows in runs of two windows or more.

Dimension legend: ``n`` dancers, ``t`` frames, ``m`` windows, ``f`` features per window. Every function is
pure: inputs are never modified.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from troupe import skeleton, spill
from troupe.constants import FPS

#: Length of a compared window (s): 15 frames at 30 fps.
WINDOW_S = 0.5
#: Default spacing of window starts (s): 3 frames at 30 fps.
HOP_S = 0.1
#: Frames of a window enter its features every this many seconds (and its last frame).
SAMPLE_S = 0.1
#: How far (frames) the nearest database window may drift from following its clip frame by frame.
TOLERANCE_FRAMES = 2
#: The largest distance matrix (bytes) :func:`nearest_windows` holds at once.
CHUNK_BYTES = 64 << 20
#: Candidates per query kept from the float32 distances and re-ranked in float64.
CANDIDATES = 8

_LEFT_HIP, _RIGHT_HIP = skeleton.JOINT_INDEX["l_hip"], skeleton.JOINT_INDEX["r_hip"]


def window_frames(fps: float, window_s: float = WINDOW_S) -> int:
    """Frames in a window of ``window_s`` seconds at ``fps`` (at least 2)."""
    return max(2, int(round(window_s * fps)))


def default_hop(fps: float) -> int:
    """Frames between window starts by default: :data:`HOP_S` at ``fps`` (at least 1)."""
    return max(1, int(round(HOP_S * fps)))


def sample_offsets(fps: float, window_s: float = WINDOW_S) -> np.ndarray:
    """Offsets (k,) int, frames from a window's start, of the frames that make its features: every
    :data:`SAMPLE_S` seconds and the last frame (0, 3, 6, 9, 12, 14 at 30 fps)."""
    win = window_frames(fps, window_s)
    step = max(1, int(round(SAMPLE_S * fps)))
    return np.unique(np.r_[np.arange(0, win, step), win - 1])


def _dancer_windows(joints: np.ndarray, starts: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Features (m, k * 70) float32 of one dancer's joints (t, 24, 3) m, windows at ``starts`` (m,)."""
    rel = joints[:, 1:] - joints[:, :1]  # (t, 23, 3)
    hips = joints[starts, _LEFT_HIP] - joints[starts, _RIGHT_HIP]  # (m, 3)
    yaw = np.arctan2(hips[:, 2], hips[:, 0])  # turning by it about y puts the hips' axis on +x
    c, s = np.cos(yaw)[:, None, None], np.sin(yaw)[:, None, None]
    frames = starts[:, None] + offsets[None, :]  # (m, k)
    r = rel[frames]  # (m, k, 23, 3)
    turned = np.stack([c * r[..., 0] + s * r[..., 2], r[..., 1], c * r[..., 2] - s * r[..., 0]], axis=-1)
    height = joints[frames, 0, 1][..., None]  # (m, k, 1)
    feats = np.concatenate([turned.reshape(*frames.shape, -1), height], axis=-1)
    return feats.reshape(len(starts), -1).astype(np.float32)


def window_features(joints: np.ndarray, fps: float, window_s: float = WINDOW_S,
                    hop_frames: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Features of every window of every dancer (see the module docstring).

    ``joints`` (n, t, 24, 3) world positions, metres, y up, at ``fps``; windows of ``window_s`` seconds
    start every ``hop_frames`` frames (default :func:`default_hop`: 3 at 30 fps) from frame 0, and a
    dancer shorter than a window has none. Dancers are read one at a time (a memory-mapped dance's pages
    are handed back after each, :func:`troupe.spill.release`).

    Returns ``(features (m, f) float32, dancer (m,) int64, start (m,) int64)``: each window's features,
    its dancer (index into ``joints``) and its first frame; windows in dancer, then time order.
    ``f`` = 70 x the number of :func:`sample_offsets` (420 at 30 fps).
    """
    hop = default_hop(fps) if hop_frames is None else int(hop_frames)
    if hop < 1:
        raise ValueError(f"hop_frames must be at least 1, got {hop}")
    win, offsets = window_frames(fps, window_s), sample_offsets(fps, window_s)
    n, t = joints.shape[:2]
    dim = len(offsets) * (3 * (skeleton.NUM_JOINTS - 1) + 1)
    starts = np.arange(0, t - win + 1, hop, dtype=np.int64)
    feats, owner, first = [], [], []
    for d in range(n):
        if len(starts):
            feats.append(_dancer_windows(np.asarray(joints[d], dtype=np.float64), starts, offsets))
            owner.append(np.full(len(starts), d, dtype=np.int64))
            first.append(starts)
        spill.release(joints)
    if not feats:
        return np.zeros((0, dim), np.float32), np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(feats), np.concatenate(owner), np.concatenate(first)


def nearest_windows(query_feats: np.ndarray, ref_feats: np.ndarray,
                    chunk_bytes: int = CHUNK_BYTES) -> tuple[np.ndarray, np.ndarray]:
    """Exact nearest reference window of each query window, by brute force in chunks of queries.

    ``query_feats`` (q, f), ``ref_feats`` (r, f), r >= 1. Returns ``(index (q,) int64 into ref_feats,
    distance (q,) float64)``, Euclidean, in the features' units (metres).

    Why brute force: the features have about 400 dimensions, where a k-d tree (scipy's cKDTree) visits
    nearly every leaf and is slower than a scan, and a PCA to ~32 dimensions first would make the
    neighbours approximate. The scan is a matrix product (BLAS, q x r x f multiply-adds): squared distances
    |q|^2 - 2 q.r + |r|^2 in float32 on features centred on the reference mean, for as many queries at a
    time as keep the distance block within ``chunk_bytes`` (at least one query), so memory stays
    O(chunk_bytes + (q + r) f). The float32 expansion can misorder near-ties (a replayed window at
    distance 0 beside a near-identical one), so each query's :data:`CANDIDATES` nearest by it are re-ranked
    by their exact float64 distance.
    """
    query = np.asarray(query_feats, dtype=np.float64)
    ref = np.asarray(ref_feats, dtype=np.float64)
    if ref.ndim != 2 or len(ref) == 0 or query.ndim != 2 or query.shape[1] != ref.shape[1]:
        raise ValueError(f"need query (q, f) and a non-empty reference (r, f), got {query.shape} and {ref.shape}")
    centre = ref.mean(axis=0)
    ref32 = (ref - centre).astype(np.float32)
    ref_sq = np.einsum("ij,ij->i", ref32, ref32)
    k = min(CANDIDATES, len(ref))
    rows = max(1, int(chunk_bytes) // (4 * len(ref) + 8 * k * ref.shape[1]))
    index, distance = np.zeros(len(query), np.int64), np.zeros(len(query), np.float64)
    for lo in range(0, len(query), rows):
        q = query[lo:lo + rows]
        q32 = (q - centre).astype(np.float32)
        d2 = ref_sq[None, :] - 2.0 * (q32 @ ref32.T)  # |q|^2 is the same for every candidate of a row
        cand = np.argpartition(d2, k - 1, axis=1)[:, :k] if k < len(ref) else np.broadcast_to(
            np.arange(len(ref)), d2.shape)
        cand = np.sort(cand, axis=1)  # exact ties go to the lowest index
        exact = np.sqrt(((q[:, None, :] - ref[cand]) ** 2).sum(-1))  # (rows, k)
        best = np.argmin(exact, axis=1)
        index[lo:lo + rows] = cand[np.arange(len(q)), best]
        distance[lo:lo + rows] = exact[np.arange(len(q)), best]
    return index, distance


def copied_runs(query_owner: np.ndarray, query_start: np.ndarray, ref_owner: np.ndarray, ref_start: np.ndarray,
                nearest: np.ndarray, hop: int, tolerance_frames: int = TOLERANCE_FRAMES, *, fps: float = FPS,
                window_s: float = WINDOW_S) -> tuple[np.ndarray, float]:
    """Copied runs of generated windows (see the module docstring).

    ``query_owner``, ``query_start`` (q,) int: each generated window's dancer (any ids, one per generated
    dancer of every dance) and first frame; ``ref_owner``, ``ref_start`` (r,) int: each reference window's
    clip (one id per dancer of each reference group) and first frame; ``nearest`` (q,) int: each generated
    window's nearest reference window (:func:`nearest_windows`); ``hop`` frames between the generated
    windows' starts; the reference start must advance ``hop`` +- ``tolerance_frames`` frames.

    Returns ``(run_s, share_chained)``: each maximal run's length (runs,) float64 in seconds,
    ``window_s + (k - 1) hop / fps`` for a run of k windows (lone windows included), in dancer and time
    order; and the share of windows in runs of two or more (NaN without windows).
    """
    q_owner, q_start = np.asarray(query_owner), np.asarray(query_start)
    if len(q_owner) == 0:
        return np.zeros(0), float("nan")
    order = np.lexsort((q_start, q_owner))
    q_owner, q_start = q_owner[order], q_start[order]
    near = np.asarray(nearest)[order]
    r_owner, r_start = np.asarray(ref_owner)[near], np.asarray(ref_start)[near]
    linked = ((q_owner[1:] == q_owner[:-1]) & (q_start[1:] - q_start[:-1] == hop) & (r_owner[1:] == r_owner[:-1])
              & (np.abs(r_start[1:] - r_start[:-1] - hop) <= tolerance_frames))
    breaks = np.flatnonzero(~linked) + 1
    sizes = np.diff(np.r_[0, breaks, len(q_owner)])
    run_s = window_s + (sizes - 1) * hop / float(fps)
    return run_s.astype(np.float64), float(sizes[sizes >= 2].sum() / len(q_owner))


def _stacked_features(joints_list: Sequence[np.ndarray], fps: float, window_s: float,
                      hop: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`window_features` of several dances -> (features (m, f), owner (m,), start (m,)), each dancer of
    each dance a distinct owner (numbered across the list)."""
    feats, owners, starts, seen = [], [], [], 0
    for joints in joints_list:
        f, owner, start = window_features(joints, fps, window_s, hop)
        feats.append(f)
        owners.append(owner + seen)
        starts.append(start)
        seen += joints.shape[0]
    if not feats:
        raise ValueError("no dances given")
    return np.concatenate(feats), np.concatenate(owners), np.concatenate(starts)


def copy_report(gen_joints_list: Sequence[np.ndarray], ref_joints_list: Sequence[np.ndarray], fps: float,
                window_s: float = WINDOW_S, hop_frames: int | None = None,
                tolerance_frames: int = TOLERANCE_FRAMES, long_s: float = 1.0) -> dict:
    """The copy measure of generated dances against a database of reference dances.

    ``gen_joints_list``: generated dances, each (n, t, 24, 3) m at ``fps``; ``ref_joints_list``: the
    database's groups, each (n, t, 24, 3) m at ``fps`` (every dancer of every group one clip). Windows,
    hop and tolerance as in :func:`window_features` and :func:`copied_runs`, the same grid for both sets.

    Returns JSON-ready figures: ``windows`` and ``reference_windows`` (counts), ``runs``, ``share_chained``
    (share of windows in runs of 2+ windows), ``run_s_median`` / ``run_s_p90`` / ``run_s_p95`` /
    ``run_s_max`` (s, over runs, lone windows included), ``share_in_long_runs`` (share of windows in runs of
    at least ``long_s`` s, also given) and ``nearest_rms_m_median`` (the median nearest distance as a root
    mean square over the features' numbers, m: 0 for a replay). Figures are NaN when no generated window
    fits.
    """
    hop = default_hop(fps) if hop_frames is None else int(hop_frames)
    ref, ref_owner, ref_start = _stacked_features(ref_joints_list, fps, window_s, hop)
    if len(ref) == 0:
        raise ValueError(f"the reference dances are all shorter than a window ({window_s} s)")
    gen, gen_owner, gen_start = _stacked_features(gen_joints_list, fps, window_s, hop)
    nan = float("nan")
    report = {"windows": int(len(gen)), "reference_windows": int(len(ref)), "runs": 0, "share_chained": nan,
              "run_s_median": nan, "run_s_p90": nan, "run_s_p95": nan, "run_s_max": nan, "long_s": float(long_s),
              "share_in_long_runs": nan, "nearest_rms_m_median": nan}
    if len(gen) == 0:
        return report
    nearest, distance = nearest_windows(gen, ref)
    run_s, share = copied_runs(gen_owner, gen_start, ref_owner, ref_start, nearest, hop, tolerance_frames,
                               fps=fps, window_s=window_s)
    sizes = np.rint((run_s - window_s) * fps / hop).astype(np.int64) + 1
    median, p90, p95 = np.percentile(run_s, [50, 90, 95])
    report.update(runs=int(len(run_s)), share_chained=share, run_s_median=float(median), run_s_p90=float(p90),
                  run_s_p95=float(p95), run_s_max=float(run_s.max()),
                  share_in_long_runs=float(sizes[run_s >= long_s - 1e-9].sum() / len(gen)),
                  nearest_rms_m_median=float(np.median(distance) / np.sqrt(gen.shape[1])))
    return report
