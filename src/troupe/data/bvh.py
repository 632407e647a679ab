"""BVH motion capture: a parser for any BVH, its forward kinematics and units.

Parsing (:func:`read_bvh`) takes any joint names, offsets and channel orders (rotation
channels in any order, position channels on any joint), and the frame rate from
``Frame Time``. A joint's rotation is the product of its rotation channels in file
order (``Yrotation Xrotation Zrotation`` -> Ry Rx Rz, angles in degrees), applied to
column vectors; position channels replace the matching components of the joint's
OFFSET. End Sites become joints without channels, named ``<parent>_end``.

Retargeting onto the SMPL skeleton is :mod:`troupe.data.retargeting`.
Dimension legend: ``t`` frames, ``j`` joints.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from troupe.errors import TroupeError

#: Metres per file unit for the units :func:`detect_units` chooses from.
UNITS: dict[str, float] = {"m": 1.0, "cm": 0.01, "mm": 0.001, "in": 0.0254}
#: Typical extent of a human rest pose (m), for guessing units.
TYPICAL_SIZE_M = 1.7

_CHANNEL = re.compile(r"^([xyz])(position|rotation)$", re.IGNORECASE)
_HEADER = re.compile(r"^\s*Frames\s*:\s*(\d+)\s+Frame\s+Time\s*:\s*(\S+)", re.IGNORECASE)


@dataclass(frozen=True, eq=False)
class BVH:
    """A parsed BVH file.

    ``names``, ``parents`` (-1 for the root, parents before children), ``offsets``
    (j, 3) in file units, ``channels`` per joint (e.g. ``("Zrotation", "Xrotation",
    "Yrotation")``, empty for End Sites), ``motion`` (t, c) float64 channel values in
    file order, ``frame_time`` seconds.
    """

    names: tuple[str, ...]
    parents: tuple[int, ...]
    offsets: np.ndarray
    channels: tuple[tuple[str, ...], ...]
    frame_time: float
    motion: np.ndarray
    source: str = "<bvh>"

    @property
    def num_frames(self) -> int:
        return int(self.motion.shape[0])

    @property
    def fps(self) -> float:
        """Frames per second, snapped to a whole number when within 0.1 % of one."""
        fps = 1.0 / self.frame_time
        return float(round(fps)) if abs(fps - round(fps)) < 1e-3 * fps else fps

    def local_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Local rotations (t, j, 3, 3) and translations (t, j, 3) in file units."""
        t, j = self.num_frames, len(self.names)
        rot = np.broadcast_to(np.eye(3), (t, j, 3, 3)).copy()
        trans = np.broadcast_to(self.offsets, (t, j, 3)).copy()
        column = 0
        for joint, chans in enumerate(self.channels):
            for chan in chans:
                axis, kind = "xyz".index(chan[0].lower()), chan[1:].lower()
                values = self.motion[:, column]
                if kind == "position":
                    trans[:, joint, axis] = values
                else:
                    rot[:, joint] = rot[:, joint] @ _axis_rotation(axis, np.deg2rad(values))
                column += 1
        return rot, trans

    def forward_kinematics(self) -> tuple[np.ndarray, np.ndarray]:
        """World joint positions (t, j, 3) in file units and world rotations (t, j, 3, 3)."""
        rot, trans = self.local_transforms()
        pos, glob = np.empty_like(trans), np.empty_like(rot)
        for j, p in enumerate(self.parents):
            if p < 0:
                pos[:, j], glob[:, j] = trans[:, j], rot[:, j]
            else:
                pos[:, j] = pos[:, p] + np.einsum("tab,tb->ta", glob[:, p], trans[:, j])
                glob[:, j] = glob[:, p] @ rot[:, j]
        return pos, glob

    def rest_positions(self) -> np.ndarray:
        """World joint positions (j, 3) of the rest pose (all rotations zero, offsets only)."""
        out = np.zeros((len(self.names), 3))
        for j, p in enumerate(self.parents):
            out[j] = self.offsets[j] + (out[p] if p >= 0 else 0.0)
        return out

    def split_roots(self) -> list["BVH"]:
        """One BVH per skeleton: per ROOT hierarchy, and per child of a ROOT without channels.

        A group file holds one skeleton per dancer, either as ROOTs one after another or (troupe's
        ``--one-file``) as the children of one ROOT that has no channels, which only gathers them:
        each child becomes a root placed at that ROOT's offset plus its own.
        """
        roots = [j for j, p in enumerate(self.parents) if p < 0] + [len(self.names)]
        parts = []  # (first joint, end, offset added to the first joint); a hierarchy is contiguous
        for a, b in zip(roots[:-1], roots[1:]):
            kids = [j for j in range(a + 1, b) if self.parents[j] == a]
            if self.channels[a] or not kids:
                parts.append((a, b, np.zeros(3)))
            else:
                parts.extend((c, d, self.offsets[a]) for c, d in zip(kids, kids[1:] + [b]))
        widths = np.cumsum([0] + [len(c) for c in self.channels])
        out = []
        for a, b, shift in parts:
            offsets, motion = self.offsets[a:b].copy(), self.motion[:, widths[a]:widths[b]].copy()
            offsets[0] += shift
            for column, chan in enumerate(self.channels[a]):  # a position channel replaces the offset
                if chan.endswith("position"):
                    motion[:, column] += shift["xyz".index(chan[0].lower())]
            out.append(BVH(names=self.names[a:b], parents=tuple(p - a if p >= a else -1 for p in self.parents[a:b]),
                           offsets=offsets, channels=self.channels[a:b], frame_time=self.frame_time,
                           motion=motion, source=self.source))
        return out

    def world_positions(self, units: str | float = "auto") -> np.ndarray:
        """World joint positions (t, j, 3) in metres (file axes); ``units`` as in :func:`metres_per_unit`."""
        return self.forward_kinematics()[0] * metres_per_unit(self, units)


