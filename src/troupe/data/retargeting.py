"""Retargeting BVH motion capture onto the SMPL skeleton (parsing: :mod:`troupe.data.bvh`).

Retargeting (:func:`retarget`) maps source joints to SMPL joints by name (a rig map:
shipped JSON files under ``troupe/data/rig_maps/`` or the user's own, see
:func:`load_rig_map`) and gives SMPL local rotations whose bone directions match the
source's world bone directions:

* a SMPL joint with one mapped child bone starts from the source joint's world rotation
  times its rest correction (the rotation taking SMPL's rest bone onto the source's rest
  bone, so an A-pose or any other rest pose is accounted for), which carries the twist,
  then turns by the smallest rotation that puts the bone on the source's bone;
* a joint with several child bones (pelvis, spine3) gets the rotation that best fits all
  of them (Kabsch);
* a leaf keeps the source joint's rotation with its ancestor's rest correction; SMPL
  joints the map leaves out are rigid (identity local rotation);
* the root translation is the source pelvis position scaled by SMPL leg length over
  source leg length (so units do not matter); a z-up source is turned y-up.

When the source *is* the SMPL skeleton (a BVH with SMPL's offsets in any unit), the SMPL
joint positions come back exactly (up to the file's decimals).
Dimension legend: ``t`` frames, ``j`` joints.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from troupe import skeleton
from troupe.constants import FPS
from troupe.data import gdance
from troupe.data.bvh import BVH, detect_units, read_bvh
from troupe.errors import TroupeError

#: Rig maps shipped with troupe, in the order auto-detection prefers them on a tie.
BUILTIN_RIGS: tuple[str, ...] = ("smpl", "mixamo", "cmu", "generic")
#: SMPL joints every rig map must resolve (legs for the scale, head for the up axis).
REQUIRED_JOINTS: tuple[str, ...] = ("pelvis", "l_hip", "r_hip", "l_knee", "r_knee", "l_ankle", "r_ankle", "head")
#: The farthest (m) a retargeted root may be from the origin: beyond it the motion data is corrupt
#: (1e308 in a channel would overflow float32 to inf), not a dance.
MAX_ROOT_DISTANCE = 1e5
#: Turns z-up coordinates into y-up ones (z -> y, -y forward -> +z forward).
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])


# ----------------------------------------------------------------------------- rig maps
@dataclass(frozen=True)
class RigMap:
    """SMPL joint name -> candidate source joint names (the first one present is used)."""

    name: str
    joints: dict[str, tuple[str, ...]]


def load_rig_map(spec: str | Path) -> RigMap:
    """A shipped rig map by name (one of BUILTIN_RIGS) or a JSON file.

    JSON format: ``{"name": "...", "joints": {"pelvis": "Hips", "l_hip": ["LeftUpLeg",
    "LeftThigh"], ...}}``; keys are SMPL joint names (troupe.skeleton.JOINT_NAMES), values
    a source joint name or a list of alternatives. SMPL joints left out stay rigid.
    """
    if str(spec) in BUILTIN_RIGS:
        text, origin = resources.files("troupe.data").joinpath(f"rig_maps/{spec}.json").read_text(), str(spec)
    else:
        path = Path(spec)
        if not path.is_file():
            raise TroupeError(f"rig {spec!r} is neither a JSON file nor one of auto, {', '.join(BUILTIN_RIGS)}")
        text, origin = path.read_text(), str(path)
    try:
        data = json.loads(text)
        joints = {k: (v,) if isinstance(v, str) else tuple(v) for k, v in data["joints"].items()}
    except (ValueError, KeyError, TypeError, AttributeError):
        raise TroupeError(f"{origin}: a rig map is JSON like {{\"joints\": {{\"pelvis\": \"Hips\", ...}}}}") from None
    unknown = sorted(set(joints) - set(skeleton.JOINT_NAMES))
    if unknown or not all(isinstance(n, str) for names in joints.values() for n in names):
        raise TroupeError(f"{origin}: keys must be SMPL joint names and values joint names; unknown: {unknown}")
    return RigMap(name=str(data.get("name", Path(origin).stem)), joints=joints)


_SEPARATORS = ":_ |.-"


def _common_prefix(names: tuple[str, ...]) -> str:
    """The prefix every name shares, up to its last separator (``dancer00_pelvis`` -> ``dancer00_``)."""
    prefix = os.path.commonprefix(list(names)) if len(names) > 1 else ""
    cut = max(prefix.rfind(c) for c in _SEPARATORS)
    return prefix[:cut + 1]


def _lookup(bvh: BVH):
    """(name -> index table, key function) pairs, strictest first: exact names, case-insensitive,
    case-insensitive without a namespace (``mixamorig1:Hips`` -> ``hips``), and without the
    prefix all joints share (``dancer00_pelvis`` -> ``pelvis``)."""
    prefix = _common_prefix(bvh.names)
    keys = (lambda n: n, str.lower, lambda n: n.rsplit(":", 1)[-1].lower(),
            lambda n: (n[len(prefix):] if prefix and n.startswith(prefix) else n).lower())
    return [({key(n): i for i, n in reversed(list(enumerate(bvh.names)))}, key) for key in keys]


def resolve_rig(rig: RigMap, bvh: BVH) -> tuple[dict[int, int], int]:
    """SMPL joint index -> source joint index under ``rig``, and how many matched exactly.

    Each source joint is used once (the first SMPL joint in SMPL order takes it); a SMPL
    joint whose source joint sits on its mapped ancestor's (a zero-length bone) is dropped.
    """
    mapping, exact, used = {}, 0, set()
    tables = _lookup(bvh)
    for j, name in enumerate(skeleton.JOINT_NAMES):
        for strictness, (table, key) in enumerate(tables):
            hits = [table[key(c)] for c in rig.joints.get(name, ()) if key(c) in table and table[key(c)] not in used]
            if hits:
                mapping[j], exact = hits[0], exact + (strictness == 0)
                used.add(hits[0])
                break
    rest = bvh.rest_positions()
    size = max(float(np.ptp(rest, axis=0).max()), 1e-12)
    for j in range(1, skeleton.NUM_JOINTS):
        anc = _mapped_ancestor(j, mapping)
        if j in mapping and anc is not None and np.linalg.norm(rest[mapping[j]] - rest[mapping[anc]]) < 1e-4 * size:
            del mapping[j]
    return mapping, exact


def _mapped_ancestor(j: int, mapping: dict[int, int]) -> int | None:
    p = skeleton.PARENTS[j]
    while p >= 0 and p not in mapping:
        p = skeleton.PARENTS[p]
    return p if p >= 0 else None


def choose_rig(bvh: BVH, rig: str | Path = "auto") -> tuple[RigMap, dict[int, int]]:
    """The rig map for ``bvh`` ("auto": the shipped map that resolves most joints) and its
    resolved mapping; TroupeError if a required joint is missing or the tree disagrees."""
    if str(rig) == "auto":
        scored = []
        for k, name in enumerate(BUILTIN_RIGS):
            cand = load_rig_map(name)
            mapping, exact = resolve_rig(cand, bvh)
            if all(skeleton.JOINT_INDEX[r] in mapping for r in REQUIRED_JOINTS):
                scored.append(((len(mapping), exact, -k), cand, mapping))
        if not scored:
            raise TroupeError(f"{bvh.source}: no shipped rig map ({', '.join(BUILTIN_RIGS)}) fits joints "
                              f"{', '.join(bvh.names[:8])}...; pass --rig FILE.json mapping SMPL joint names to yours")
        _, chosen, mapping = max(scored, key=lambda s: s[0])
    else:
        chosen = load_rig_map(rig)
        mapping, _ = resolve_rig(chosen, bvh)
        missing = [r for r in REQUIRED_JOINTS if skeleton.JOINT_INDEX[r] not in mapping]
        if missing:
            raise TroupeError(f"{bvh.source}: rig map {chosen.name!r} finds no joint for {', '.join(missing)}")
    for j, src in mapping.items():
        anc = _mapped_ancestor(j, mapping)
        if anc is not None and not _is_below(src, mapping[anc], bvh.parents):
            raise TroupeError(f"{bvh.source}: rig map {chosen.name!r} puts {skeleton.JOINT_NAMES[j]} on "
                              f"{bvh.names[src]}, which is not below {bvh.names[mapping[anc]]} in the BVH")
    return chosen, mapping


def _is_below(joint: int, ancestor: int, parents: tuple[int, ...]) -> bool:
    while joint >= 0:
        joint = parents[joint]
        if joint == ancestor:
            return True
    return False


# ----------------------------------------------------------------------------- retargeting
_CHILDREN: tuple[tuple[int, ...], ...] = tuple(
    tuple(c for c, p in enumerate(skeleton.PARENTS) if p == j) for j in range(skeleton.NUM_JOINTS)
)


@dataclass(frozen=True, eq=False)
class RetargetedMotion:
    """A BVH's motion on the SMPL skeleton.

    ``smpl_poses`` (t, 72) float32 axis-angle and ``root_trans`` (t, 3) float32 metres at
    ``fps``; ``rig`` the rig map used, ``up`` the source's up axis, ``scale`` SMPL metres
    per source unit of root translation, ``units`` the source's guessed length unit.
    """

    smpl_poses: np.ndarray
    root_trans: np.ndarray
    fps: float
    rig: str
    up: str
    scale: float
    units: str


def detect_up(bvh: BVH, mapping: dict[int, int]) -> str:
    """"y" or "z": the axis along which the rest pose's head lies above its pelvis."""
    rest = bvh.rest_positions()
    v = rest[mapping[skeleton.JOINT_INDEX["head"]]] - rest[mapping[0]]
    axis = int(np.argmax(np.abs(v)))
    if axis in (1, 2) and v[axis] > 0:
        return "yz"[axis - 1]
    raise TroupeError(f"{bvh.source}: the rest pose's head is not above its pelvis along +y or +z; pass --up")


