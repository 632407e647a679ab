"""glTF 2.0 binary (.glb) export: a skinned, coloured SMPL skeleton per dancer, one animation.

Scene (glTF is metres, y up, assets face +z: the same as troupe's world):

* per dancer ``k``, 24 joint nodes ``dancerNN_<joint>`` in the SMPL tree; each has its
  rest offset (:data:`troupe.skeleton.REST_OFFSETS`) as translation, the pelvis has
  ``root_trans`` as its animated translation;
* per dancer one mesh node ``dancerNN`` (at the scene root, no transform, as glTF
  skinning wants) with a skin over those 24 joints and a mesh of one box per bone
  (plus a head block), each box bound rigidly to the bone's parent joint; the
  dancer's material has its own colour (the video's, :mod:`troupe.outputs.palette`, as the linear
  ``baseColorFactor`` glTF wants). Vertex data and inverse bind matrices are
  shared by all dancers;
* one animation ``dance`` with, per dancer, a LINEAR sampler for the pelvis
  translation and one per joint for its rotation quaternion (x, y, z, w), keyframes
  at ``frame / fps`` seconds, quaternion signs made continuous over time.

Blender, three.js, Unity (glTFast) and the Khronos validator read it; the tests load
it back with pygltflib and run the validator.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pygltflib as gl
import roma
import torch

from troupe import __version__, skeleton
from troupe.errors import TroupeError
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs.choreography import Choreography
from troupe.outputs.palette import dancer_rgb, srgb_to_linear

_BONE_HALF_WIDTH = (0.02, 0.05)  # metres: a box's half width is 15% of its bone's length, clamped to this
_HEAD_HALF = 0.09  # metres, half the size of the head block
# the box faces: (axis index of the normal in the (u, v, d) frame, sign)
_FACES = ((0, 1), (0, -1), (1, 1), (1, -1), (2, 1), (2, -1))


def _box(lo: np.ndarray, hi: np.ndarray, frame: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A box [lo, hi] (3,) in local coordinates whose axes are the rows of ``frame``
    (3, 3, world unit vectors) -> (positions (24, 3), normals (24, 3), triangles (12, 3))."""
    pos, nrm, tri = [], [], []
    for axis, sign in _FACES:
        a, b = [k for k in range(3) if k != axis]
        corners = []
        for ca, cb in ((0, 0), (1, 0), (1, 1), (0, 1)):
            p = np.empty(3)
            p[axis] = hi[axis] if sign > 0 else lo[axis]
            p[a] = (lo[a], hi[a])[ca]
            p[b] = (lo[b], hi[b])[cb]
            corners.append(p @ frame)
        normal = sign * frame[axis]
        if np.dot(np.cross(corners[1] - corners[0], corners[2] - corners[0]), normal) < 0:
            corners = corners[::-1]  # counter-clockwise seen from outside
        base = len(pos)
        pos += corners
        nrm += [normal] * 4
        tri += [(base, base + 1, base + 2), (base, base + 2, base + 3)]
    return np.array(pos), np.array(nrm), np.array(tri)