def _axis_rotation(axis: int, angle: np.ndarray) -> np.ndarray:
    """Rotations (t, 3, 3) by ``angle`` (t,) radians about coordinate axis 0, 1 or 2."""
    c, s = np.cos(angle), np.sin(angle)
    out = np.zeros(angle.shape + (3, 3))
    i, k = [(1, 2), (2, 0), (0, 1)][axis]
    out[..., axis, axis] = 1.0
    out[..., i, i], out[..., i, k], out[..., k, i], out[..., k, k] = c, -s, s, c
    return out


# ----------------------------------------------------------------------------- parsing
def read_bvh(path: str | Path) -> BVH:
    """Parse the BVH file at ``path``; TroupeError naming the file for anything malformed."""
    path = Path(path)
    try:
        text = path.read_text(errors="replace")
    except OSError as exc:
        raise TroupeError(f"cannot read {path}: {exc.strerror}") from None
    return parse_bvh(text, str(path))


def parse_bvh(text: str, source: str = "<bvh>") -> BVH:
    """Parse BVH text (see the module docstring); ``source`` names it in errors."""
    match = re.search(r"^\s*MOTION\s*$", text, re.MULTILINE)
    if match is None:
        raise TroupeError(f"{source}: no MOTION section; is it a BVH file?")
    tokens = [(tok, n) for n, line in enumerate(text[: match.start()].splitlines(), 1) for tok in line.split()]
    if not tokens or tokens[0][0].upper() != "HIERARCHY":
        raise TroupeError(f"{source}: does not start with HIERARCHY; is it a BVH file?")
    names, parents, offsets, channels = _parse_hierarchy(tokens[1:], source)

    header = _HEADER.match(text[match.end():])
    if header is None:
        raise TroupeError(f"{source}: expected 'Frames: N' and 'Frame Time: SECONDS' after MOTION")
    frames, frame_time = int(header.group(1)), _number(header.group(2), what="Frame Time", source=source)
    if frames < 1 or not frame_time > 0:
        raise TroupeError(f"{source}: needs at least one frame and a positive Frame Time")
    try:
        values = np.array(text[match.end() + header.end():].split(), dtype=np.float64)
    except ValueError:
        raise TroupeError(f"{source}: the motion data holds something that is not a number") from None
    width = sum(len(c) for c in channels)
    if values.size != frames * width:
        raise TroupeError(f"{source}: expected {frames} frames x {width} channels = {frames * width} numbers, "
                          f"found {values.size} (truncated or wrong Frames count)")
    if not np.isfinite(values).all():
        raise TroupeError(f"{source}: the motion data holds NaN or inf")
    return BVH(names=tuple(names), parents=tuple(parents), offsets=np.array(offsets, dtype=np.float64),
               channels=tuple(channels), frame_time=frame_time, motion=values.reshape(frames, width), source=source)