def _leg_length(points: np.ndarray) -> float:
    """Mean over sides of hip-knee plus knee-ankle length; ``points`` (24, 3) SMPL-ordered."""
    total = 0.0
    for side in "lr":
        hip, knee, ankle = (points[skeleton.JOINT_INDEX[f"{side}_{n}"]] for n in ("hip", "knee", "ankle"))
        total += np.linalg.norm(knee - hip) + np.linalg.norm(ankle - knee)
    return total / 2


def _targets(j: int, mapping: dict[int, int]) -> list[tuple[int, np.ndarray]]:
    """Nearest mapped SMPL descendants of ``j`` with their SMPL rest vectors from ``j``
    (through unmapped, hence rigid, joints)."""
    out, stack = [], [(c, skeleton.REST_OFFSETS[c].astype(np.float64)) for c in _CHILDREN[j]]
    while stack:
        c, vec = stack.pop()
        if c in mapping:
            out.append((c, vec))
        else:
            stack.extend((g, vec + skeleton.REST_OFFSETS[g]) for g in _CHILDREN[c])
    return sorted(out, key=lambda item: item[0])


def _unit(v: np.ndarray) -> np.ndarray:
    """``v`` (..., 3) scaled to length 1; zero vectors stay zero."""
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    return np.where(n > 1e-12, v / np.maximum(n, 1e-12), 0.0)


