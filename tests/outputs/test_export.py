"""Tests for troupe.outputs.export: BVH read back by two public parsers, glTF read back and
validated, the AIOZ-GDance pickle round trip, file naming, and the command line."""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import bvh as bvh_parser
import numpy as np
import pygltflib
import pytest
from scipy.spatial.transform import Rotation

with warnings.catch_warnings():  # bvhio does `import glm`, which PyGLM plans to deprecate
    warnings.simplefilter("ignore", PendingDeprecationWarning)
    import bvhio
    import glm

from troupe import skeleton
from troupe.cli.main import main
from troupe.data import gdance
from troupe.errors import TroupeError
from troupe.outputs.choreography import Choreography
from troupe.outputs.export import export
from troupe.outputs.export.bvh import HIERARCHY_ORDER, dancer_paths, euler_zyx_to_matrix, matrix_to_euler_zyx
from troupe.outputs.export.gltf import build_gltf

FPS = 30


def random_dance(n: int = 3, t: int = 7, seed: int = 0) -> Choreography:
    """Random poses with angles up to pi (every joint), roots wandering over metres."""
    rng = np.random.default_rng(seed)
    axis = rng.normal(size=(n, t, 24, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    angle = rng.uniform(0, np.pi, (n, t, 24, 1))
    angle[0, 0] = np.pi  # half turns exactly
    poses = (axis * angle).reshape(n, t, 72).astype(np.float32)
    trans = (rng.normal(0, 2.0, (n, t, 3)) + [0, 1, 0]).astype(np.float32)
    return Choreography.from_smpl(poses, trans, FPS, music="song.wav", seed=seed)


def dataset_dance(root: Path) -> Choreography:
    name = gdance.read_split(root, "train")[0]
    poses, trans, meta = gdance.read_motion(root / "motions_smpl" / f"{name}.pkl")
    return Choreography.from_smpl(poses[:, :20], trans[:, :20], int(meta["fps"]), music=f"{name}.wav")


# ----------------------------------------------------------------------------- Euler
def test_euler_zyx_is_exact_including_gimbal_lock():
    rng = np.random.default_rng(1)
    mats = Rotation.random(2000, random_state=2).as_matrix()
    locked = euler_zyx_to_matrix(np.stack((rng.uniform(-3, 3, 50), np.full(50, np.pi / 2), rng.uniform(-3, 3, 50)), 1))
    locked_neg = euler_zyx_to_matrix(np.stack((rng.uniform(-3, 3, 50), np.full(50, -np.pi / 2),
                                               rng.uniform(-3, 3, 50)), 1))
    for m in (mats, locked, locked_neg, np.eye(3)[None]):
        np.testing.assert_allclose(euler_zyx_to_matrix(matrix_to_euler_zyx(m)), m, atol=1e-9)
    # the convention: intrinsic z, then y, then x (= scipy's "ZYX")
    zyx = rng.uniform(-1.5, 1.5, (100, 3))
    np.testing.assert_allclose(euler_zyx_to_matrix(zyx), Rotation.from_euler("ZYX", zyx).as_matrix(), atol=1e-12)


# ----------------------------------------------------------------------------- BVH
def _bvhio_fk(joint, parent=None, frame: int = 0, out=None) -> dict[str, np.ndarray]:
    """World joint positions of a bvhio joint tree at ``frame`` from bvhio's own
    reading of the channels (its Euler -> quaternion) and its local positions (the OFFSET,
    or the position channels of a joint that has them)."""
    out = {} if out is None else out
    key = joint.Keyframes[frame]
    rot = np.array(glm.mat3_cast(key.Rotation))
    if parent is None:
        pos = np.array(key.Position)
    else:
        pos = parent[0] + parent[1] @ np.array(key.Position)
        rot = parent[1] @ rot
    out[joint.Name] = pos
    for child in joint.Children:
        _bvhio_fk(child, (pos, rot), frame, out)
    return out


def test_bvh_per_dancer_matches_troupe_fk_within_a_millimetre(tmp_path):
    chor = random_dance()
    paths = export(chor, "bvh", tmp_path / "bvh")
    assert [p.name for p in paths] == ["dancer_00.bvh", "dancer_01.bvh", "dancer_02.bvh"]
    assert sorted(p.name for p in (tmp_path / "bvh").iterdir()) == [p.name for p in paths]  # no temp files
    for i, path in enumerate(paths):
        doc = bvhio.readAsBvh(str(path))
        assert doc.FrameCount == chor.num_frames and doc.FrameTime == pytest.approx(1 / FPS, abs=1e-8)
        layout = [j.Name for j, _, _ in doc.Root.layout()]
        assert layout == [skeleton.JOINT_NAMES[j] for j in HIERARCHY_ORDER]
        assert doc.Root.Channels == ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
        assert all(j.Channels == ["Zrotation", "Yrotation", "Xrotation"] for j, _, _ in doc.Root.layout()[1:])
        for t in range(chor.num_frames):
            world = _bvhio_fk(doc.Root, frame=t)
            got = np.array([world[name] for name in skeleton.JOINT_NAMES]) / 100.0  # cm -> m
            np.testing.assert_allclose(got, chor.joints[i, t], atol=1e-3)


def _elementary(axis: str, deg: float) -> np.ndarray:
    c, s = np.cos(np.radians(deg)), np.sin(np.radians(deg))
    return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _bvh_package_fk(node, parent, values, out):
    """World positions from the `bvh` package's reading of a joint tree: our own FK of the raw
    channels (rotations multiplied in the order the CHANNELS line lists them), position
    channels on any joint, consuming ``values`` (one frame's line) in hierarchy order."""
    chans = node["CHANNELS"][1:]
    vals = [float(values.pop(0)) for _ in chans]
    rot = np.eye(3)
    for ch, v in zip(chans, vals):
        if ch.endswith("rotation"):
            rot = rot @ _elementary(ch[0], v)
    local = np.array([float(v) for v in node["OFFSET"]])
    for k, axis in enumerate("XYZ"):  # a position channel replaces that part of the OFFSET
        if axis + "position" in chans:
            local[k] = vals[chans.index(axis + "position")]
    pos, rot = (local, rot) if parent is None else (parent[0] + parent[1] @ local, parent[1] @ rot)
    out[node.name] = pos
    for child in node.filter("JOINT"):
        _bvh_package_fk(child, (pos, rot), values, out)


@pytest.mark.parametrize("units, scale", [("m", 1.0), ("cm", 100.0)])
def test_bvh_one_file_is_one_hierarchy_that_both_parsers_read_whole(tmp_path, units, scale):
    """One ROOT ``group`` (no offset, no channels) whose children are the dancers' pelvises with
    the 6 root channels each: bvhio and the `bvh` package read every dancer, within 1 mm of FK."""
    chor = random_dance(n=3, t=5, seed=4)
    (path,) = export(chor, "bvh", tmp_path / "group.bvh", one_file=True, units=units)
    names = [f"dancer{i:02d}_{skeleton.JOINT_NAMES[j]}" for i in range(chor.num_dancers) for j in HIERARCHY_ORDER]

    doc = bvh_parser.Bvh(path.read_text())
    (root,) = doc.root.filter("ROOT")
    assert root.name == "group" and root["OFFSET"] == ["0.000000"] * 3 and root["CHANNELS"] == ["0"]
    assert [c.name for c in root.filter("JOINT")] == ["dancer00_pelvis", "dancer01_pelvis", "dancer02_pelvis"]
    assert doc.get_joints_names()[1:] == names
    assert doc.nframes == chor.num_frames and doc.frame_time == pytest.approx(1 / FPS, abs=1e-8)
    assert len(doc.frames[0]) == 3 * 75
    for t in range(chor.num_frames):
        values, world = list(doc.frames[t]), {}
        _bvh_package_fk(root, None, values, world)
        assert not values
        for i in range(chor.num_dancers):
            got = np.array([world[f"dancer{i:02d}_{name}"] for name in skeleton.JOINT_NAMES]) / scale
            np.testing.assert_allclose(got, chor.joints[i, t], atol=1e-3)

    group = bvhio.readAsBvh(str(path))
    assert group.Root.Name == "group" and group.Root.Channels == [] and group.FrameCount == chor.num_frames
    assert [j.Name for j, _, _ in group.Root.layout()][1:] == names
    for pelvis in group.Root.Children:
        assert pelvis.Channels == ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
    for t in range(chor.num_frames):
        world = _bvhio_fk(group.Root, frame=t)
        for i in range(chor.num_dancers):
            got = np.array([world[f"dancer{i:02d}_{name}"] for name in skeleton.JOINT_NAMES]) / scale
            np.testing.assert_allclose(got, chor.joints[i, t], atol=1e-3)


def test_bvh_reads_back_through_troupes_own_importer(tmp_path, small_dataset):
    from troupe.data.retargeting import import_bvh_all

    chor = dataset_dance(small_dataset)
    for one_file, out in ((False, tmp_path / "each"), (True, tmp_path / "group.bvh")):
        motions = [m for p in export(chor, "bvh", out, one_file=one_file) for m in import_bvh_all(p)]
        assert len(motions) == chor.num_dancers and {m.rig for m in motions} == {"smpl"}
        joints = np.stack([skeleton.smpl_to_joints(m.smpl_poses, m.root_trans) for m in motions])
        np.testing.assert_allclose(joints, chor.joints, atol=1e-3)


def test_bvh_angles_are_continuous_over_time(tmp_path):
    t = 40
    poses = np.zeros((1, t, 72), np.float32)
    poses[0, :, 1] = np.linspace(0, 4 * np.pi, t)  # the root turns twice about y
    chor = Choreography.from_smpl(poses, np.zeros((1, t, 3), np.float32), FPS)
    (path,) = export(chor, "bvh", tmp_path / "{i}.bvh")
    doc = bvh_parser.Bvh(path.read_text())
    yaw = np.array(doc.frames_joint_channels("pelvis", ["Yrotation"]), float)[:, 0]
    z = np.array(doc.frames_joint_channels("pelvis", ["Zrotation"]), float)[:, 0]
    assert np.abs(np.diff(yaw)).max() < 30 or np.abs(np.diff(z)).max() < 30  # unwrapped, no 360 jumps


def test_bvh_names(tmp_path):
    assert dancer_paths(tmp_path / "d.bvh", 3) == [tmp_path / f"d_{i:02d}.bvh" for i in range(3)]
    assert dancer_paths(tmp_path / "x_{i:03d}.bvh", 2) == [tmp_path / "x_000.bvh", tmp_path / "x_001.bvh"]
    assert dancer_paths(tmp_path / "out", 101)[100] == tmp_path / "out" / "dancer_100.bvh"
    with pytest.raises(TroupeError, match="same name"):
        dancer_paths(tmp_path / "x{{}}.bvh", 2)
    with pytest.raises(TroupeError, match="pattern"):
        dancer_paths(tmp_path / "{dancer}.bvh", 2)
    with pytest.raises(TroupeError, match="ending in .bvh"):
        export(random_dance(1, 2), "bvh", tmp_path / "g.txt", one_file=True)


def test_bvh_refuses_to_overwrite_and_leaves_nothing(tmp_path):
    chor = random_dance(2, 3)
    (tmp_path / "d_01.bvh").write_text("old")
    with pytest.raises(TroupeError, match="--overwrite"):
        export(chor, "bvh", tmp_path / "d.bvh")
    assert [p.name for p in tmp_path.iterdir()] == ["d_01.bvh"] and (tmp_path / "d_01.bvh").read_text() == "old"
    export(chor, "bvh", tmp_path / "d.bvh", overwrite=True)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d_00.bvh", "d_01.bvh"]
    with pytest.raises(TroupeError, match="units"):
        export(chor, "bvh", tmp_path / "e.bvh", units="mm")
    with pytest.raises(TroupeError, match="does not exist"):
        export(chor, "bvh", tmp_path / "no" / "such" / "folder")
    assert not (tmp_path / "no").exists()


# ----------------------------------------------------------------------------- glTF
def _accessor_array(doc: pygltflib.GLTF2, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    dtype = {pygltflib.FLOAT: np.float32, pygltflib.UNSIGNED_SHORT: np.uint16, pygltflib.UNSIGNED_BYTE: np.uint8}
    width = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}[acc.type]
    blob = doc.binary_blob()
    start = view.byteOffset + acc.byteOffset
    return np.frombuffer(blob, dtype[acc.componentType], acc.count * width, start).reshape(acc.count, width)


def _quat_matrix(q: np.ndarray) -> np.ndarray:
    return Rotation.from_quat(q).as_matrix()  # x, y, z, w as glTF


def test_glb_reads_back_and_animates_the_same_joints(tmp_path):
    chor = random_dance(n=3, t=9, seed=3)
    (path,) = export(chor, "gltf", tmp_path / "dance.glb")
    doc = pygltflib.GLTF2().load(str(path))
    n, t = chor.num_dancers, chor.num_frames
    assert len(doc.nodes) == n * 25 and len(doc.skins) == n and len(doc.meshes) == n and len(doc.materials) == n
    assert len(doc.scenes[doc.scene].nodes) == 2 * n
    (anim,) = doc.animations
    assert len(anim.channels) == len(anim.samplers) == n * 25
    times = _accessor_array(doc, anim.samplers[0].input)[:, 0]
    np.testing.assert_allclose(times, np.arange(t) / FPS, atol=1e-6)
    time_acc = doc.accessors[anim.samplers[0].input]
    assert time_acc.min == [0.0] and time_acc.max[0] == pytest.approx((t - 1) / FPS)
    pos_acc = doc.accessors[doc.meshes[0].primitives[0].attributes.POSITION]
    verts = _accessor_array(doc, doc.meshes[0].primitives[0].attributes.POSITION)
    np.testing.assert_allclose(pos_acc.min, verts.min(0))
    np.testing.assert_allclose(pos_acc.max, verts.max(0))
    colours = {tuple(m.pbrMetallicRoughness.baseColorFactor) for m in doc.materials}
    assert len(colours) == n

    # sample the animation at every keyframe and run FK through the node tree
    values = {(ch.target.node, ch.target.path): _accessor_array(doc, anim.samplers[ch.sampler].output)
              for ch in anim.channels}
    assert all(len(v) == t for v in values.values())
    for k in range(n):
        skin = doc.skins[k]
        joints = skin.joints
        assert [doc.nodes[j].name for j in joints] == [f"dancer{k:02d}_{name}" for name in skeleton.JOINT_NAMES]
        for frame in range(t):
            world: dict[int, tuple[np.ndarray, np.ndarray]] = {}
            for j, node_index in enumerate(joints):
                animated = values.get((node_index, "translation"))
                trans = animated[frame] if animated is not None else np.array(doc.nodes[node_index].translation)
                rot = _quat_matrix(values[(node_index, "rotation")][frame])
                if j == 0:
                    world[j] = (np.asarray(trans, float), rot)
                else:
                    pp, pr = world[skeleton.PARENTS[j]]
                    world[j] = (pp + pr @ np.asarray(trans, float), pr @ rot)
            got = np.array([world[j][0] for j in range(24)])
            np.testing.assert_allclose(got, chor.joints[k, frame], atol=1e-4)
    # the skinned mesh in the bind pose sits on the rest skeleton
    ibm = _accessor_array(doc, doc.skins[0].inverseBindMatrices).reshape(-1, 4, 4).transpose(0, 2, 1)
    np.testing.assert_allclose(ibm[:, :3, 3], -skeleton.rest_joints(), atol=1e-6)


def _validator() -> Path:
    node = shutil.which("node")
    if node is None:
        pytest.skip("node is not installed")
    module = Path(sys.prefix) / "node" / "node_modules" / "gltf-validator"
    if not module.is_dir():
        pytest.fail(f"gltf-validator is not installed in {module.parent}; `make test` installs it "
                    f"(npm install --prefix {module.parent.parent} gltf-validator)")
    return module


def test_glb_passes_the_khronos_validator(tmp_path, small_dataset):
    module = _validator()
    chor = dataset_dance(small_dataset)
    chor_many = random_dance(n=2, t=4, seed=9)
    script = ("const v = require(process.argv[1]); const fs = require('fs');"
              "v.validateBytes(new Uint8Array(fs.readFileSync(process.argv[2])))"
              ".then(r => console.log(JSON.stringify(r.issues))).catch(e => { console.error(e); process.exit(1); });")
    for k, c in enumerate((chor, chor_many)):
        path = export(c, "gltf", tmp_path / f"d{k}.glb")[0]
        res = subprocess.run(["node", "-e", script, str(module), str(path)], capture_output=True, text=True,
                             timeout=120)
        assert res.returncode == 0, res.stderr
        issues = json.loads(res.stdout)
        assert issues["numErrors"] == 0 and issues["numWarnings"] == 0, issues["messages"][:5]


def test_glb_errors(tmp_path):
    with pytest.raises(TroupeError, match=".glb"):
        export(random_dance(1, 2), "gltf", tmp_path / "x.gltf")
    (tmp_path / "x.glb").write_bytes(b"old")
    with pytest.raises(TroupeError, match="--overwrite"):
        export(random_dance(1, 2), "gltf", tmp_path / "x.glb")
    assert (tmp_path / "x.glb").read_bytes() == b"old" and len(list(tmp_path.iterdir())) == 1
    with pytest.raises(TroupeError, match="only to --format bvh"):
        export(random_dance(1, 2), "gltf", tmp_path / "y.glb", units="m")
    assert build_gltf(random_dance(1, 1)).animations[0].samplers  # a single frame still animates


# ----------------------------------------------------------------------------- gdance
def test_gdance_round_trip_is_exact(tmp_path, small_dataset):
    for chor in (random_dance(), dataset_dance(small_dataset)):
        (path,) = export(chor, "gdance", tmp_path / "seq.pkl", overwrite=True)
        poses, trans, meta = gdance.read_motion(path)
        np.testing.assert_array_equal(poses, chor.smpl_poses)
        np.testing.assert_array_equal(trans, chor.root_trans)
        assert meta["fps"] == FPS and meta["orig_end"] == chor.num_frames and meta["music"] == chor.meta["music"]


# ----------------------------------------------------------------------------- command line
def test_cli_exports_a_dataset_group_and_generated_like_files(tmp_path, small_dataset, capsys):
    pkl = tmp_path / "group.pkl"
    assert main(["export", str(small_dataset), "--split", "train", "--format", "gdance", "--out", str(pkl)]) == 0
    assert main(["export", str(pkl), "--format", "bvh", "--out", str(tmp_path / "bvh"), "--duration", "0.5"]) == 0
    files = sorted((tmp_path / "bvh").iterdir())
    n = gdance.read_motion(pkl)[0].shape[0]
    assert len(files) == n and bvhio.readAsBvh(str(files[0])).FrameCount == 15
    npz = random_dance(2, 6).save(tmp_path / "gen.npz")
    assert main(["export", str(npz), "--format", "gltf", "--out", str(tmp_path / "gen.glb")]) == 0
    assert main(["export", str(npz), "--format", "bvh", "--one-file", "--units", "m",
                 "--out", str(tmp_path / "gen.bvh")]) == 0
    capsys.readouterr()
    # refusals are one line with exit status 2
    for argv in (["export", str(npz), "--format", "gltf", "--out", str(tmp_path / "gen.glb")],
                 ["export", str(npz), "--format", "gltf", "--units", "m", "--out", str(tmp_path / "u.glb")],
                 ["export", str(tmp_path / "missing.npz"), "--format", "bvh", "--out", str(tmp_path / "m")]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("troupe: error: ")