def _number(text: str, line: int | None = None, *, what: str, source: str) -> float:
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not math.isfinite(value):
        where = f"{source}:{line}" if line else source
        raise TroupeError(f"{where}: {what} must be a finite number, got {text!r}")
    return value


def _parse_hierarchy(tokens: list[tuple[str, int]], source: str):
    """Joints of the HIERARCHY tokens -> names, parents, offsets, channels."""
    names: list[str] = []
    parents: list[int] = []
    offsets: list[list[float]] = []
    channels: list[tuple[str, ...]] = []
    stack: list[int] = []
    root_start = 0  # names need only be unique within one ROOT's hierarchy
    i = 0

    def fail(msg: str, at: int) -> TroupeError:
        line = tokens[min(at, len(tokens) - 1)][1] if tokens else 0
        return TroupeError(f"{source}:{line}: {msg}")

    while i < len(tokens):
        word = tokens[i][0]
        key = word.upper()
        if key in ("ROOT", "JOINT", "END"):
            if key == "ROOT" and stack:
                raise fail("ROOT inside a joint", i)
            if key != "ROOT" and not stack:
                raise fail(f"{word} outside a joint", i)
            start = i + 1 + (key == "END")  # "End Site"
            j = start
            while j < len(tokens) and tokens[j][0] != "{":
                j += 1
            if j >= len(tokens):
                raise fail(f"no '{{' after {word}", i)
            parent = stack[-1] if stack else -1
            if key == "ROOT":
                root_start = len(names)
            name = f"{names[parent]}_end" if key == "END" else " ".join(t for t, _ in tokens[start:j])
            while key == "END" and name in names[root_start:]:
                name += "_"
            if not name or name in names[root_start:]:
                raise fail(f"missing or repeated joint name {name!r}", i)
            names.append(name)
            parents.append(parent)
            offsets.append([0.0, 0.0, 0.0])
            channels.append(())
            stack.append(len(names) - 1)
            i = j + 1
        elif key == "OFFSET" and stack:
            values = [_number(t, n, what="OFFSET", source=source) for t, n in tokens[i + 1:i + 4]]
            if len(values) != 3:
                raise fail("OFFSET needs 3 numbers", i)
            offsets[stack[-1]] = values
            i += 4
        elif key == "CHANNELS" and stack:
            count = _number(*tokens[i + 1], what="CHANNELS count", source=source) if i + 1 < len(tokens) else 0
            if count != int(count):
                raise fail(f"CHANNELS count must be a whole number, got {tokens[i + 1][0]!r}", i)
            count = int(count)
            chans = [t for t, _ in tokens[i + 2:i + 2 + count]]
            if count < 0 or len(chans) != count or not all(_CHANNEL.match(c) for c in chans):
                raise fail(f"bad CHANNELS {' '.join(chans)!r}; expected names like Xposition, Zrotation", i)
            channels[stack[-1]] = tuple(c[0].upper() + c[1:].lower() for c in chans)
            i += 2 + count
        elif word == "}" and stack:
            stack.pop()
            i += 1
        else:
            raise fail(f"unexpected {word!r} in HIERARCHY", i)
    if stack or not names:
        raise TroupeError(f"{source}: the HIERARCHY is not closed (a '}}' is missing)")
    return names, parents, offsets, channels


# ----------------------------------------------------------------------------- units
def detect_units(bvh: BVH) -> str:
    """The unit of ``bvh`` (a key of UNITS) whose rest pose size is nearest, in ratio, to a person's."""
    size = float(np.ptp(bvh.rest_positions(), axis=0).max())
    if not size > 0:
        raise TroupeError(f"{bvh.source}: the skeleton has no extent; cannot guess its units")
    return min(UNITS, key=lambda u: abs(np.log(size * UNITS[u] / TYPICAL_SIZE_M)))


def metres_per_unit(bvh: BVH, units: str | float = "auto") -> float:
    """Metres per file unit: ``units`` is "auto" (see :func:`detect_units`), a key of UNITS or a number."""
    if isinstance(units, (int, float)):
        if not units > 0:
            raise TroupeError(f"units must be a positive number of metres, got {units}")
        return float(units)
    name = detect_units(bvh) if units == "auto" else units
    if name not in UNITS:
        raise TroupeError(f"unknown units {units!r}; choose auto, {', '.join(UNITS)} or metres per unit")
    return UNITS[name]
