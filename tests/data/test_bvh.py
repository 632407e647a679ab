"""BVH import: the parser on hand-made files (unusual channel orders, 6-channel joints,
centimetres), units and frame rates, retargeting (exact on the SMPL skeleton, bone
directions on a CMU-style A-pose rig, Mixamo / generic / user maps, z-up), errors, and
the round trip through troupe's own exporter."""

from __future__ import annotations

import json

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from troupe import skeleton
from troupe.data import bvh, retargeting
from troupe.errors import TroupeError

CHILDREN = [[c for c, p in enumerate(skeleton.PARENTS) if p == j] for j in range(skeleton.NUM_JOINTS)]
Y_UP_TO_Z_UP = retargeting.Z_UP_TO_Y_UP.T


def _depth_first(j: int = 0) -> list[int]:
    return [j] + [k for c in CHILDREN[j] for k in _depth_first(c)]


def smpl_bvh_text(poses: np.ndarray, trans: np.ndarray, fps: float = 30, order: str = "ZXY", unit: float = 100.0,
                  names=skeleton.JOINT_NAMES, z_up: bool = False) -> str:
    """A BVH of SMPL motion on the SMPL skeleton: ``poses`` (t, 72), ``trans`` (t, 3) metres.

    ``order`` is the rotation channel order (Euler angles from scipy, intrinsic), ``unit``
    file units per metre; ``z_up`` writes the same motion in z-up coordinates.
    """
    turn = Y_UP_TO_Z_UP if z_up else np.eye(3)
    mats = turn @ Rotation.from_rotvec(poses.reshape(-1, 3)).as_matrix().reshape(len(poses), 24, 3, 3) @ turn.T
    lines = ["HIERARCHY"]

    def write(j: int, depth: int) -> None:
        pad = "\t" * depth
        off = turn @ skeleton.REST_OFFSETS[j].astype(np.float64) * unit
        chans = (["Xposition", "Yposition", "Zposition"] if j == 0 else []) + [f"{a}rotation" for a in order]
        lines.extend([f"{pad}{'ROOT' if j == 0 else 'JOINT'} {names[j]}", pad + "{",
                      f"{pad}\tOFFSET {off[0]:.6f} {off[1]:.6f} {off[2]:.6f}",
                      f"{pad}\tCHANNELS {len(chans)} {' '.join(chans)}"])
        for c in CHILDREN[j]:
            write(c, depth + 1)
        if not CHILDREN[j]:
            lines.extend([pad + "\tEnd Site", pad + "\t{", pad + "\t\tOFFSET 0.0 1.0 0.0", pad + "\t}"])
        lines.append(pad + "}")

    write(0, 0)
    euler = Rotation.from_matrix(mats.reshape(-1, 3, 3)).as_euler(order, degrees=True).reshape(len(poses), 24, 3)
    root = trans.astype(np.float64) @ turn.T * unit
    lines.extend(["MOTION", f"Frames: {len(poses)}", f"Frame Time: {1.0 / fps:.7f}"])
    for t in range(len(poses)):
        values = list(root[t]) + [v for j in _depth_first() for v in euler[t, j]]
        lines.append(" ".join(f"{v:.6f}" for v in values))
    return "\n".join(lines) + "\n"


def random_motion(frames: int, seed: int = 0, spread: float = 0.6) -> tuple[np.ndarray, np.ndarray]:
    """Smooth random SMPL motion: poses (t, 72) within about ``spread`` rad, trans (t, 3) m."""
    rng = np.random.default_rng(seed)
    phase = np.linspace(0, 2 * np.pi, frames)[:, None]
    poses = spread * np.sin(phase * rng.uniform(0.5, 2, 72) + rng.uniform(0, 6, 72))
    trans = np.stack([np.sin(phase[:, 0]), 0.9 + 0.05 * np.cos(3 * phase[:, 0]), 0.5 * phase[:, 0]], 1)
    return poses.astype(np.float32), trans.astype(np.float32)


def joints_of(motion: retargeting.RetargetedMotion) -> np.ndarray:
    return skeleton.smpl_to_joints(motion.smpl_poses, motion.root_trans)


