"""BVH export on the SMPL skeleton.

The hierarchy is SMPL's 24-joint tree with the SMPL joint names of
:data:`troupe.skeleton.JOINT_NAMES` and the offsets of
:data:`troupe.skeleton.REST_OFFSETS` (y up, the rest pose faces +z). Channels:

* root ``pelvis``: ``Xposition Yposition Zposition Zrotation Yrotation Xrotation``,
  its OFFSET is zero and its position channels are ``root_trans``;
* every other joint: ``Zrotation Yrotation Xrotation``.

Rotations are in degrees and mean, as BVH readers (Blender, MotionBuilder, bvhio)
take them, the local matrix ``R = Rz(z) @ Ry(y) @ Rx(x)`` acting on column vectors,
so a joint's world rotation is its parent's times ``R`` and its world position is
the parent's plus the parent's world rotation times its OFFSET -- exactly
:func:`troupe.skeleton.forward_kinematics`. The Euler angles are computed from the
rotation matrices in closed form for that order (exact up to the 6 decimals
written) and unwrapped over time so curves have no 360 degree jumps.

Units: centimetres by default (what Blender's importer and Mixamo rigs expect),
or metres. ``Frame Time`` is ``1 / fps``. Each leaf (feet, hands, head) ends in an
``End Site`` half its bone's length further along the bone.

One file per dancer (default), or one file per group: one hierarchy whose ``ROOT``
:data:`GROUP_ROOT` has a zero OFFSET and ``CHANNELS 0`` and whose children are the
dancers' pelvises, each a ``JOINT`` with the 6 root channels above (position channels on
a non-root joint are plain BVH: they replace its OFFSET, as Blender, bvhio and bvh read
them; the group root adds nothing, so every pelvis moves exactly as its own ROOT would),
joint names prefixed ``dancerNN_`` so they stay unique, and one motion line per frame
holding all dancers' channels in hierarchy order. Parsers that stop at the first ROOT
(bvh) or refuse a second one (bvhio) read the whole group this way.
"""

from __future__ import annotations

import contextlib
import os
import shutil
from pathlib import Path

import numpy as np
import torch

from troupe import skeleton
from troupe.errors import TroupeError
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs.choreography import Choreography

#: Scale from metres to each supported unit.
UNITS: dict[str, float] = {"cm": 100.0, "m": 1.0}
ROOT_CHANNELS: tuple[str, ...] = ("Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation")
JOINT_CHANNELS: tuple[str, ...] = ("Zrotation", "Yrotation", "Xrotation")
#: The root joint of a one-file group BVH: no offset, no channels, every dancer's pelvis a child.
GROUP_ROOT = "group"
_GIMBAL_EPS = 1e-9
_ROWS_PER_WRITE = 512  # motion lines formatted per write call


def _children() -> list[list[int]]:
    kids: list[list[int]] = [[] for _ in range(skeleton.NUM_JOINTS)]
    for j, p in enumerate(skeleton.PARENTS):
        if p >= 0:
            kids[p].append(j)
    return kids


_CHILDREN = _children()


def _depth_first(j: int = 0) -> list[int]:
    return [j] + [k for c in _CHILDREN[j] for k in _depth_first(c)]


#: Joints in the order the hierarchy (and so each motion line) lists them.
HIERARCHY_ORDER: tuple[int, ...] = tuple(_depth_first())
#: Channels per dancer on a motion line: 6 for the root, 3 for each other joint.
CHANNELS_PER_DANCER = len(ROOT_CHANNELS) + len(JOINT_CHANNELS) * (skeleton.NUM_JOINTS - 1)


