"""Body intersections between dancers and TIF (trajectory intersection frequency).

Dimension legend: ``n`` dancers, ``t`` frames, ``j`` joints (24), ``b`` bones (23), ``p`` candidate
(frame, dancer, dancer) triples.

The papers test SMPL *meshes* for intersection. With joints only, each body is the union of 23
capsules, one around each SMPL bone (parent joint to child joint) with the radius in
:data:`BONE_RADII`: rough half-thicknesses of the neutral SMPL body, a little inside its surface,
so bodies that only touch are not counted. Two dancers intersect on a frame when any capsule of
one overlaps any capsule of the other (segment distance < sum of radii).

To stay fast for hundreds of dancers the test runs in three phases: a ``scipy.spatial.cKDTree``
over pelvis positions (all frames of a chunk in one tree, with time as a fourth coordinate far
larger than any body) keeps pairs whose pelvises are within twice the largest body radius; an
axis-aligned bounding box test of the two bodies drops most of those, and one of each pair of
capsules most bone pairs; the capsule-capsule test (closest points of two segments, vectorised)
decides the rest.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from troupe import skeleton

#: Capsule radius (metres) of the bone ending at each joint (the bone is parent -> that joint).
BONE_RADII: dict[str, float] = {
    "l_hip": 0.09, "r_hip": 0.09,  # pelvis to hips: the hip block
    "spine1": 0.11,  # pelvis to lower spine: belly
    "l_knee": 0.075, "r_knee": 0.075,  # thighs
    "spine2": 0.12, "spine3": 0.12,  # abdomen and chest
    "l_ankle": 0.05, "r_ankle": 0.05,  # shins
    "l_foot": 0.045, "r_foot": 0.045,  # feet
    "neck": 0.06,
    "l_collar": 0.07, "r_collar": 0.07,  # upper chest towards the shoulders
    "head": 0.095,  # neck to head joint; the head is roughly a 0.19 m ball
    "l_shoulder": 0.06, "r_shoulder": 0.06,  # collar to shoulder: the deltoid
    "l_elbow": 0.045, "r_elbow": 0.045,  # upper arms
    "l_wrist": 0.04, "r_wrist": 0.04,  # forearms
    "l_hand": 0.035, "r_hand": 0.035,  # hands
}
_PARENT = np.array([p for p, _ in skeleton.BONES])
_CHILD = np.array([c for _, c in skeleton.BONES])
_RADII = np.array([BONE_RADII[skeleton.JOINT_NAMES[c]] for c in _CHILD])
_RADIUS_SUM = _RADII[:, None] + _RADII[None, :]  # (b, b)
#: Candidate pairs tested per vectorised narrow-phase step (bounds memory to ~100 MB).
NARROW_CHUNK = 1024
#: Points per k-d tree in the broad phase (frames are processed in chunks of about this many).
BROAD_CHUNK = 200_000


def segment_distance(p1: np.ndarray, q1: np.ndarray, p2: np.ndarray, q2: np.ndarray) -> np.ndarray:
    """Shortest distance between segments [p1, q1] and [p2, q2], element-wise.

    All inputs broadcast to (..., 3) metres; returns (...,). Zero-length segments are points.
    (Closest points of two segments by clamping, Ericson, Real-Time Collision Detection, 5.1.9.)
    """
    d1, d2, r = q1 - p1, q2 - p2, p1 - p2
    a = np.einsum("...c,...c->...", d1, d1)
    e = np.einsum("...c,...c->...", d2, d2)
    f = np.einsum("...c,...c->...", d2, r)
    c = np.einsum("...c,...c->...", d1, r)
    b = np.einsum("...c,...c->...", d1, d2)
    tiny = 1e-12
    point1, point2 = a <= tiny, e <= tiny
    safe_a, safe_e = np.where(point1, 1.0, a), np.where(point2, 1.0, e)
    denom = a * e - b * b  # >= 0; 0 for parallel segments
    s = np.where(denom > tiny, np.clip((b * f - c * e) / np.where(denom > tiny, denom, 1.0), 0.0, 1.0), 0.0)
    t = (b * s + f) / safe_e
    s = np.where(t < 0.0, np.clip(-c / safe_a, 0.0, 1.0), np.where(t > 1.0, np.clip((b - c) / safe_a, 0.0, 1.0), s))
    t = np.clip(t, 0.0, 1.0)
    s = np.where(point1, 0.0, np.where(point2, np.clip(-c / safe_a, 0.0, 1.0), s))
    t = np.where(point2, 0.0, np.where(point1, np.clip(f / safe_e, 0.0, 1.0), t))
    closest1 = p1 + d1 * s[..., None]
    closest2 = p2 + d2 * t[..., None]
    return np.linalg.norm(closest1 - closest2, axis=-1)


def _bodies_intersect(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a, b: joints (p, 24, 3) of the two dancers of each candidate -> bool (p,).

    Only bone pairs whose capsule bounding boxes overlap get the exact segment distance.
    """
    out = np.zeros(a.shape[0], dtype=bool)
    for start in range(0, a.shape[0], NARROW_CHUNK):
        sa, sb = a[start:start + NARROW_CHUNK], b[start:start + NARROW_CHUNK]
        boxes = []
        for body in (sa, sb):
            ends = np.stack((body[:, _PARENT], body[:, _CHILD]))  # (2, p, b, 3)
            boxes.append((ends.min(axis=0) - _RADII[:, None], ends.max(axis=0) + _RADII[:, None]))
        (lo_a, hi_a), (lo_b, hi_b) = boxes
        near = np.all((lo_a[:, :, None] <= hi_b[:, None, :]) & (lo_b[:, None, :] <= hi_a[:, :, None]), axis=-1)
        cand, bone_a, bone_b = np.nonzero(near)  # (q,) each
        dist = segment_distance(sa[cand, _PARENT[bone_a]], sa[cand, _CHILD[bone_a]],
                                sb[cand, _PARENT[bone_b]], sb[cand, _CHILD[bone_b]])
        hit = cand[dist < _RADIUS_SUM[bone_a, bone_b]]
        out[start + hit] = True
    return out