def _frame_along(d: np.ndarray) -> np.ndarray:
    """Rows (u, v, d): an orthonormal frame whose third axis is the unit vector ``d``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(d[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(helper, d)
    u /= np.linalg.norm(u)
    return np.stack((u, np.cross(d, u), d))


def skeleton_mesh() -> dict[str, np.ndarray]:
    """The bind-pose mesh of one dancer (pelvis at the origin): a box per bone bound to
    the bone's parent joint, and a head block bound to the head.

    Returns float32 ``positions`` (V, 3) and ``normals`` (V, 3), uint8 ``joints`` (V, 4),
    float32 ``weights`` (V, 4) and uint16 ``indices`` (3 F,)."""
    rest = skeleton.rest_joints().astype(np.float64)
    parts = []
    for parent, child in skeleton.BONES:
        seg = rest[child] - rest[parent]
        length = float(np.linalg.norm(seg))
        half = float(np.clip(0.15 * length, *_BONE_HALF_WIDTH))
        frame = _frame_along(seg / length)
        lo, hi = np.array([-half, -half, 0.0]), np.array([half, half, length])
        p, n, t = _box(lo, hi, frame)
        parts.append((p + rest[parent], n, t, parent))
    head = skeleton.JOINT_INDEX["head"]
    p, n, t = _box(np.array([-1.0, -0.6, -0.9]) * _HEAD_HALF, np.array([1.0, 1.6, 1.1]) * _HEAD_HALF, np.eye(3))
    parts.append((p + rest[head], n, t, head))
    positions, normals, joints, indices, base = [], [], [], [], 0
    for p, n, t, j in parts:
        positions.append(p)
        normals.append(n)
        joints.append(np.tile([j, 0, 0, 0], (len(p), 1)))
        indices.append(t + base)
        base += len(p)
    count = base
    weights = np.zeros((count, 4), np.float32)
    weights[:, 0] = 1.0
    return {
        "positions": np.concatenate(positions).astype(np.float32),
        "normals": np.concatenate(normals).astype(np.float32),
        "joints": np.concatenate(joints).astype(np.uint8),
        "weights": weights,
        "indices": np.concatenate(indices).astype(np.uint16).ravel(),
    }


def joint_quaternions(smpl_poses: np.ndarray) -> np.ndarray:
    """Axis-angle poses (n, t, 72) -> unit quaternions (n, t, 24, 4) float32 (x, y, z, w),
    each joint's sign flipped where needed so consecutive frames are on the same side."""
    aa = torch.as_tensor(np.asarray(smpl_poses, dtype=np.float64).reshape(*smpl_poses.shape[:2], -1, 3))
    q = roma.rotvec_to_unitquat(aa).numpy()  # (n, t, 24, 4) xyzw
    flips = np.sign(np.sum(q[:, 1:] * q[:, :-1], axis=-1, keepdims=True))  # (n, t-1, 24, 1)
    flips[flips == 0] = 1.0
    q[:, 1:] *= np.cumprod(flips, axis=1)
    return (q / np.linalg.norm(q, axis=-1, keepdims=True)).astype(np.float32)


class _Blob:
    """The binary chunk, its buffer views and accessors."""

    def __init__(self):
        self.chunks: list[bytes] = []
        self.size = 0
        self.views: list[gl.BufferView] = []
        self.accessors: list[gl.Accessor] = []

    def view(self, data: bytes, target: int | None = None) -> int:
        pad = (-self.size) % 4
        if pad:
            self.chunks.append(b"\x00" * pad)
            self.size += pad
        self.views.append(gl.BufferView(buffer=0, byteOffset=self.size, byteLength=len(data), target=target))
        self.chunks.append(data)
        self.size += len(data)
        return len(self.views) - 1

    def accessor(self, view: int, array: np.ndarray, kind: str, offset: int = 0, bounds: bool = False) -> int:
        """An accessor over ``array`` (count, ...) in ``view`` at byte ``offset``."""
        component = {np.dtype(np.float32): gl.FLOAT, np.dtype(np.uint16): gl.UNSIGNED_SHORT,
                     np.dtype(np.uint8): gl.UNSIGNED_BYTE}[array.dtype]
        flat = array.reshape(len(array), -1)
        extra = {"min": flat.min(0).tolist(), "max": flat.max(0).tolist()} if bounds else {}
        self.accessors.append(gl.Accessor(bufferView=view, byteOffset=offset, componentType=component,
                                          count=len(array), type=kind, **extra))
        return len(self.accessors) - 1

    def data(self, array: np.ndarray, kind: str, target: int | None = None, bounds: bool = False) -> int:
        """A buffer view holding ``array`` and an accessor over all of it."""
        return self.accessor(self.view(np.ascontiguousarray(array).tobytes(), target), array, kind, bounds=bounds)

    def bytes(self) -> bytes:
        return b"".join(self.chunks)