def _rotvec_matrix(rotvec: np.ndarray) -> np.ndarray:
    """Axis-angle (..., 3) -> rotation matrices (..., 3, 3), float64."""
    return skeleton.axis_angle_to_matrix(torch.from_numpy(np.ascontiguousarray(rotvec))).numpy()


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Smallest rotations (..., 3, 3) taking directions ``u`` onto ``v`` (..., 3); identity if either is zero."""
    u, v = np.broadcast_arrays(_unit(u), _unit(v))
    axis = np.cross(u, v)
    s, c = np.linalg.norm(axis, axis=-1), (u * v).sum(-1)
    rotvec = axis / np.maximum(s, 1e-12)[..., None] * np.arctan2(s, c)[..., None]
    # opposite directions: half a turn about any axis perpendicular to u
    least = np.eye(3)[np.argmin(np.abs(u), axis=-1)]
    flip = (s < 1e-9) & (c < 0)
    rotvec = np.where(flip[..., None], _unit(np.cross(u, least)) * np.pi, rotvec)
    return _rotvec_matrix(rotvec)


def _kabsch(b: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Rotations (t, 3, 3) R minimising sum_k |R b_k - a_tk|^2; ``b`` (k, 3), ``a`` (t, k, 3)."""
    h = np.einsum("ki,tkj->tij", b, a)
    u, _, vt = np.linalg.svd(h)
    v = vt.transpose(0, 2, 1)
    d = np.sign(np.linalg.det(v @ u.transpose(0, 2, 1)))
    fix = np.broadcast_to(np.eye(3), h.shape).copy()
    fix[:, 2, 2] = np.where(d == 0, 1.0, d)
    return v @ fix @ u.transpose(0, 2, 1)