# ----------------------------------------------------------------------------- parser
HAND_MADE = """HIERARCHY\r
ROOT Base\r
{\r
  OFFSET 1 2 3\r
  CHANNELS 6 Zposition Xposition Yposition Yrotation Xrotation Zrotation\r
  JOINT Mid\r
  {\r
\tOFFSET 0 100 0\r
\tCHANNELS 6 Xposition Yposition Zposition Yrotation Xrotation Zrotation\r
\tJOINT Tip\r
\t{\r
\t\tOFFSET 0 70 0\r
\t\tCHANNELS 3 Xrotation Zrotation Yrotation\r
\t\tEnd Site\r
\t\t{\r
\t\t\tOFFSET 10 0 0\r
\t\t}\r
\t}\r
  }\r
}\r
MOTION\r
Frames: 2\r
Frame Time: 0.0083333\r
5 10 20 30 -40 50   0 90 5 10 20 30   15 25 35\r
0 0 0 0 0 0   0 100 0 0 0 0   0 0 0\r
"""


def test_parser_channel_orders_six_channel_joints_and_centimetres(tmp_path):
    path = tmp_path / "hand.bvh"
    path.write_bytes(HAND_MADE.encode())
    doc = bvh.read_bvh(path)
    assert doc.names == ("Base", "Mid", "Tip", "Tip_end")
    assert doc.parents == (-1, 0, 1, 2)
    assert doc.channels[0] == ("Zposition", "Xposition", "Yposition", "Yrotation", "Xrotation", "Zrotation")
    assert doc.fps == 120.0 and doc.num_frames == 2
    assert bvh.detect_units(doc) == "cm"

    # the oracle: scipy's intrinsic Euler angles (upper-case axes) in file order, column vectors
    r_base = Rotation.from_euler("YXZ", [30, -40, 50], degrees=True).as_matrix()
    r_mid = Rotation.from_euler("YXZ", [10, 20, 30], degrees=True).as_matrix()
    r_tip = Rotation.from_euler("XZY", [15, 25, 35], degrees=True).as_matrix()
    base = np.array([10.0, 20.0, 5.0])  # Zposition 5, Xposition 10, Yposition 20
    mid = base + r_base @ [0.0, 90.0, 5.0]  # position channels replace Mid's OFFSET
    tip = mid + r_base @ r_mid @ [0.0, 70.0, 0.0]
    end = tip + r_base @ r_mid @ r_tip @ [10.0, 0.0, 0.0]
    world = doc.world_positions()
    np.testing.assert_allclose(world[0], np.stack([base, mid, tip, end]) / 100.0, atol=1e-9)
    # frame 1: no rotation, Mid's channels equal its OFFSET -> the rest pose
    np.testing.assert_allclose(world[1], doc.rest_positions() / 100.0 - [0.01, 0.02, 0.03], atol=1e-9)
    np.testing.assert_allclose(doc.world_positions(units="m"), world * 100.0)


def test_a_root_without_channels_is_split_into_the_skeletons_it_holds():
    """A group file: ROOT ``Stage`` (offset, no channels) holding two skeletons, one whose root has
    position channels and one whose root has rotations only; each part keeps its world motion."""
    text = HAND_MADE.replace("ROOT Base", "ROOT Stage\r\n{\r\n  OFFSET 7 -1 4\r\n  CHANNELS 0\r\n  JOINT Base", 1)
    text = text.replace("MOTION", "  JOINT Other\r\n  {\r\n    OFFSET 1 1 1\r\n    CHANNELS 1 Yrotation\r\n"
                        "    End Site\r\n    {\r\n      OFFSET 0 50 0\r\n    }\r\n  }\r\n}\r\nMOTION", 1)
    lines = text.split("\r\n")
    lines[-3] += "   90"  # Other's Yrotation, frame 0 and 1
    lines[-2] += "   0"
    doc = bvh.parse_bvh("\r\n".join(lines))
    parts = doc.split_roots()
    assert [p.names for p in parts] == [("Base", "Mid", "Tip", "Tip_end"), ("Other", "Other_end")]
    assert [p.parents[0] for p in parts] == [-1, -1]
    whole = doc.forward_kinematics()[0]
    np.testing.assert_allclose(np.concatenate([p.forward_kinematics()[0] for p in parts], axis=1), whole[:, 1:],
                               atol=1e-9)


def test_units_are_guessed_from_the_skeleton_size():
    doc = bvh.parse_bvh(HAND_MADE)
    for unit, scale in (("m", 0.01), ("in", 1 / 2.54), ("mm", 10.0)):
        scaled = bvh.BVH(doc.names, doc.parents, doc.offsets * scale, doc.channels, doc.frame_time, doc.motion)
        assert bvh.detect_units(scaled) == unit
    assert bvh.metres_per_unit(doc, 0.5) == 0.5
    with pytest.raises(TroupeError, match="unknown units"):
        bvh.metres_per_unit(doc, "furlong")


