"""The per-frame motion vector the model sees, and its normaliser.

One :class:`MotionLayout` owns how a frame is packed and split; nobody else
hard-codes offsets into it. The default layout, per frame::

    root_trans   3    pelvis world position (m)
    rot6d      144    24 local joint rotations, 6D (see troupe.skeleton)
    positions   72    joint positions relative to the pelvis' floor point (x, z minus
                      the pelvis' x, z; y kept), m
    velocities  72    frame-to-frame change of ``positions`` times fps, m/s
    contacts     4    foot contact labels in {0, 1} for skeleton.FOOT_JOINTS

``positions``, ``velocities`` and ``contacts`` are derived from the first two, so
unpacking to SMPL parameters needs only ``root_trans`` and ``rot6d``; the derived
blocks are there because the paper's losses and its global motion predictor use
them. Dimension legend: ``...`` any batch shape, ``t`` frames, ``d`` frame size.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d
from scipy.signal import find_peaks

from troupe import skeleton
from troupe.constants import FPS

#: (name, size) of each block of the frame vector, in order.
BLOCKS: tuple[tuple[str, int], ...] = (
    ("root_trans", 3),
    ("rot6d", skeleton.NUM_JOINTS * 6),
    ("positions", skeleton.NUM_JOINTS * 3),
    ("velocities", skeleton.NUM_JOINTS * 3),
    ("contacts", len(skeleton.FOOT_JOINTS)),
)


@dataclass(frozen=True)
class MotionLayout:
    """Packs SMPL motion into frame vectors (..., t, d) and splits them back.

    Attributes:
        fps: frame rate used for velocities.
        contact_height: a foot joint counts as in contact when it is below this
            height above the floor (m) ...
        contact_speed: ... and moves slower than this (m/s). 0.1 m / 0.4 m/s are the
            values common in motion-synthesis code (e.g. GCD/EDGE use a velocity test).
    """

    fps: int = FPS
    contact_height: float = 0.1
    contact_speed: float = 0.4

    @property
    def slices(self) -> dict[str, slice]:
        """Name -> slice of the frame vector."""
        out, start = {}, 0
        for name, size in BLOCKS:
            out[name] = slice(start, start + size)
            start += size
        return out

    @property
    def dim(self) -> int:
        """Size d of one frame vector."""
        return sum(size for _, size in BLOCKS)

    # ------------------------------------------------------------------ packing
    def derive(self, rot6d: torch.Tensor, root_trans: torch.Tensor) -> dict[str, torch.Tensor]:
        """World joints and the derived blocks from rotations and translation.

        Args:
            rot6d: (..., t, 24, 6) local rotations.
            root_trans: (..., t, 3) pelvis world position, m.
        Returns:
            dict with ``joints`` (..., t, 24, 3) world positions, and ``positions``,
            ``velocities`` (..., t, 24, 3) and ``contacts`` (..., t, 4) as in the layout.
        """
        joints = skeleton.forward_kinematics(skeleton.sixd_to_matrix(rot6d), root_trans)
        floor_origin = root_trans.clone()
        floor_origin[..., 1] = 0.0
        positions = joints - floor_origin.unsqueeze(-2)
        return {
            "joints": joints,
            "positions": positions,
            "velocities": self.velocity(positions),
            "contacts": self.foot_contacts(joints),
        }

    def velocity(self, x: torch.Tensor) -> torch.Tensor:
        """Per-frame velocity of points (..., t, k, 3) -> same shape, units per second.

        Backward difference; frame 0 copies frame 1 (zero when t == 1).
        """
        if x.shape[-3] < 2:
            return torch.zeros_like(x)
        v = (x[..., 1:, :, :] - x[..., :-1, :, :]) * self.fps
        return torch.cat((v[..., :1, :, :], v), dim=-3)

    def foot_contacts(self, joints: torch.Tensor) -> torch.Tensor:
        """Foot contact labels (..., t, 4) in {0, 1} from world joints (..., t, 24, 3)."""
        feet = joints[..., list(skeleton.FOOT_JOINTS), :]
        speed = self.velocity(feet).norm(dim=-1)
        low = feet[..., 1] < self.contact_height
        return (low & (speed < self.contact_speed)).to(joints.dtype)

    def pack(self, smpl_poses: torch.Tensor, root_trans: torch.Tensor) -> torch.Tensor:
        """SMPL axis-angle poses (..., t, 72) and pelvis translation (..., t, 3) -> frames (..., t, d)."""
        aa = smpl_poses.reshape(*smpl_poses.shape[:-1], skeleton.NUM_JOINTS, 3)
        rot6d = skeleton.axis_angle_to_6d(aa)
        return self.pack_6d(rot6d, root_trans)

    def pack_6d(self, rot6d: torch.Tensor, root_trans: torch.Tensor) -> torch.Tensor:
        """6D rotations (..., t, 24, 6) and translation (..., t, 3) -> frames (..., t, d)."""
        derived = self.derive(rot6d, root_trans)
        parts = {
            "root_trans": root_trans,
            "rot6d": rot6d.flatten(-2),
            "positions": derived["positions"].flatten(-2),
            "velocities": derived["velocities"].flatten(-2),
            "contacts": derived["contacts"],
        }
        return torch.cat([parts[name] for name, _ in BLOCKS], dim=-1)

    # ------------------------------------------------------------------ unpacking
    def split(self, frames: torch.Tensor) -> dict[str, torch.Tensor]:
        """Frames (..., t, d) -> named blocks; joint blocks reshaped to (..., t, 24, k)."""
        if frames.shape[-1] != self.dim:
            raise ValueError(f"frame vectors must have {self.dim} numbers, got {frames.shape[-1]}")
        out = {}
        for name, sl in self.slices.items():
            block = frames[..., sl]
            if name in ("rot6d", "positions", "velocities"):
                block = block.reshape(*block.shape[:-1], skeleton.NUM_JOINTS, -1)
            out[name] = block
        return out

    def to_smpl(self, frames: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Frames (..., t, d) -> (smpl_poses (..., t, 72) axis-angle, root_trans (..., t, 3))."""
        parts = self.split(frames)
        aa = skeleton.sixd_to_axis_angle(parts["rot6d"])
        return aa.flatten(-2), parts["root_trans"]

    def to_joints(self, frames: torch.Tensor) -> torch.Tensor:
        """Frames (..., t, d) -> world joint positions (..., t, 24, 3) by FK of rot6d + root_trans."""
        parts = self.split(frames)
        return skeleton.forward_kinematics(skeleton.sixd_to_matrix(parts["rot6d"]), parts["root_trans"])