def retarget(bvh: BVH, rig: str | Path = "auto", up: str = "auto") -> RetargetedMotion:
    """``bvh``'s motion on the SMPL skeleton at the BVH's own frame rate (see the module docstring).

    ``rig``: "auto", a shipped map name or a JSON map file; ``up``: "auto", "y" or "z".
    """
    chosen, mapping = choose_rig(bvh, rig)
    up = detect_up(bvh, mapping) if up == "auto" else up
    if up not in ("y", "z"):
        raise TroupeError(f"up axis must be auto, y or z, got {up!r}")
    turn = np.eye(3) if up == "y" else Z_UP_TO_Y_UP
    pos, glob = bvh.forward_kinematics()
    pos, glob = pos @ turn.T, turn @ glob @ turn.T
    rest = bvh.rest_positions() @ turn.T
    src_points = np.stack([rest[mapping[j]] if j in mapping else np.zeros(3) for j in range(skeleton.NUM_JOINTS)])
    src_leg = _leg_length(src_points)
    if not src_leg > 0:
        raise TroupeError(f"{bvh.source}: the legs of the rest pose have no length")
    scale = _leg_length(skeleton.rest_joints().astype(np.float64)) / src_leg

    t = bvh.num_frames
    world = np.empty((t, skeleton.NUM_JOINTS, 3, 3))  # SMPL global rotations
    correction: dict[int, np.ndarray] = {}  # SMPL rest frame -> source rest frame, per joint
    for j, p in enumerate(skeleton.PARENTS):
        if j not in mapping:
            world[:, j], correction[j] = world[:, p], correction[p]
            continue
        src, targets = mapping[j], _targets(j, mapping)
        b = _unit(np.stack([vec for _, vec in targets])) if targets else np.zeros((0, 3))
        r = _unit(np.stack([rest[mapping[d]] - rest[src] for d, _ in targets])) if targets else b
        a = _unit(np.stack([pos[:, mapping[d]] - pos[:, src] for d, _ in targets], axis=1)) if targets else None
        if not targets:
            correction[j] = correction[p] if p >= 0 else np.eye(3)
            world[:, j] = glob[:, src] @ correction[j]
        elif len(targets) == 1:
            correction[j] = _rotation_between(b[0], r[0])
            guess = glob[:, src] @ correction[j]
            world[:, j] = _rotation_between(guess @ b[0], a[:, 0]) @ guess
        else:
            correction[j] = _kabsch(b, r[None])[0]
            world[:, j] = _kabsch(b, a)
    parents = [max(p, 0) for p in skeleton.PARENTS]
    local = world[:, parents].transpose(0, 1, 3, 2) @ world
    local[:, 0] = world[:, 0]
    poses = skeleton.matrix_to_axis_angle(torch.from_numpy(local)).numpy().reshape(t, -1)
    root = pos[:, mapping[0]] * scale
    reach = float(np.abs(root).max()) if np.isfinite(root).all() else math.inf
    if reach > MAX_ROOT_DISTANCE or not np.isfinite(poses).all():
        raise TroupeError(f"{bvh.source}: the root reaches {reach:.3g} m from the origin or a rotation is not finite "
                          f"(at most {MAX_ROOT_DISTANCE:g} m): the motion data is corrupt")
    root = root.astype(np.float32)
    return RetargetedMotion(smpl_poses=poses.astype(np.float32), root_trans=root, fps=bvh.fps, rig=chosen.name, up=up,
                            scale=float(scale), units=detect_units(bvh))


def import_bvh_all(path: str | Path, rig: str | Path = "auto", fps: int = FPS, up: str = "auto",
                   ground: bool = False) -> list[RetargetedMotion]:
    """Read a BVH file and retarget each of its skeletons (ROOTs) onto SMPL at ``fps``.

    Resampling uses slerp; ``ground`` shifts each root so the floor under its feet is at
    y = 0 (see :func:`troupe.data.gdance.floor_offset`).
    """
    out = []
    for part in read_bvh(path).split_roots():
        motion = retarget(part, rig, up)
        poses, trans = gdance.resample_motion(motion.smpl_poses, motion.root_trans, part.fps, fps)
        if ground:
            trans = gdance.grounded(poses, trans)
        out.append(RetargetedMotion(smpl_poses=poses, root_trans=trans, fps=float(fps), rig=motion.rig, up=motion.up,
                                    scale=motion.scale, units=motion.units))
    return out


def import_bvh(path: str | Path, rig: str | Path = "auto", fps: int = FPS, up: str = "auto",
               ground: bool = False) -> RetargetedMotion:
    """Read a one-skeleton BVH file and retarget it onto SMPL at ``fps`` (see :func:`import_bvh_all`)."""
    motions = import_bvh_all(path, rig, fps, up, ground)
    if len(motions) != 1:
        raise TroupeError(f"{path} holds {len(motions)} skeletons; read it with import_bvh_all")
    return motions[0]
