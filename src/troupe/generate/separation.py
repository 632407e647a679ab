"""Keeping dancers apart after generation: pelvis spacing, then body (capsule) overlap.

Dimension legend: ``n`` dancers, ``t`` frames. :func:`resolve_collisions` works on floor paths
(n, t, 2) metres; :func:`separate_bodies` on world joints (n, t, 24, 3) with their root
translation, and reads and writes a scratch array (:mod:`troupe.spill`, best laid out frame-major) in
blocks of frames.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import cKDTree

from troupe import skeleton, spill

#: Pelvises closer than this (m) after generation are pushed apart.
MIN_DISTANCE = 0.7


#: Frames (Gaussian sigma) over which :func:`resolve_collisions` smooths each push in time, and over
#: which it smooths the paths whose separation gives the push's direction. Two dancers whose
#: predicted paths meet and then stay on one spot have a separation of a few centimetres whose
#: direction turns from frame to frame; pushed along it and smoothed over 4 frames, they were
#: shoved back and forth at up to 4.3 m/s (the data's roots: under 3 m/s) for seconds. Along the
#: separation of the paths smoothed over a second, and with pushes spread over 12 frames, they
#: step apart at up to 1.3 m/s.
PATH_PUSH_SIGMA = 12.0
PATH_DIRECTION_SIGMA = 30.0


def resolve_collisions(root_xz: np.ndarray, min_distance: float = MIN_DISTANCE, iterations: int = 32) -> np.ndarray:
    """Push apart pelvises closer than ``min_distance`` (root paths (n, t, 2), m); returns new paths.

    Each iteration finds close pairs per frame with a k-d tree, moves both dancers apart along
    their separation in the paths smoothed over :data:`PATH_DIRECTION_SIGMA` frames (a direction
    that does not turn from frame to frame when the two paths nearly coincide), and smooths the
    corrections over time (:data:`PATH_PUSH_SIGMA` frames) so nobody jitters.
    """
    paths = root_xz.astype(np.float64).copy()
    n, t, _ = paths.shape
    if n < 2:
        return paths.astype(root_xz.dtype)
    for _ in range(iterations):
        push = np.zeros_like(paths)
        hits = 0
        steady = gaussian_filter1d(paths, sigma=PATH_DIRECTION_SIGMA, axis=1, mode="nearest")
        for f in range(t):
            pairs = cKDTree(paths[:, f]).query_pairs(min_distance, output_type="ndarray")
            if len(pairs) == 0:
                continue
            hits += len(pairs)
            dist = np.linalg.norm(paths[pairs[:, 1], f] - paths[pairs[:, 0], f], axis=-1, keepdims=True)
            ds = steady[pairs[:, 1], f] - steady[pairs[:, 0], f]
            dn = np.linalg.norm(ds, axis=-1, keepdims=True)
            unit = np.where(dn > 1e-6, ds / np.maximum(dn, 1e-6), np.array([[1.0, 0.0]]))
            shove = 0.5 * (min_distance * 1.05 - dist) * unit
            np.add.at(push[:, f], pairs[:, 0], -shove)
            np.add.at(push[:, f], pairs[:, 1], shove)
        if hits == 0:
            break
        paths += gaussian_filter1d(push, sigma=PATH_PUSH_SIGMA, axis=1, mode="nearest") * 2.0
    return paths.astype(root_xz.dtype)


def _dancers_near(xz: np.ndarray, moved: np.ndarray, margin: float) -> np.ndarray:
    """Indices of dancers whose floor bounding box over ``xz`` (n, f, 2) comes within ``margin`` m
    of the box of any dancer in ``moved`` (those included)."""
    lo, hi = xz.min(axis=1), xz.max(axis=1)  # (n, 2)
    near = np.zeros(len(xz), bool)
    for start in range(0, len(moved), 256):
        m = moved[start:start + 256]
        overlap = np.all((lo[:, None] <= hi[None, m] + margin) & (lo[None, m] - margin <= hi[:, None]), axis=-1)
        near |= overlap.any(axis=1)
    near[moved] = True
    return np.flatnonzero(near)


#: Frames (Gaussian sigma) over which the capsule pass smooths each push in time.
BODY_PUSH_SIGMA = 4.0
#: Frames a push reaches either side: scipy's Gaussian filter truncates its kernel at 4 sigma.
BODY_PUSH_REACH = int(4.0 * BODY_PUSH_SIGMA + 0.5)


#: Rounds of :func:`separate_bodies`' passes: a round that ends with bodies still touching (a dense crowd's
#: outstretched arms: 64 match-engine dancers on keyframed formations) starts again from every frame and dancer.
SEPARATION_ROUNDS = 3


def separate_bodies(joints: np.ndarray, root: np.ndarray, iterations: int = 64, step: float = 0.12,
                    in_place: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Move dancers apart wherever their capsule bodies intersect (troupe.metrics' TIF test).

    Per iteration, every intersecting (frame, i, j) pushes i and j ``step`` m apart along their
    pelvis separation; the pushes are smoothed over time (BODY_PUSH_SIGMA frames) so nobody jitters.
    Each later iteration looks only near the last pushes; after ``iterations`` of them with bodies still
    touching, a new round looks at every frame again (at most SEPARATION_ROUNDS rounds).
    Returns new joints (n, t, 24, 3) and root (n, t, 3); the poses are unchanged. ``in_place``
    moves ``joints`` itself (for a scratch array: it is read and written in blocks, never whole).
    """
    from troupe.metrics import intersecting_pairs

    joints, root = (joints if in_place else joints.copy()), root.copy()
    every = np.arange(joints.shape[1]), np.arange(joints.shape[0])
    frames, who = every
    for it in range(SEPARATION_ROUNDS * iterations):
        if it and it % iterations == 0:  # a round ended with bodies still touching: look everywhere again
            frames, who = every
        hits = _hits_in_blocks(joints, who, frames, intersecting_pairs)
        if len(hits) == 0:
            break
        f, i, j = hits.T
        # a push reaches BODY_PUSH_REACH frames either side: only those frames can change or collide
        # anew, and only between a pushed dancer and those whose floor boxes come within 1.5 m of it there
        near = np.zeros(joints.shape[1], bool)
        for k in range(-BODY_PUSH_REACH, BODY_PUSH_REACH + 1):
            near[np.clip(f + k, 0, joints.shape[1] - 1)] = True
        frames = np.flatnonzero(near)
        who = _dancers_near(root[:, frames][..., [0, 2]], np.unique(np.concatenate((i, j))), margin=1.5)
        d = root[j, f][:, [0, 2]] - root[i, f][:, [0, 2]]
        dist = np.linalg.norm(d, axis=-1, keepdims=True)
        unit = np.where(dist > 1e-6, d / np.maximum(dist, 1e-6), np.array([[1.0, 0.0]]))
        push = np.zeros(root.shape[:2] + (2,))
        np.add.at(push, (i, f), -0.5 * step * unit)
        np.add.at(push, (j, f), 0.5 * step * unit)
        push = gaussian_filter1d(push, sigma=BODY_PUSH_SIGMA, axis=1, mode="nearest") * 3.0
        root[..., [0, 2]] += push.astype(root.dtype)
        _shift_in_blocks(joints, push)
    return joints, root


