"""The SMPL 24-joint skeleton: names, tree, neutral rest offsets, forward kinematics,
and rotation conversions (axis-angle, rotation matrices, 6D).

Dimension legend used in docstrings: ``...`` any batch shape, ``j`` joints (24).
Units: metres, y up. Rotations are right-handed; axis-angle vectors have their
angle (radians) as their norm.

Conventions:
  * ``root_trans`` is the world position of the pelvis joint (as in the FK used by
    EDGE, GCD and the AIOZ-GDance tooling), so FK of the rest pose with
    ``root_trans = 0`` puts the pelvis at the origin.
  * 6D is the first two *rows* of the rotation matrix (Zhou et al. 2019, the
    PyTorch3D / EDGE convention), flattened row-major to 6 numbers.
"""

from __future__ import annotations

import numpy as np
import roma
import torch

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "l_hip", "r_hip", "spine1", "l_knee", "r_knee", "spine2", "l_ankle",
    "r_ankle", "spine3", "l_foot", "r_foot", "neck", "l_collar", "r_collar", "head",
    "l_shoulder", "r_shoulder", "l_elbow", "r_elbow", "l_wrist", "r_wrist", "l_hand", "r_hand",
)
NUM_JOINTS = len(JOINT_NAMES)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}

#: Parent of each joint; parents always come before their children.
PARENTS: tuple[int, ...] = (-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19, 20, 21)

#: Neutral SMPL rest offsets, parent-relative, metres, y up (the public table used
#: by EDGE's ``vis.py`` and others).
REST_OFFSETS = np.array(
    [
        [0.0, 0.0, 0.0],
        [0.05858135, -0.08228004, -0.01766408],
        [-0.06030973, -0.09051332, -0.01354254],
        [0.00443945, 0.12440352, -0.03838522],
        [0.04345142, -0.38646945, 0.008037],
        [-0.04325663, -0.38368791, -0.00484304],
        [0.00448844, 0.1379564, 0.02682033],
        [-0.01479032, -0.42687458, -0.037428],
        [0.01905555, -0.4200455, -0.03456167],
        [-0.00226458, 0.05603239, 0.00285505],
        [0.04105436, -0.06028581, 0.12204243],
        [-0.03483987, -0.06210566, 0.13032329],
        [-0.0133902, 0.21163553, -0.03346758],
        [0.07170245, 0.11399969, -0.01889817],
        [-0.08295366, 0.11247234, -0.02370739],
        [0.01011321, 0.08893734, 0.05040987],
        [0.12292141, 0.04520509, -0.019046],
        [-0.11322832, 0.04685326, -0.00847207],
        [0.2553319, -0.01564902, -0.02294649],
        [-0.26012748, -0.01436928, -0.03126873],
        [0.26570925, 0.01269811, -0.00737473],
        [-0.26910836, 0.00679372, -0.00602676],
        [0.08669055, -0.01063603, -0.01559429],
        [-0.0887537, -0.00865157, -0.01010708],
    ],
    dtype=np.float32,
)

#: Foot joints used for contact labels, in this order: l_ankle, r_ankle, l_foot, r_foot.
FOOT_JOINTS: tuple[int, ...] = (7, 8, 10, 11)
LEFT_FOOT_JOINTS: tuple[int, ...] = (7, 10)
RIGHT_FOOT_JOINTS: tuple[int, ...] = (8, 11)


def lowest_foot_height(joints):
    """Height (m) of each frame's lowest foot joint (:data:`FOOT_JOINTS`): joints (..., j, 3), y up,
    as a torch tensor or a numpy array -> (...) of the same kind."""
    feet = joints[..., list(FOOT_JOINTS), 1]
    return feet.amin(-1) if isinstance(feet, torch.Tensor) else feet.min(-1)


#: Left/right mirror map: joint i of a mirrored pose is joint MIRROR[i] of the original.
MIRROR: tuple[int, ...] = tuple(
    JOINT_INDEX[n.replace("l_", "#").replace("r_", "l_").replace("#", "r_")] if n[:2] in ("l_", "r_") else i
    for i, n in enumerate(JOINT_NAMES)
)

#: Bones as (parent, child) pairs, for drawing and collision capsules.
BONES: tuple[tuple[int, int], ...] = tuple((p, c) for c, p in enumerate(PARENTS) if p >= 0)


def rest_joints() -> np.ndarray:
    """World joint positions of the rest pose with the pelvis at the origin. Returns (24, 3) metres."""
    out = np.zeros((NUM_JOINTS, 3), dtype=np.float64)
    for j in range(1, NUM_JOINTS):
        out[j] = out[PARENTS[j]] + REST_OFFSETS[j]
    return out.astype(np.float32)