@pytest.mark.parametrize("change, message", [
    (lambda s: s.replace("Frames: 2", "Frames: 3"), "truncated"),
    (lambda s: s.replace("Xrotation Zrotation Yrotation", "Xrotation Zrotation Wrotation"), "bad CHANNELS"),
    (lambda s: s.split("MOTION")[0], "no MOTION"),
    (lambda s: s.replace("15 25 35", "15 nan 35"), "NaN"),
    (lambda s: s.replace("15 25 35", "15 x 35"), "not a number"),
    (lambda s: s.replace("OFFSET 0 70 0", "OFFSET 0 70"), "OFFSET"),
    (lambda s: s.replace("\t}\r\n  }\r\n}", "\t}\r\n  }"), "not closed"),
    (lambda s: s.replace("HIERARCHY", "HIERARCHIE"), "HIERARCHY"),
])
def test_malformed_files_are_named(tmp_path, change, message):
    path = tmp_path / "broken.bvh"
    path.write_text(change(HAND_MADE))
    with pytest.raises(TroupeError, match=message) as info:
        bvh.read_bvh(path)
    assert "broken.bvh" in str(info.value)


# ----------------------------------------------------------------------------- retargeting
def test_smpl_skeleton_round_trip_within_a_millimetre_and_resampled(tmp_path):
    poses, trans = random_motion(61, seed=1)
    path = tmp_path / "smpl.bvh"
    path.write_text(smpl_bvh_text(poses, trans, fps=60, order="YXZ", unit=100.0))
    motion = retargeting.import_bvh(path, fps=30)
    assert (motion.rig, motion.up, motion.units, motion.fps) == ("smpl", "y", "cm", 30.0)
    assert motion.smpl_poses.shape == (31, 72) and motion.root_trans.shape == (31, 3)
    expected = skeleton.smpl_to_joints(poses[::2], trans[::2])
    assert np.abs(joints_of(motion) - expected).max() < 1e-3
    # the local rotations themselves come back (compared as matrices)
    got = Rotation.from_rotvec(motion.smpl_poses.reshape(-1, 3)).as_matrix()
    want = Rotation.from_rotvec(poses[::2].reshape(-1, 3)).as_matrix()
    assert np.abs(got - want).max() < 1e-4


def test_z_up_source_is_turned_y_up():
    poses, trans = random_motion(20, seed=2)
    doc = bvh.parse_bvh(smpl_bvh_text(poses, trans, unit=1.0, z_up=True))
    motion = retargeting.retarget(doc)
    assert motion.up == "z"
    assert np.abs(joints_of(motion) - skeleton.smpl_to_joints(poses, trans)).max() < 1e-3
    assert retargeting.retarget(doc, up="y").up == "y"  # the flag overrides detection
    with pytest.raises(TroupeError, match="up axis"):
        retargeting.retarget(doc, up="x")


def test_a_map_that_contradicts_the_tree_is_refused(tmp_path):
    poses, trans = random_motion(5, seed=2)
    doc = bvh.parse_bvh(smpl_bvh_text(poses, trans))
    swapped = {n: n for n in skeleton.JOINT_NAMES} | {"l_knee": "r_knee", "r_knee": "l_knee"}
    path = tmp_path / "swapped.json"
    path.write_text(json.dumps({"joints": swapped}))
    with pytest.raises(TroupeError, match="l_knee on r_knee, which is not below l_hip"):
        retargeting.retarget(doc, rig=path)


def test_mixamo_generic_and_user_maps():
    poses, trans = random_motion(12, seed=3)
    expected = skeleton.smpl_to_joints(poses, trans)
    mixamo = retargeting.load_rig_map("mixamo")
    names = [mixamo.joints[n][0] for n in skeleton.JOINT_NAMES]
    motion = retargeting.retarget(bvh.parse_bvh(smpl_bvh_text(poses, trans, names=names)))
    assert motion.rig == "mixamo" and np.abs(joints_of(motion) - expected).max() < 1e-3
    # another namespace prefix still finds the Mixamo names
    other = [n.replace("mixamorig:", "mixamorig7:") for n in names]
    assert retargeting.retarget(bvh.parse_bvh(smpl_bvh_text(poses, trans, names=other))).rig in ("mixamo", "generic")
    bare = [n.split(":")[1] for n in names]
    assert retargeting.retarget(bvh.parse_bvh(smpl_bvh_text(poses, trans, names=bare))).rig == "generic"


