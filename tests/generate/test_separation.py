"""The capsule pass (troupe.generate.separation.separate_bodies): how far a push reaches, and a crowd it clears."""

import numpy as np
from scipy.ndimage import gaussian_filter1d

from troupe import metrics, skeleton
from troupe.generate.separation import BODY_PUSH_REACH, BODY_PUSH_SIGMA, separate_bodies


def test_the_pass_rechecks_every_frame_a_push_moves():
    """A push spreads over exactly BODY_PUSH_REACH frames either side (a pass that re-checked
    fewer left contacts it had made itself in the 64-dancer keyframe benchmark)."""
    impulse = np.zeros(101)
    impulse[50] = 1.0
    moved = np.flatnonzero(gaussian_filter1d(impulse, sigma=BODY_PUSH_SIGMA, mode="nearest") > 0)
    assert moved.min() == 50 - BODY_PUSH_REACH and moved.max() == 50 + BODY_PUSH_REACH


def test_a_tight_swaying_crowd_comes_out_without_contacts():
    rng = np.random.default_rng(0)
    n, t = 9, 90
    poses = np.zeros((n, t, 72), np.float32)
    poses[..., 16 * 3 + 2] = -1.2  # arms out to the sides (shoulders about z)
    poses[..., 17 * 3 + 2] = 1.2
    grid = np.stack(np.meshgrid(np.arange(3), np.arange(3)), -1).reshape(-1, 2) * 0.45  # arm spans overlap
    sway = 0.1 * np.sin(2 * np.pi * (np.arange(t)[None] / 30.0 + rng.uniform(0, 1, (n, 1))))
    root = np.zeros((n, t, 3), np.float32)
    root[..., 0] = grid[:, None, 0] + sway
    root[..., 1] = 0.95
    root[..., 2] = grid[:, None, 1]
    joints = skeleton.smpl_to_joints(poses, root)
    assert metrics.tif(joints) > 1.0
    out, new_root = separate_bodies(joints, root)
    assert metrics.tif(out) == 0.0
    # bodies move rigidly with their roots, and only sideways
    assert np.allclose(out - new_root[:, :, None], joints - root[:, :, None], atol=1e-5)
    assert np.allclose(new_root[..., 1], root[..., 1])
