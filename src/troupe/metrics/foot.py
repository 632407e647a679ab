"""PFC, EDGE's physical foot contact score (lower is better).

Dimension legend: ``n`` dancers, ``t`` frames, ``j`` joints (24).

EDGE (Tseng et al., CVPR 2023, ``eval/eval_pfc.py``), for one dancer with pelvis ``r`` and foot
joints left = (l_ankle, l_foot), right = (r_ankle, r_foot):

* root acceleration ``a_k = (r_{k+2} - 2 r_{k+1} + r_k) * fps^2`` (k = 0..t-3); its *up* component
  is clamped at >= 0 (pushing off the floor is free, falling is not), then its Euclidean norm is
  taken and divided by the largest norm of the sequence, so the acceleration term lies in [0, 1];
* foot speed: the *horizontal* displacement of each foot joint from frame k+1 to k+2, in metres
  per frame (EDGE does not divide by the frame time), the minimum over each foot's two joints;
* ``PFC = 1e4 * mean_k(min_left_k * min_right_k * a_k / max a)``.

Because foot speeds are per frame, values compare only at the same frame rate (EDGE: 30 fps).
A dancer whose pelvis never accelerates scores 0: there is no acceleration for the feet to
explain. "Never" means ``max a`` below :data:`STILL_ACCELERATION` (1e-3 m/s^2): EDGE's code
divides 0 by 0 for a still body, and divides round-off by round-off for one whose only
acceleration is clamped away (float32 positions of ~1 m give second differences of ~1e-4 m/s^2
at 30 fps), which would turn noise into a full-size term. Real dances accelerate by m/s^2.
"""

from __future__ import annotations

import numpy as np

from troupe import skeleton
from troupe.constants import HORIZONTAL, UP

#: EDGE multiplies the mean by 1e4 to give readable numbers.
PFC_SCALE = 1e4
#: Largest pelvis acceleration (m/s^2, after the clamp) that still counts as none (module docstring).
STILL_ACCELERATION = 1e-3


def pfc(joints: np.ndarray, fps: int) -> np.ndarray:
    """EDGE's physical foot contact score of each dancer (module docstring).

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres, y up, t >= 3.
        fps: frames per second.

    Returns:
        float64 (n,) >= 0, already multiplied by 1e4. The input is not modified.
    """
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim == 3:
        p = p[None]
    if p.ndim != 4 or p.shape[-2:] != (skeleton.NUM_JOINTS, 3) or p.shape[1] < 3:
        raise ValueError(f"joints must be (n, t >= 3, 24, 3) or (t, 24, 3), got {np.shape(joints)}")
    root = p[:, :, 0, :]  # (n, t, 3)
    acc = (root[:, 2:] - 2.0 * root[:, 1:-1] + root[:, :-2]) * float(fps) ** 2  # (n, t-2, 3)
    acc[..., UP] = np.maximum(acc[..., UP], 0.0)
    acc_norm = np.linalg.norm(acc, axis=-1)  # (n, t-2)
    peak = acc_norm.max(axis=1, keepdims=True)
    acc_norm = np.divide(acc_norm, peak, out=np.zeros_like(acc_norm), where=peak > STILL_ACCELERATION)

    def min_speed(foot: tuple[int, ...]) -> np.ndarray:
        xz = p[:, :, list(foot)][..., list(HORIZONTAL)]  # (n, t, 2, 2)
        return np.linalg.norm(xz[:, 2:] - xz[:, 1:-1], axis=-1).min(axis=-1)  # (n, t-2)

    score = min_speed(skeleton.LEFT_FOOT_JOINTS) * min_speed(skeleton.RIGHT_FOOT_JOINTS) * acc_norm
    return PFC_SCALE * score.mean(axis=1)


def foot_skate(joints: np.ndarray, fps: int, contact_height: float | None = None) -> np.ndarray:
    """Foot skate of each dancer: the mean horizontal speed of a foot while it is in contact.

    A foot joint (:data:`troupe.skeleton.FOOT_JOINTS`: both ankles and both toes) is in
    contact from frame k to k+1 when it is below ``contact_height`` above the floor (y = 0)
    at both frames; the default is the motion layout's contact height (0.1 m), the same
    threshold the model's contact labels use. No speed test: a foot that slides while down
    is exactly what is measured. The value is the mean, over every such (joint, k), of the
    horizontal displacement from k to k+1, in centimetres per frame at ``fps`` (so, like
    PFC, it compares only at one frame rate; 1 cm/frame is 0.3 m/s at 30 fps).

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres, y up, t >= 2.
        fps: frames per second (recorded for the unit; the value is per frame).

    Returns:
        float64 (n,) cm/frame >= 0; NaN for a dancer whose feet never touch the floor.
    """
    from troupe.motion import MotionLayout

    height = MotionLayout.contact_height if contact_height is None else float(contact_height)
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim == 3:
        p = p[None]
    if p.ndim != 4 or p.shape[-2:] != (skeleton.NUM_JOINTS, 3) or p.shape[1] < 2 or int(fps) < 1:
        raise ValueError(f"joints must be (n, t >= 2, 24, 3) or (t, 24, 3) at fps >= 1, got {np.shape(joints)}")
    feet = p[:, :, list(skeleton.FOOT_JOINTS)]  # (n, t, 4, 3)
    down = (feet[:, 1:, :, UP] < height) & (feet[:, :-1, :, UP] < height)  # (n, t-1, 4)
    step = np.linalg.norm(np.diff(feet[..., list(HORIZONTAL)], axis=1), axis=-1)  # (n, t-1, 4) m/frame
    count = down.sum(axis=(1, 2))
    total = np.where(down, step, 0.0).sum(axis=(1, 2))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(count > 0, 100.0 * total / np.maximum(count, 1), np.nan)
