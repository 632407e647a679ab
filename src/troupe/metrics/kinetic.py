"""AIST++ kinetic features: per-joint kinetic energy and energy expenditure.

Dimension legend: ``...`` any batch shape (dancers, groups), ``t`` frames, ``j`` joints (24).
Input joints are world positions in metres, y up, at ``fps`` frames per second.

Definition (AIST++ API ``features/kinetic.py``, also used by Bailando, EDGE and GCD). With
displacements ``d_k = p_k - p_{k-1}`` (k = 1..t-1) and frame time ``dt = 1 / fps``:

* windowed velocity at frame i (i = 1..t-1): ``v_i = mean(d_k for k in [i-w, i+w] ∩ [1, t-1]) / dt``;
* horizontal energy ``|v_i[x, z]|^2``, vertical energy ``v_i[y]^2`` ("energy" is the squared
  speed, m^2/s^2: AIST++ drops the mass and the 1/2);
* windowed acceleration at frame i: ``a_i = mean(acc_k for k in [i-w, i+w] ∩ [1, t-2])`` with
  ``acc_k = (p_{k+1} - 2 p_k + p_{k-1}) / dt^2``; energy expenditure ``|a_i|`` (m/s^2);
* the feature is the mean of each over i = 1..t-1: 72 numbers, joint-major
  ``[j0_h, j0_v, j0_e, j1_h, ...]``.

``published_bug=True`` reproduces the AIST++ API's ``calc_average_acceleration``, which computes
the backward velocity as ``p_k - p_{k-1} / dt`` (operator precedence). Then
``acc_k = ((p_{k+1} - p_k) / dt - (p_k - p_{k-1} / dt)) / dt``, which equals the correct value
plus ``p_k * fps * (fps - 1)``: it grows with the distance from the world origin, so it depends on
where the dance stands. FID_k / Div_k tables computed with that code or its copies (Bailando's,
GCD's and others) include it; we apply it to the positions as given (world coordinates, as GCD does
for AIOZ-GDance; Bailando first subtracts the first frame's pelvis, which you can do before
calling). Velocities are unaffected.

Frame time: ``1 / fps``. The AIST++ code defaults to 1/60 s and GCD's copy to 1/30 s, the rates of
their data, so for their data this is the same number.
"""

from __future__ import annotations

import numpy as np

from troupe import skeleton
from troupe.constants import HORIZONTAL, UP

#: AIST++'s sliding window (frames each side) for the per-dancer kinetic features.
SLIDING_WINDOW = 2
#: GCD's group kinetic features use a window of one frame each side (``GroupKineticFeatures``).
GROUP_SLIDING_WINDOW = 1
#: GCD's log compression of kinetic energies, ``log(1 + LOG_SCALE * x)`` (``m = 1.5`` in its code).
LOG_SCALE = 1.5


def _check_joints(joints: np.ndarray, min_frames: int = 3) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    if j.ndim < 3 or j.shape[-2:] != (skeleton.NUM_JOINTS, 3):
        raise ValueError(f"joints must be (..., t, 24, 3), got {j.shape}")
    if j.shape[-3] < min_frames:
        raise ValueError(f"need at least {min_frames} frames, got {j.shape[-3]}")
    return j


def _window_mean(x: np.ndarray, centres: np.ndarray, w: int, axis_len: int) -> np.ndarray:
    """Mean of ``x[..., k, :, :]`` over k in [c - w, c + w] ∩ [0, axis_len - 1] for each centre c.

    ``x`` is (..., axis_len, j, c); returns (..., len(centres), j, c). Uses a cumulative sum, so the
    cost does not depend on ``w``.
    """
    csum = np.concatenate((np.zeros_like(x[..., :1, :, :]), np.cumsum(x, axis=-3)), axis=-3)
    lo = np.clip(centres - w, 0, axis_len - 1)
    hi = np.clip(centres + w, 0, axis_len - 1)
    count = (hi - lo + 1).astype(np.float64)[:, None, None]
    return (csum[..., hi + 1, :, :] - csum[..., lo, :, :]) / count