#: Height of the pelvis above the floor in the rest pose (lowest foot joint at y = 0), metres.
REST_PELVIS_HEIGHT = float(-rest_joints()[:, 1].min())


# ----------------------------------------------------------------------------- rotations
def axis_angle_to_matrix(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) radians -> rotation matrices (..., 3, 3)."""
    return roma.rotvec_to_rotmat(aa)


def matrix_to_axis_angle(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) -> axis-angle (..., 3), angle in [0, pi]."""
    return roma.rotmat_to_rotvec(mat)


def matrix_to_6d(mat: torch.Tensor) -> torch.Tensor:
    """Rotation matrices (..., 3, 3) -> 6D (..., 6): the first two rows, row-major."""
    return mat[..., :2, :].reshape(*mat.shape[:-2], 6)


def sixd_to_matrix(d6: torch.Tensor) -> torch.Tensor:
    """6D (..., 6) -> rotation matrices (..., 3, 3) by Gram-Schmidt (any 6 numbers give a rotation)."""
    a1, a2 = d6[..., :3], d6[..., 3:]
    b1 = torch.nn.functional.normalize(a1, dim=-1)
    b2 = torch.nn.functional.normalize(a2 - (b1 * a2).sum(-1, keepdim=True) * b1, dim=-1)
    b3 = torch.cross(b1, b2, dim=-1)
    return torch.stack((b1, b2, b3), dim=-2)


def axis_angle_to_6d(aa: torch.Tensor) -> torch.Tensor:
    """Axis-angle (..., 3) -> 6D (..., 6)."""
    return matrix_to_6d(axis_angle_to_matrix(aa))


def sixd_to_axis_angle(d6: torch.Tensor) -> torch.Tensor:
    """6D (..., 6) -> axis-angle (..., 3)."""
    return matrix_to_axis_angle(sixd_to_matrix(d6))


# ----------------------------------------------------------------------------- kinematics
def forward_kinematics(
    rotations: torch.Tensor,
    root_trans: torch.Tensor,
    offsets: torch.Tensor | None = None,
    return_global: bool = False,
) -> torch.Tensor | tuple[torch.Tensor, torch.Tensor]:
    """Batched forward kinematics on the SMPL tree.

    Args:
        rotations: local joint rotations, either axis-angle (..., 24, 3) or rotation
            matrices (..., 24, 3, 3). Joint 0 is the global orientation.
        root_trans: pelvis world position (..., 3), metres.
        offsets: parent-relative rest offsets (24, 3) metres; the neutral SMPL table
            by default.
        return_global: also return the global joint rotations (..., 24, 3, 3).

    Returns:
        World joint positions (..., 24, 3) in metres (and the global rotations if asked).
        Inputs are never modified. Runs in the dtype of ``rotations``.
    """
    if rotations.shape[-1] == 3 and rotations.shape[-2] == NUM_JOINTS:
        mats = axis_angle_to_matrix(rotations)
    elif rotations.shape[-3:] == (NUM_JOINTS, 3, 3):
        mats = rotations
    else:
        raise ValueError(f"rotations must be (..., 24, 3) or (..., 24, 3, 3), got {tuple(rotations.shape)}")
    off = torch.as_tensor(REST_OFFSETS if offsets is None else offsets, dtype=mats.dtype, device=mats.device)
    glob_rot: list[torch.Tensor] = [mats[..., 0, :, :]]
    glob_pos: list[torch.Tensor] = [root_trans.to(mats.dtype)]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        glob_pos.append(glob_pos[p] + torch.einsum("...ab,b->...a", glob_rot[p], off[j]))
        glob_rot.append(glob_rot[p] @ mats[..., j, :, :])
    joints = torch.stack(glob_pos, dim=-2)
    if return_global:
        return joints, torch.stack(glob_rot, dim=-3)
    return joints


def smpl_to_joints(smpl_poses: np.ndarray, root_trans: np.ndarray) -> np.ndarray:
    """NumPy convenience: SMPL axis-angle poses (..., 72) and pelvis translation (..., 3)
    -> world joint positions (..., 24, 3) float32, metres."""
    poses = torch.as_tensor(np.asarray(smpl_poses, dtype=np.float32))
    trans = torch.as_tensor(np.asarray(root_trans, dtype=np.float32))
    if poses.shape[-1] != NUM_JOINTS * 3:
        raise ValueError(f"smpl_poses must end in 72 numbers, got {tuple(poses.shape)}")
    with torch.no_grad():
        joints = forward_kinematics(poses.reshape(*poses.shape[:-1], NUM_JOINTS, 3), trans)
    return joints.numpy()