def intersecting_pairs(joints: np.ndarray) -> np.ndarray:
    """All (frame, dancer, dancer) triples whose capsule bodies intersect.

    Args:
        joints: world joint positions of one group (n, t, 24, 3), metres.

    Returns:
        int64 (k, 3) rows ``(frame, i, j)`` with i < j, sorted. The input is not modified.
    """
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim != 4 or p.shape[-2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"joints must be (n, t, 24, 3), got {p.shape}")
    n, t = p.shape[:2]
    if n < 2 or t < 1:
        return np.zeros((0, 3), dtype=np.int64)
    pelvis = p[:, :, 0, :]  # (n, t, 3)
    reach = np.linalg.norm(p - pelvis[:, :, None, :], axis=-1).max() + _RADII.max()
    lo = p.min(axis=2) - _RADII.max()  # (n, t, 3) bounding boxes
    hi = p.max(axis=2) + _RADII.max()
    frame_gap = 4.0 * reach + 1.0  # any two frames are further apart than any candidate pair
    frames_per_chunk = max(1, BROAD_CHUNK // n)
    found = []
    for f0 in range(0, t, frames_per_chunk):
        f1 = min(t, f0 + frames_per_chunk)
        # points ordered (frame, dancer): index = (frame - f0) * n + dancer
        pts = np.concatenate((pelvis[:, f0:f1].transpose(1, 0, 2).reshape(-1, 3),
                              np.repeat(np.arange(f0, f1) * frame_gap, n)[:, None]), axis=1)
        pairs = cKDTree(pts).query_pairs(2.0 * reach, output_type="ndarray")
        if pairs.size == 0:
            continue
        frame = pairs[:, 0] // n + f0
        i, j = pairs[:, 0] % n, pairs[:, 1] % n  # same frame, so i < j
        overlap = np.all((lo[i, frame] <= hi[j, frame]) & (lo[j, frame] <= hi[i, frame]), axis=-1)
        frame, i, j = frame[overlap], i[overlap], j[overlap]
        hit = _bodies_intersect(p[i, frame], p[j, frame])
        found.append(np.stack((frame[hit], i[hit], j[hit]), axis=1))
    if not found:
        return np.zeros((0, 3), dtype=np.int64)
    out = np.concatenate(found).astype(np.int64)
    return out[np.lexsort((out[:, 2], out[:, 1], out[:, 0]))]


def tif(joints: np.ndarray) -> float:
    """Trajectory intersection frequency of one group: the number of intersecting dancer pairs
    summed over frames, divided by the number of frames (0 for a single dancer).

    Args:
        joints: world joint positions (n, t, 24, 3), metres.

    Returns:
        Intersecting pairs per frame (float >= 0).
    """
    p = np.asarray(joints)
    return float(intersecting_pairs(p).shape[0]) / float(max(p.shape[1], 1))