def kinetic_energy_per_frame(joints: np.ndarray, fps: int, window: int = SLIDING_WINDOW,
                             published_bug: bool = False) -> np.ndarray:
    """Per-frame AIST++ kinetic quantities (before the time average).

    Args:
        joints: world joint positions (..., t, 24, 3), metres, t >= 3.
        fps: frames per second of ``joints``.
        window: frames each side of the sliding window, >= 1 (AIST++: 2).
        published_bug: reproduce the AIST++ acceleration precedence bug (module docstring).

    Returns:
        float64 (..., t - 1, 24, 3): for frames i = 1..t-1 and each joint, horizontal energy
        (m^2/s^2), vertical energy (m^2/s^2) and energy expenditure (m/s^2). The input is not modified.
    """
    p = _check_joints(joints)
    if int(window) < 1:
        raise ValueError(f"window must be at least 1 frame, got {window}")
    t = p.shape[-3]
    dt = 1.0 / float(fps)
    frames = np.arange(1, t)  # i = 1..t-1

    disp = p[..., 1:, :, :] - p[..., :-1, :, :]  # d_k at index k-1: (..., t-1, j, 3)
    vel = _window_mean(disp, frames - 1, window, t - 1) / dt  # (..., t-1, j, 3)
    horizontal = np.sum(vel[..., list(HORIZONTAL)] ** 2, axis=-1)
    vertical = vel[..., UP] ** 2

    if published_bug:
        v2 = (p[..., 2:, :, :] - p[..., 1:-1, :, :]) / dt
        v1 = p[..., 1:-1, :, :] - p[..., :-2, :, :] / dt  # sic: AIST++'s `p[k] - p[k-1] / dt`
        acc = (v2 - v1) / dt
    else:
        acc = (p[..., 2:, :, :] - 2.0 * p[..., 1:-1, :, :] + p[..., :-2, :, :]) / dt ** 2
    # acc_k at index k-1 for k = 1..t-2; the window of frame i covers k in [i-w, i+w] ∩ [1, t-2]
    acc_mean = _window_mean(acc, frames - 1, window, t - 2)
    expenditure = np.linalg.norm(acc_mean, axis=-1)
    return np.stack((horizontal, vertical, expenditure), axis=-1)


def mean_features(per_frame: np.ndarray) -> np.ndarray:
    """(..., t - 1, 24, 3) per-frame quantities of :func:`kinetic_energy_per_frame` -> (..., 72)
    AIST++ features: their means over frames, joint-major."""
    mean = np.asarray(per_frame).mean(axis=-3)
    return mean.reshape(*mean.shape[:-2], 3 * skeleton.NUM_JOINTS)


def log_frame_features(per_frame: np.ndarray) -> np.ndarray:
    """(..., t - 1, 24, 3) per-frame quantities -> (..., t - 1, 72) GCD's ``log(1 + 1.5 x)``, joint-major."""
    logged = np.log1p(LOG_SCALE * np.asarray(per_frame))
    return logged.reshape(*logged.shape[:-2], 3 * skeleton.NUM_JOINTS)


def kinetic_features(joints: np.ndarray, fps: int, published_bug: bool = False) -> np.ndarray:
    """AIST++ kinetic features of each dancer (the input of FID_k and Div_k).

    Args:
        joints: world joint positions (..., t, 24, 3), metres, t >= 3.
        fps: frames per second.
        published_bug: reproduce the AIST++ acceleration bug (module docstring).

    Returns:
        float64 (..., 72): per joint mean horizontal energy (m^2/s^2), mean vertical energy
        (m^2/s^2), mean energy expenditure (m/s^2), joint-major.
    """
    return mean_features(kinetic_energy_per_frame(joints, fps, SLIDING_WINDOW, published_bug))


def frame_kinetic_features(joints: np.ndarray, fps: int, published_bug: bool = False) -> np.ndarray:
    """GCD's per-frame kinetic features (the input of GMC): ``log(1 + 1.5 x)`` of each per-frame
    quantity of :func:`kinetic_energy_per_frame` (window 2).

    Args:
        joints: world joint positions (..., t, 24, 3), metres, t >= 3.
        fps: frames per second.
        published_bug: reproduce the AIST++ acceleration bug.

    Returns:
        float64 (..., t - 1, 72), non-negative, joint-major.
    """
    return log_frame_features(kinetic_energy_per_frame(joints, fps, SLIDING_WINDOW, published_bug))


def group_kinetic_features(joints: np.ndarray, fps: int, published_bug: bool = False) -> np.ndarray:
    """GCD's group-level kinetic features of one group (the input of GMR).

    Per joint and quantity: the per-frame values of :func:`kinetic_energy_per_frame` with a window
    of one frame (GCD's ``GroupKineticFeatures``), averaged over frames and dancers, then
    ``log(1 + 1.5 * mean)`` (the log is taken after the average, as in GCD's code).

    Args:
        joints: world joint positions of one group (n, t, 24, 3), metres, t >= 3.
        fps: frames per second.
        published_bug: reproduce the AIST++ acceleration bug.

    Returns:
        float64 (72,), joint-major.
    """
    j = _check_joints(joints)
    if j.ndim != 4:
        raise ValueError(f"group joints must be (n, t, 24, 3), got {j.shape}")
    per_frame = kinetic_energy_per_frame(j, fps, GROUP_SLIDING_WINDOW, published_bug)
    return np.log1p(LOG_SCALE * per_frame.mean(axis=(0, 1))).reshape(3 * skeleton.NUM_JOINTS)