# ----------------------------------------------------------------------------- Euler angles
def matrix_to_euler_zyx(mat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> angles (..., 3) radians as (z, y, x) with
    ``mat = Rz(z) @ Ry(y) @ Rx(x)``; y in [-pi/2, pi/2]. At gimbal lock (|y| = pi/2)
    x is set to 0 and z carries the remaining rotation, so the product is still exact."""
    m = np.asarray(mat, dtype=np.float64)
    sy = np.clip(-m[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    cy = np.hypot(m[..., 0, 0], m[..., 1, 0])
    regular = cy > _GIMBAL_EPS
    z = np.where(regular, np.arctan2(m[..., 1, 0], m[..., 0, 0]), np.arctan2(-m[..., 0, 1], m[..., 1, 1]))
    x = np.where(regular, np.arctan2(m[..., 2, 1], m[..., 2, 2]), 0.0)
    y = np.where(regular, np.arctan2(-m[..., 2, 0], cy), y)  # better conditioned than arcsin near +-pi/2
    return np.stack((z, y, x), axis=-1)


def euler_zyx_to_matrix(zyx: np.ndarray) -> np.ndarray:
    """Angles (..., 3) radians as (z, y, x) -> ``Rz(z) @ Ry(y) @ Rx(x)`` (..., 3, 3)."""
    z, y, x = np.moveaxis(np.asarray(zyx, dtype=np.float64), -1, 0)
    cz, sz, cy, sy, cx, sx = np.cos(z), np.sin(z), np.cos(y), np.sin(y), np.cos(x), np.sin(x)
    return np.stack((
        np.stack((cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx), -1),
        np.stack((sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx), -1),
        np.stack((-sy, cy * sx, cy * cx), -1),
    ), -2)


def motion_channels(smpl_poses: np.ndarray, root_trans: np.ndarray, units: str = "cm") -> np.ndarray:
    """One dancer's BVH channel values: poses (t, 72) axis-angle and root_trans (t, 3)
    metres -> (t, 75) in :data:`HIERARCHY_ORDER`: root position in ``units`` and
    degrees, unwrapped over time."""
    scale = _scale(units)
    aa = torch.as_tensor(np.asarray(smpl_poses, dtype=np.float64).reshape(-1, skeleton.NUM_JOINTS, 3))
    mats = skeleton.axis_angle_to_matrix(aa).numpy()  # (t, 24, 3, 3)
    deg = np.degrees(matrix_to_euler_zyx(mats[:, list(HIERARCHY_ORDER)]))  # (t, 24, 3)
    deg = np.unwrap(deg, period=360.0, axis=0)
    pos = np.asarray(root_trans, dtype=np.float64) * scale
    return np.concatenate((pos, deg.reshape(len(deg), -1)), axis=1)


def _scale(units: str) -> float:
    if units not in UNITS:
        raise TroupeError(f"unknown units {units!r}; choose one of: {', '.join(UNITS)}")
    return UNITS[units]


# ----------------------------------------------------------------------------- text
def _end_site(j: int) -> np.ndarray:
    """End Site offset (3,) metres of leaf joint ``j``: half its bone further along it."""
    return 0.5 * skeleton.REST_OFFSETS[j].astype(np.float64)


def hierarchy_text(prefix: str = "", units: str = "cm", depth: int = 0) -> str:
    """The block of one dancer, joint names prefixed with ``prefix``: its ``ROOT``, or with
    ``depth`` > 0 a ``JOINT`` (still with the 6 root channels) nested that deep in a group."""
    scale = _scale(units)
    lines: list[str] = []
    top = depth

    def vec(v: np.ndarray) -> str:
        return " ".join(f"{c * scale:.6f}" for c in v)

    def joint(j: int, depth: int) -> None:
        pad = "  " * depth
        lines.append(f"{pad}{'ROOT' if j == 0 and top == 0 else 'JOINT'} {prefix}{skeleton.JOINT_NAMES[j]}")
        lines.append(f"{pad}{{")
        lines.append(f"{pad}  OFFSET {vec(skeleton.REST_OFFSETS[j])}")
        chans = ROOT_CHANNELS if j == 0 else JOINT_CHANNELS
        lines.append(f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}")
        for c in _CHILDREN[j]:
            joint(c, depth + 1)
        if not _CHILDREN[j]:
            lines.extend([f"{pad}  End Site", f"{pad}  {{", f"{pad}    OFFSET {vec(_end_site(j))}", f"{pad}  }}"])
        lines.append(f"{pad}}}")

    joint(0, top)
    return "\n".join(lines) + "\n"


def _write_file(path: Path, prefixes: list[str], channels: list[np.ndarray], fps: int, units: str,
                group: bool = False) -> None:
    """One BVH file: one dancer's ROOT, or with ``group`` the ROOT :data:`GROUP_ROOT` holding a dancer
    per entry of ``prefixes``; motion ``channels`` (t, 75) each."""
    frames = channels[0].shape[0]
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write("HIERARCHY\n")
        if group:
            fh.write(f"ROOT {GROUP_ROOT}\n{{\n  OFFSET 0.000000 0.000000 0.000000\n  CHANNELS 0\n")
        for prefix in prefixes:
            fh.write(hierarchy_text(prefix, units, depth=int(group)))
        if group:
            fh.write("}\n")
        fh.write(f"MOTION\nFrames: {frames}\nFrame Time: {1.0 / fps:.8f}\n")
        data = np.concatenate(channels, axis=1)  # (t, 75 n)
        line = " ".join(["%.6f"] * data.shape[1]) + "\n"
        for start in range(0, frames, _ROWS_PER_WRITE):
            block = data[start : start + _ROWS_PER_WRITE]
            fh.write((line * len(block)) % tuple(block.ravel()))


# ----------------------------------------------------------------------------- paths
def dancer_paths(out: str | os.PathLike, num_dancers: int) -> list[Path]:
    """The per-dancer file names for ``--out`` (see :func:`write_bvh`)."""
    text = os.fspath(out)
    width = max(2, len(str(num_dancers - 1)))
    if "{" in text:
        try:
            paths = [Path(text.format(i=i)) for i in range(num_dancers)]
        except (KeyError, IndexError, ValueError) as exc:
            raise TroupeError(f"bad name pattern {text!r} ({exc}); use {{i}} for the dancer index, "
                              "e.g. dance_{i:02d}.bvh") from None
        if len(set(paths)) != num_dancers:
            raise TroupeError(f"name pattern {text!r} gives the same name to several dancers; put {{i}} in it")
        return paths
    path = Path(text)
    if path.suffix.lower() == ".bvh":
        return [path.with_name(f"{path.stem}_{i:0{width}d}.bvh") for i in range(num_dancers)]
    return [path / f"dancer_{i:0{width}d}.bvh" for i in range(num_dancers)]


def write_bvh(chor: Choreography, out: str | os.PathLike, *, one_file: bool = False, units: str = "cm",
              overwrite: bool = False) -> list[Path]:
    """Write ``chor`` as BVH; returns the files written.

    ``out`` with ``one_file``: the .bvh file of the whole group. Otherwise one file per
    dancer, named from ``out``:

    * a pattern with ``{i}`` (Python format, e.g. ``dance_{i:02d}.bvh``): ``i`` is the dancer index;
    * a name ending in ``.bvh``, e.g. ``dance.bvh``: ``dance_00.bvh``, ``dance_01.bvh``, ...;
    * anything else is a folder (created if missing; its parent must exist) that gets
      ``dancer_00.bvh``, ``dancer_01.bvh``, ...

    All files appear together at the end (each written to a temporary name first);
    on any error none is left behind, and none is replaced unless ``overwrite``.
    """
    _scale(units)
    n = chor.num_dancers
    channels = [motion_channels(chor.smpl_poses[i], chor.root_trans[i], units) for i in range(n)]
    if one_file:
        path = check_output_path(out, overwrite, suffixes=(".bvh",))
        width = max(2, len(str(n - 1)))
        with atomic_path(path, overwrite) as tmp:
            _write_file(tmp, [f"dancer{i:0{width}d}_" for i in range(n)], channels, chor.fps, units, group=True)
        return [path]
    paths = dancer_paths(out, n)
    made: list[Path] = []
    for folder in sorted({p.parent for p in paths}):
        if not folder.exists() and folder.parent.is_dir():
            folder.mkdir()
            made.append(folder)
    try:
        with contextlib.ExitStack() as stack:
            tmps = [stack.enter_context(atomic_path(p, overwrite)) for p in paths]  # checks every name first
            for i, tmp in enumerate(tmps):
                _write_file(tmp, [""], [channels[i]], chor.fps, units)
    except BaseException:
        for folder in made:
            shutil.rmtree(folder, ignore_errors=True)
        raise
    return paths
