"""Rotation helpers and analytic two-bone leg IK on the SMPL skeleton, in NumPy.

The synthetic choreographer places feet on the floor and solves the legs from them,
so a planted foot stays exactly where it was put. Everything is vectorised over a
leading frame axis ``t``; rotations are (t, 3, 3) matrices, positions (t, 3) metres,
y up, angles in radians unless a name ends in ``_deg``.

The leg of side ``s`` (``"l"`` or ``"r"``) is hip -> knee -> ankle -> foot (the toe
joint, SMPL's ``*_foot``). The knee is a hinge about its local x axis (flexion
positive, the shin swinging back); the hip is a ball joint; the ankle turns the foot
to the orientation asked for.
"""

from __future__ import annotations

import numpy as np

from troupe import skeleton

J = skeleton.JOINT_INDEX
#: Reflection across the body's sagittal plane (x -> -x): the right side's rotation
#: is ``MIRROR @ R_left @ MIRROR``.
MIRROR = np.diag([-1.0, 1.0, 1.0])


def rot_x(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about x by angles ``a`` (...) radians."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, -s], -1), np.stack([z, s, c], -1)], -2)


def rot_y(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about y (the vertical) by angles ``a`` (...) radians."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, z, s], -1), np.stack([z, o, z], -1), np.stack([-s, z, c], -1)], -2)


def rot_z(a: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about z by angles ``a`` (...) radians."""
    a = np.asarray(a, dtype=np.float64)
    c, s = np.cos(a), np.sin(a)
    o, z = np.ones_like(a), np.zeros_like(a)
    return np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)


def euler_xyz(angles: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) ``Rx(a0) Ry(a1) Rz(a2)`` from angles (..., 3) radians."""
    return rot_x(angles[..., 0]) @ rot_y(angles[..., 1]) @ rot_z(angles[..., 2])


def mirrored(rot: np.ndarray) -> np.ndarray:
    """The left-right mirror image (..., 3, 3) of rotations (..., 3, 3)."""
    return MIRROR @ rot @ MIRROR


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def foot_rotation(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    """Global foot orientations (t, 3, 3): heading ``yaw`` about y, then ``pitch`` about the
    foot's own x axis (positive lifts the heel, the toe pointing down)."""
    return rot_y(yaw) @ rot_x(pitch)


def ankle_from_toe(side: str, toe: np.ndarray, foot_rot: np.ndarray) -> np.ndarray:
    """Ankle positions (t, 3) for toe-joint positions (t, 3) and global foot rotations (t, 3, 3)."""
    offset = skeleton.REST_OFFSETS[J[f"{side}_foot"]].astype(np.float64)
    return toe - np.einsum("tab,b->ta", foot_rot, offset)


def leg_lengths(side: str) -> tuple[float, float]:
    """Shortest and longest hip-to-ankle distance (m) the knee allows (flexion 150 and 0 degrees)."""
    o1 = skeleton.REST_OFFSETS[J[f"{side}_knee"]].astype(np.float64)
    o2 = skeleton.REST_OFFSETS[J[f"{side}_ankle"]].astype(np.float64)
    lengths = [np.linalg.norm(o1 + rot_x(np.deg2rad(a)) @ o2) for a in (150.0, 0.0)]
    return float(lengths[0]), float(lengths[1])


def hip_position(side: str, pelvis: np.ndarray, pelvis_rot: np.ndarray) -> np.ndarray:
    """World hip-joint positions (t, 3) of a pelvis at (t, 3) with rotations (t, 3, 3)."""
    offset = skeleton.REST_OFFSETS[J[f"{side}_hip"]].astype(np.float64)
    return pelvis + np.einsum("tab,b->ta", pelvis_rot, offset)


def solve_leg(side: str, pelvis: np.ndarray, pelvis_rot: np.ndarray, ankle: np.ndarray,
              foot_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Local rotations (hip, knee, ankle), each (t, 3, 3), that put the ankle at ``ankle`` (t, 3)
    and give the foot the global rotation ``foot_rot`` (t, 3, 3).

    The knee bends in the plane that holds the foot's lateral axis as its hinge, so the
    knee tracks over the toes. A target beyond the leg's reach is met along the same
    line at full stretch (callers keep targets within :func:`leg_lengths`).
    """
    o1 = skeleton.REST_OFFSETS[J[f"{side}_knee"]].astype(np.float64)
    o2 = skeleton.REST_OFFSETS[J[f"{side}_ankle"]].astype(np.float64)
    hip = hip_position(side, pelvis, pelvis_rot)
    d = np.einsum("tba,tb->ta", pelvis_rot, ankle - hip)  # in the pelvis frame
    dist = np.linalg.norm(d, axis=-1)
    # |o1 + Rx(k) o2|^2 = |o1|^2 + |o2|^2 + 2 (k0 + a cos k + b sin k); solve for the knee angle k
    k0 = o1[0] * o2[0]
    a = o1[1] * o2[1] + o1[2] * o2[2]
    b = o1[2] * o2[1] - o1[1] * o2[2]
    amp, phi = np.hypot(a, b), np.arctan2(b, a)
    shortest, longest = leg_lengths(side)
    dist_c = np.clip(dist, shortest, longest - 1e-6)
    q = ((dist_c ** 2 - o1 @ o1 - o2 @ o2) / 2 - k0) / amp
    knee = phi + np.arccos(np.clip(q, -1.0, 1.0))
    knee = np.clip(knee, max(phi, 0.0), np.deg2rad(150.0))
    rk = rot_x(knee)
    v = o1 + np.einsum("tab,b->ta", rk, o2)  # the leg vector in the rest-aligned hip frame
    ex = np.broadcast_to(np.array([1.0, 0.0, 0.0]), v.shape)
    hinge = np.einsum("tba,tb->ta", pelvis_rot, foot_rot[..., :, 0])  # foot's lateral axis, pelvis frame
    src = _frame(_unit(v), ex)
    dst = _frame(_unit(d), hinge)
    rh = dst @ np.swapaxes(src, -1, -2)
    ra = np.swapaxes(pelvis_rot @ rh @ rk, -1, -2) @ foot_rot
    return rh, rk, ra


def _frame(axis: np.ndarray, hint: np.ndarray) -> np.ndarray:
    """Orthonormal frames (t, 3, 3) with columns (axis, hint made orthogonal to it, their cross)."""
    w = _unit(hint - (hint * axis).sum(-1, keepdims=True) * axis)
    return np.stack((axis, w, np.cross(axis, w)), axis=-1)


def max_pelvis_height(side: str, pelvis_xz: np.ndarray, pelvis_rot: np.ndarray, ankle: np.ndarray,
                      reach: float) -> np.ndarray:
    """Highest pelvis y (t,) at which the hip of ``side`` is within ``reach`` metres of ``ankle`` (t, 3),
    for a pelvis at horizontal position ``pelvis_xz`` (t, 2) with rotations (t, 3, 3)."""
    offset = np.einsum("tab,b->ta", pelvis_rot, skeleton.REST_OFFSETS[J[f"{side}_hip"]].astype(np.float64))
    horiz = np.hypot(pelvis_xz[:, 0] + offset[:, 0] - ankle[:, 0], pelvis_xz[:, 1] + offset[:, 2] - ankle[:, 2])
    vertical = np.sqrt(np.maximum(reach ** 2 - horiz ** 2, 0.05 ** 2))
    return ankle[:, 1] - offset[:, 1] + vertical