def test_user_json_map(tmp_path):
    poses, trans = random_motion(12, seed=4)
    names = [f"J{j:02d}" for j in range(24)]
    doc = bvh.parse_bvh(smpl_bvh_text(poses, trans, names=names))
    with pytest.raises(TroupeError, match="no shipped rig map"):
        retargeting.retarget(doc)
    good = tmp_path / "mine.json"
    joints = {n: f"J{j:02d}" for j, n in enumerate(skeleton.JOINT_NAMES)}
    good.write_text(json.dumps({"name": "mine", "joints": joints}))
    motion = retargeting.retarget(doc, rig=good)
    assert motion.rig == "mine"
    assert np.abs(joints_of(motion) - skeleton.smpl_to_joints(poses, trans)).max() < 1e-3
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"joints": {"pelvis": "J00", "left_knee": "J04"}}))
    with pytest.raises(TroupeError, match="left_knee"):
        retargeting.retarget(doc, rig=bad)
    partial = tmp_path / "partial.json"
    partial.write_text(json.dumps({"joints": {"pelvis": "J00", "l_hip": "J01"}}))
    with pytest.raises(TroupeError, match="finds no joint for r_hip"):
        retargeting.retarget(doc, rig=partial)
    with pytest.raises(TroupeError, match="neither a JSON file"):
        retargeting.retarget(doc, rig="daz")


# A CMU-style rig (names as in the CMU BVH conversions) with its own proportions, an A-pose
# rest (arms 40 degrees down) and the zero-length joints those files have (LHipJoint, LowerBack,
# LeftShoulder sitting on their parents), in centimetres, 120 fps, Z X Y rotation channels.
def _cmu_rig() -> list[tuple[str, str | None, list[float]]]:
    down = np.deg2rad(40.0)

    def arm(length: float, side: int) -> list[float]:
        return [side * length * np.cos(down), -length * np.sin(down), 0.0]

    rig = [("Hips", None, [0.0, 0.0, 0.0])]
    for s, side in (("L", 1), ("R", -1)):
        full = "Left" if s == "L" else "Right"
        rig += [(f"{s}HipJoint", "Hips", [0.0, 0.0, 0.0]), (f"{full}UpLeg", f"{s}HipJoint", [side * 9.0, -8.0, 0.5]),
                (f"{full}Leg", f"{full}UpLeg", [0.0, -46.0, 0.0]), (f"{full}Foot", f"{full}Leg", [0.0, -45.0, -2.0]),
                (f"{full}ToeBase", f"{full}Foot", [0.0, -6.0, 13.0])]
    rig += [("LowerBack", "Hips", [0.0, 0.0, 0.0]), ("Spine", "LowerBack", [0.0, 11.0, -1.0]),
            ("Spine1", "Spine", [0.0, 22.0, 0.0]), ("Neck", "Spine1", [0.0, 10.0, 0.0]),
            ("Neck1", "Neck", [0.0, 5.0, 1.0]), ("Head", "Neck1", [0.0, 6.0, 1.0])]
    for s, side in (("L", 1), ("R", -1)):
        full = "Left" if s == "L" else "Right"
        rig += [(f"{full}Shoulder", "Spine1", [0.0, 0.0, 0.0]),
                (f"{full}Arm", f"{full}Shoulder", [side * 16.0, 6.0, -1.0]),
                (f"{full}ForeArm", f"{full}Arm", arm(27.0, side)), (f"{full}Hand", f"{full}ForeArm", arm(25.0, side)),
                (f"{full}FingerBase", f"{full}Hand", arm(8.0, side)),
                (f"{s}Thumb", f"{full}Hand", [side * 2.0, 0.0, 3.0])]
    return rig


def cmu_bvh_text(angles: dict[str, np.ndarray], root: np.ndarray) -> str:
    """A CMU-style BVH: ``angles`` joint -> (t, 3) degrees in Z X Y order (missing: zero), ``root`` (t, 3) cm."""
    rig = _cmu_rig()
    kids = {name: [r[0] for r in rig if r[1] == name] for name, _, _ in rig}
    offsets = {name: off for name, _, off in rig}
    lines, order = ["HIERARCHY"], []

    def write(name: str, depth: int) -> None:
        pad = "  " * depth
        chans = ["Xposition", "Yposition", "Zposition"] if depth == 0 else []
        chans += ["Zrotation", "Xrotation", "Yrotation"]
        off = offsets[name]
        lines.extend([f"{pad}{'ROOT' if depth == 0 else 'JOINT'} {name}", pad + "{",
                      f"{pad}  OFFSET {off[0]:.5f} {off[1]:.5f} {off[2]:.5f}",
                      f"{pad}  CHANNELS {len(chans)} {' '.join(chans)}"])
        order.append(name)
        for k in kids[name]:
            write(k, depth + 1)
        if not kids[name]:
            lines.extend([pad + "  End Site", pad + "  {", pad + "    OFFSET 0 2 0", pad + "  }"])
        lines.append(pad + "}")

    write("Hips", 0)
    frames = len(root)
    lines.extend(["MOTION", f"Frames: {frames}", "Frame Time: 0.008333"])
    for t in range(frames):
        values = list(root[t]) + [v for n in order for v in angles.get(n, np.zeros((frames, 3)))[t]]
        lines.append(" ".join(f"{v:.5f}" for v in values))
    return "\n".join(lines) + "\n"