def build_gltf(chor: Choreography) -> gl.GLTF2:
    """The glTF document of ``chor`` (described in the module docstring), binary blob attached."""
    n, t, fps = chor.num_dancers, chor.num_frames, chor.fps
    width = max(2, len(str(n - 1)))
    blob = _Blob()
    mesh = skeleton_mesh()
    attributes = gl.Attributes(
        POSITION=blob.data(mesh["positions"], gl.VEC3, gl.ARRAY_BUFFER, bounds=True),
        NORMAL=blob.data(mesh["normals"], gl.VEC3, gl.ARRAY_BUFFER),
        JOINTS_0=blob.data(mesh["joints"], gl.VEC4, gl.ARRAY_BUFFER),
        WEIGHTS_0=blob.data(mesh["weights"], gl.VEC4, gl.ARRAY_BUFFER),
    )
    indices = blob.data(mesh["indices"], gl.SCALAR, gl.ELEMENT_ARRAY_BUFFER, bounds=True)
    rest = skeleton.rest_joints().astype(np.float64)
    ibm = np.tile(np.eye(4), (skeleton.NUM_JOINTS, 1, 1))
    ibm[:, :3, 3] = -rest  # bind pose: every joint unrotated at its rest position
    inverse_bind = blob.data(ibm.transpose(0, 2, 1).astype(np.float32), gl.MAT4)  # column-major
    times = blob.data(np.arange(t, dtype=np.float32) / fps, gl.SCALAR, bounds=True)

    quats = joint_quaternions(chor.smpl_poses)  # (n, t, 24, 4)
    # all animation outputs in one buffer view: per dancer its translation (t, 3), then
    # its rotations joint by joint (24 x (t, 4))
    per_dancer = t * 3 * 4 + skeleton.NUM_JOINTS * t * 4 * 4
    anim_view = blob.view(b"".join(
        chor.root_trans[k].astype(np.float32).tobytes() + quats[k].transpose(1, 0, 2).tobytes() for k in range(n)))

    colours = srgb_to_linear(dancer_rgb(n))  # glTF's baseColorFactor is linear light
    nodes, meshes, skins, materials, roots, samplers, channels = [], [], [], [], [], [], []
    for k in range(n):
        first = len(nodes)
        for j, name in enumerate(skeleton.JOINT_NAMES):
            kids = [first + c for c, p in enumerate(skeleton.PARENTS) if p == j]
            translation = chor.root_trans[k, 0] if j == 0 else skeleton.REST_OFFSETS[j]
            nodes.append(gl.Node(name=f"dancer{k:0{width}d}_{name}", children=kids,
                                 translation=[float(v) for v in translation],
                                 rotation=[float(v) for v in quats[k, 0, j]]))
        materials.append(gl.Material(name=f"dancer{k:0{width}d}", pbrMetallicRoughness=gl.PbrMetallicRoughness(
            baseColorFactor=[*map(float, colours[k]), 1.0], metallicFactor=0.0,
            roughnessFactor=0.8)))
        meshes.append(gl.Mesh(name=f"dancer{k:0{width}d}", primitives=[
            gl.Primitive(attributes=attributes, indices=indices, material=k)]))
        skins.append(gl.Skin(name=f"dancer{k:0{width}d}", joints=list(range(first, first + skeleton.NUM_JOINTS)),
                             inverseBindMatrices=inverse_bind, skeleton=first))
        nodes.append(gl.Node(name=f"dancer{k:0{width}d}", mesh=k, skin=k))
        roots += [first, len(nodes) - 1]

        base = k * per_dancer
        out = blob.accessor(anim_view, chor.root_trans[k].astype(np.float32), gl.VEC3, offset=base)
        samplers.append(gl.AnimationSampler(input=times, output=out, interpolation=gl.ANIM_LINEAR))
        channels.append(gl.AnimationChannel(sampler=len(samplers) - 1,
                                            target=gl.AnimationChannelTarget(node=first, path="translation")))
        for j in range(skeleton.NUM_JOINTS):
            out = blob.accessor(anim_view, quats[k, :, j], gl.VEC4, offset=base + t * 12 + j * t * 16)
            samplers.append(gl.AnimationSampler(input=times, output=out, interpolation=gl.ANIM_LINEAR))
            channels.append(gl.AnimationChannel(sampler=len(samplers) - 1,
                                                target=gl.AnimationChannelTarget(node=first + j, path="rotation")))

    meta = {k: v for k, v in chor.meta.items() if isinstance(v, (str, int, float))}
    data = blob.bytes()
    doc = gl.GLTF2(
        asset=gl.Asset(version="2.0", generator=f"troupe {__version__}"),
        scene=0,
        scenes=[gl.Scene(name="group dance", nodes=roots, extras={"fps": fps, "dancers": n, **meta})],
        nodes=nodes, meshes=meshes, skins=skins, materials=materials,
        animations=[gl.Animation(name="dance", samplers=samplers, channels=channels)],
        accessors=blob.accessors, bufferViews=blob.views, buffers=[gl.Buffer(byteLength=len(data))],
    )
    doc.set_binary_blob(data)
    return doc


def write_glb(chor: Choreography, out: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write ``chor`` as a binary glTF file ``out`` (must end in .glb), atomically."""
    path = check_output_path(out, overwrite, suffixes=(".glb",))
    doc = build_gltf(chor)
    with atomic_path(path, overwrite) as tmp:
        doc.save_binary(str(tmp))
    return path