class Normalizer(torch.nn.Module):
    """Per-dimension standardisation of frame vectors, fitted on training data.

    Stored as buffers, so it travels inside a model's state dict and therefore with
    every checkpoint. ``std`` is floored at ``min_std`` so near-constant dimensions
    (e.g. a joint that never moves in the data) are not blown up.
    """

    def __init__(self, dim: int, min_std: float = 1e-2):
        super().__init__()
        self.min_std = min_std
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    @torch.no_grad()
    def fit(self, frames: torch.Tensor, mask: torch.Tensor | None = None) -> "Normalizer":
        """Fit to frames (..., d); ``mask`` (...) of booleans marks the real frames."""
        flat = frames.reshape(-1, frames.shape[-1]).double()
        if mask is not None:
            flat = flat[mask.reshape(-1).bool()]
        if flat.shape[0] == 0:
            raise ValueError("cannot fit a normaliser on zero frames")
        self.mean.copy_(flat.mean(0).to(self.mean.dtype))
        self.std.copy_(flat.std(0, unbiased=False).clamp_min(self.min_std).to(self.std.dtype))
        return self

    def normalize(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., d) raw -> (..., d) standardised."""
        return (frames - self.mean.to(frames.dtype)) / self.std.to(frames.dtype)

    def denormalize(self, frames: torch.Tensor) -> torch.Tensor:
        """(..., d) standardised -> (..., d) raw."""
        return frames * self.std.to(frames.dtype) + self.mean.to(frames.dtype)


def pack_numpy(layout: MotionLayout, smpl_poses: np.ndarray, root_trans: np.ndarray) -> np.ndarray:
    """NumPy convenience for :meth:`MotionLayout.pack`: (..., t, 72), (..., t, 3) -> float32 (..., t, d)."""
    with torch.no_grad():
        out = layout.pack(torch.as_tensor(smpl_poses, dtype=torch.float32), torch.as_tensor(root_trans, dtype=torch.float32))
    return out.numpy()


# A dancer's kinematic beats: the frames where its mean joint speed has a local minimum. Both
# data-making (troupe.synth, ``troupe data build``) and generation (beat snapping) find them.

#: Gaussian sigma (s) on the joint speed before its minima are found by :func:`joint_speed_minima`
#: (``troupe data build``); beat snapping smooths by the beat score's own BAILANDO_SMOOTH_S.
KINEMATIC_SMOOTH_S = 0.05
#: Kinematic beats closer than this (s) are one beat.
MIN_BEAT_GAP_S = 0.15


def joint_speed_minima(joints: np.ndarray, fps: float) -> np.ndarray:
    """Kinematic beats of one dancer from world joints (t, 24, 3), m: frames (k,) int64 where the
    mean joint speed, smoothed, has a local minimum (at least MIN_BEAT_GAP_S apart)."""
    if len(joints) < 3:
        return np.zeros(0, dtype=np.int64)
    _, minima = speed_minima(mean_joint_speed(joints, fps), KINEMATIC_SMOOTH_S * fps, fps)
    return (minima + 1).astype(np.int64)  # speed[k] is between frames k and k + 1


def mean_joint_speed(joints: np.ndarray, fps: float) -> np.ndarray:
    """World joints (t, 24, 3), m -> mean joint speed (t - 1,) m/s, entry i between frames i and i + 1."""
    return np.linalg.norm(np.diff(joints, axis=0), axis=-1).mean(-1) * fps


def speed_minima(speed: np.ndarray, sigma_frames: float, fps: float) -> tuple[np.ndarray, np.ndarray]:
    """``speed`` (t,) smoothed by a Gaussian of ``sigma_frames`` frames, and the indices of its local
    minima, at least MIN_BEAT_GAP_S apart."""
    speed = gaussian_filter1d(speed, sigma_frames, mode="nearest")
    minima, _ = find_peaks(-speed, distance=max(1, int(round(MIN_BEAT_GAP_S * fps))))
    return speed, minima