def test_cmu_rig_in_a_pose_matches_bone_directions():
    rng = np.random.default_rng(5)
    frames = 24
    moving = ["Hips", "LeftUpLeg", "LeftLeg", "LeftFoot", "RightUpLeg", "RightLeg", "RightFoot", "Spine", "Spine1",
              "Neck", "Head", "LeftArm", "LeftForeArm", "LeftHand", "RightArm", "RightForeArm", "RightHand"]
    angles = {n: rng.normal(0, 25, (frames, 3)) for n in moving}
    for values in angles.values():
        values[0] = 0.0  # frame 0: the rest A-pose
    root = np.stack([rng.normal(0, 30, frames), 100 + rng.normal(0, 3, frames), rng.normal(0, 30, frames)], 1)
    doc = bvh.parse_bvh(cmu_bvh_text(angles, root))
    assert doc.fps == 120.0 and bvh.detect_units(doc) == "cm"
    rig, mapping = retargeting.choose_rig(doc)
    assert rig.name == "cmu"
    dropped = {skeleton.JOINT_NAMES[j] for j in range(24)} - {skeleton.JOINT_NAMES[j] for j in mapping}
    assert dropped == {"spine1", "l_collar", "r_collar"}  # LowerBack and the shoulders sit on their parents

    motion = retargeting.retarget(doc)
    src, _ = doc.forward_kinematics()
    got = joints_of(motion)
    for child, parent in enumerate(skeleton.PARENTS):
        anc = retargeting._mapped_ancestor(child, mapping) if child in mapping else None
        if anc is None:
            continue
        a = src[:, mapping[child]] - src[:, mapping[anc]]
        b = got[:, child] - got[:, anc]
        cos = (a * b).sum(-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        # one child bone: exact; several (pelvis, spine3): the best fit of bones whose angles
        # differ between the rigs (this rig's shoulders sit 20 degrees lower than SMPL's)
        single = len(retargeting._targets(anc, mapping)) == 1
        assert cos.min() > (0.99999 if single else 0.9), (skeleton.JOINT_NAMES[anc], skeleton.JOINT_NAMES[child])
    # the A-pose arm is kept: 40 degrees below the horizontal
    arm = got[0, skeleton.JOINT_INDEX["l_elbow"]] - got[0, skeleton.JOINT_INDEX["l_shoulder"]]
    assert np.degrees(np.arcsin(-arm[1] / np.linalg.norm(arm))) == pytest.approx(40.0, abs=0.01)
    # root translation in SMPL leg lengths
    leg = 46.0 + np.hypot(45.0, 2.0)
    smpl_leg = retargeting._leg_length(skeleton.rest_joints().astype(np.float64))
    assert motion.scale == pytest.approx(smpl_leg / leg, rel=1e-6)
    np.testing.assert_allclose(motion.root_trans, root * motion.scale, rtol=1e-5, atol=1e-6)


# ----------------------------------------------------------------------------- troupe's exporter
def test_round_trip_through_troupe_export(tmp_path):
    export = pytest.importorskip("troupe.outputs.export")
    from troupe.outputs.choreography import Choreography

    rng = np.random.default_rng(6)
    axis = rng.normal(size=(2, 15, 24, 3))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    poses = (axis * rng.uniform(0, np.pi, (2, 15, 24, 1))).reshape(2, 15, 72).astype(np.float32)
    trans = (rng.normal(0, 2.0, (2, 15, 3)) + [0, 1, 0]).astype(np.float32)
    chor = Choreography.from_smpl(poses, trans, 30)
    for i, path in enumerate(export.export(chor, "bvh", tmp_path / "each.bvh")):
        motion = retargeting.import_bvh(path)
        assert motion.rig == "smpl" and motion.units == "cm"
        assert np.abs(joints_of(motion) - chor.joints[i]).max() < 1e-3
    (group,) = export.export(chor, "bvh", tmp_path / "group.bvh", one_file=True, units="m")
    motions = retargeting.import_bvh_all(group)
    assert len(motions) == 2 and motions[1].units == "m"
    for i, motion in enumerate(motions):
        assert np.abs(joints_of(motion) - chor.joints[i]).max() < 1e-3
    with pytest.raises(TroupeError, match="2 skeletons"):
        retargeting.import_bvh(group)
