"""The turn layer (``ModelConfig.turn_layer``): a dancer's turns kept apart from its body's motion.

A dancer's *heading* is the yaw of its root's z axis, atan2(x, z), unwrapped over time (a full spin
is 2 pi, not 0). Its *slow heading* is that heading's running median over :data:`TURN_MEDIAN_S`
seconds: the pivots, spins and facing changes, kept as sharp as they are (a median keeps a step where a
mean would spread it over the whole window), without the twists of the hips that a step or a sway makes
(oscillations shorter than the window, which stay with the body they belong to).

Why: a decoder that draws each 8-s window from a phase prior cannot place a turn at an uncertain time;
it regresses it into a slow spin and wobbles (the shipped model turned faster than 10 degrees/s on 74 %
of frames, the data 19 %). So a model with the turn layer learns bodies without their slow heading
(:func:`turn_free` of every training clip), and generation gives each dancer a slow heading drawn from
the data's own phrases (:mod:`troupe.generate.turn_plan`).
Legend: ``n`` dancers, ``t`` frames; angles in radians unless named ``_deg``.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.ndimage import median_filter

from troupe import skeleton

#: The running median's window (seconds) that separates a turn from a twist: a 180-degree pivot within a
#: count is kept whole, a hip twist that swings back within the window is not. On the train split of
#: ``troupe data synth --groups 100 --seed 0`` the heading that is left is under 0.01 degrees for most dancers
#: (the 90th percentile of its range per clip: 3 degrees): the data turn and hold, they hardly twist.
TURN_MEDIAN_S = 0.5


def heading(smpl_poses: np.ndarray) -> np.ndarray:
    """SMPL poses (n, t, 72) (or root orientations (n, t, 3)) axis-angle -> unwrapped heading (n, t)
    radians, float64."""
    root = np.ascontiguousarray(np.asarray(smpl_poses)[..., :3], np.float32)
    mat = skeleton.axis_angle_to_matrix(torch.from_numpy(root)).numpy()
    yaw = np.arctan2(mat[..., 0, 2], mat[..., 2, 2]).astype(np.float64)
    return np.unwrap(yaw, axis=-1)


def slow_heading(yaw: np.ndarray, fps: int) -> np.ndarray:
    """Unwrapped heading (..., t) -> its slow part (..., t): the running median over :data:`TURN_MEDIAN_S`
    (an odd number of frames, at least 3; the ends repeat the first and last frames)."""
    yaw = np.asarray(yaw, np.float64)
    size = max(3, int(round(TURN_MEDIAN_S * fps)) | 1)
    return median_filter(yaw, size=(1,) * (yaw.ndim - 1) + (size,), mode="nearest")


def turn(smpl_poses: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Poses (n, t, 72) with every frame's root turned about the vertical by ``yaw`` (n, t) radians
    (positive: +z toward +x, as :func:`heading` counts). Returns a new float32 array; the root's
    translation and every other joint's rotation are untouched, so the body turns about its pelvis."""
    poses = np.array(smpl_poses, np.float32)
    spin = np.zeros(poses.shape[:-1] + (3,), np.float32)
    spin[..., 1] = yaw
    mat = skeleton.axis_angle_to_matrix(torch.from_numpy(spin)) @ skeleton.axis_angle_to_matrix(
        torch.from_numpy(np.ascontiguousarray(poses[..., :3])))
    poses[..., :3] = skeleton.matrix_to_axis_angle(mat).numpy()
    return poses


def turn_free(smpl_poses: np.ndarray, fps: int) -> np.ndarray:
    """Poses (n, t, 72) without their slow heading: each frame turned by minus :func:`slow_heading`, so the
    dancer faces +z apart from its twists. What a model with ``ModelConfig.turn_layer`` learns."""
    return turn(smpl_poses, -slow_heading(heading(smpl_poses), fps))