#: Bytes of joints a frame block may hold in memory.
BLOCK_BYTES = 16 << 20


def _frames_per_block(bytes_per_frame: int) -> int:
    """Frames per block so that a block holds at most :data:`BLOCK_BYTES` (at least one frame)."""
    return max(1, BLOCK_BYTES // max(bytes_per_frame, 1))


def _shift_in_blocks(joints: np.ndarray, push: np.ndarray) -> None:
    """Add the floor shifts ``push`` (n, t, 2) m to every joint of ``joints`` (n, t, 24, 3) in place,
    only on frames where some dancer moves, a block of frames (about 16 MB) at a time."""
    moved = np.flatnonzero(np.abs(push).max(axis=(0, 2)) > 0)
    step = _frames_per_block(joints.shape[0] * skeleton.NUM_JOINTS * 3 * joints.dtype.itemsize)
    for start in range(0, len(moved), step):
        fr = moved[start:start + step]
        block = np.asarray(joints[:, fr])
        block[..., [0, 2]] += push[:, fr][:, :, None, :].astype(joints.dtype)
        joints[:, fr] = block
        spill.release(joints)


def _hits_in_blocks(joints: np.ndarray, who: np.ndarray, frames: np.ndarray, find) -> np.ndarray:
    """``find`` (intersecting_pairs) over dancers ``who`` and ``frames`` of ``joints``, read in blocks of
    frames so that at most about 16 MB of joints are in memory -> (k, 3) rows (frame, i, j) in
    ``joints``' own indices."""
    # each frame read holds every dancer's joints, then a float64 copy of those in ``who``
    step = _frames_per_block((joints.shape[0] * joints.dtype.itemsize + len(who) * 8) * skeleton.NUM_JOINTS * 3)
    out = []
    for start in range(0, len(frames), step):
        fr = frames[start:start + step]
        block = np.asarray(joints[:, fr])[who] if len(who) < joints.shape[0] else np.asarray(joints[:, fr])
        hits = find(block)
        if len(hits):
            out.append(np.stack((fr[hits[:, 0]], who[hits[:, 1]], who[hits[:, 2]]), axis=1))
        spill.release(joints)
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)

