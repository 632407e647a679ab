"""The synthetic choreographer: leg IK, the move vocabulary, beats, labels, jumps and walks."""

import pickle

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.data import gdance
from troupe.synth import choreo_synth as cs
from troupe.synth import leg_ik, move_sheet, music_synth, performer
from troupe.synth import moves as mv
from troupe.synth.dataset import SynthConfig, make_group, write_dataset

FPS = 30
TOES = [skeleton.JOINT_INDEX["l_foot"], skeleton.JOINT_INDEX["r_foot"]]


def _joints(poses, trans):
    return skeleton.smpl_to_joints(poses, trans).astype(np.float64)


def test_leg_ik_reaches_the_target_exactly():
    rng = np.random.default_rng(0)
    t = 64
    pelvis = np.stack([rng.uniform(-0.1, 0.1, t), rng.uniform(0.78, 0.9, t), rng.uniform(-0.1, 0.1, t)], 1)
    pelvis_rot = leg_ik.rot_y(rng.uniform(-3, 3, t)) @ leg_ik.rot_x(rng.uniform(-0.2, 0.2, t))
    foot_rot = leg_ik.foot_rotation(rng.uniform(-3, 3, t), rng.uniform(0.0, 0.4, t))
    for side, sx in (("l", 0.1), ("r", -0.1)):
        toe = np.stack([pelvis[:, 0] + sx + rng.uniform(-0.1, 0.1, t), rng.uniform(0.0, 0.1, t),
                        pelvis[:, 2] + rng.uniform(-0.15, 0.2, t)], 1)
        ankle = leg_ik.ankle_from_toe(side, toe, foot_rot)
        hip, knee, ank = leg_ik.solve_leg(side, pelvis, pelvis_rot, ankle, foot_rot)
        mats = np.tile(np.eye(3), (t, 24, 1, 1))
        mats[:, 0] = pelvis_rot
        for name, rot in (("hip", hip), ("knee", knee), ("ankle", ank)):
            mats[:, skeleton.JOINT_INDEX[f"{side}_{name}"]] = rot
        joints, glob = skeleton.forward_kinematics(torch.tensor(mats), torch.tensor(pelvis), return_global=True)
        assert np.abs(joints.numpy()[:, skeleton.JOINT_INDEX[f"{side}_foot"]] - toe).max() < 1e-6
        assert np.abs(glob.numpy()[:, skeleton.JOINT_INDEX[f"{side}_ankle"]] - foot_rot).max() < 1e-6
        assert (knee[:, 2, 1] >= -1e-9).all()  # a positive x rotation: the knee bends, never backwards


@pytest.mark.parametrize("move", mv.MOVES, ids=lambda m: m.name)
def test_every_move_keeps_stance_feet_planted_and_ends_in_the_stance(move):
    poses, trans, ids, clock = move_sheet.dance_move(move)
    joints = _joints(poses, trans)
    assert joints[..., list(skeleton.FOOT_JOINTS), 1].min() > -0.01  # nothing below the floor
    # a toe on the floor (below 3 mm) stays where it is: no sliding while planted
    toes = joints[:, TOES]
    down = (toes[1:, :, 1] < 0.003) & (toes[:-1, :, 1] < 0.003)
    slide = np.linalg.norm(np.diff(toes[..., [0, 2]], axis=0), axis=-1)[down]
    assert slide.max() < 0.002, f"{move.name}: a planted toe slid {slide.max() * 100:.2f} cm in a frame"
    # the move ends where it started, turned by its turn, and is labelled where it is danced
    end = int(np.ceil(clock.time(move_sheet.LEAD_COUNTS + move.counts + 2) * FPS))
    centre = joints[:, TOES][..., [0, 2]].mean(1)  # the feet come back to where they were
    assert np.linalg.norm(centre[end] - centre[0]) < 0.03, move.name
    rot = skeleton.axis_angle_to_matrix(torch.tensor(poses[end, :3])).numpy()
    yaw = np.rad2deg(np.arctan2(rot[0, 2], rot[2, 2]))
    assert abs(((yaw - move.turn) + 180) % 360 - 180) < 5.0, (move.name, yaw)
    labelled = np.flatnonzero(ids == mv.MOVE_INDEX[move.name])
    first = clock.time(move_sheet.LEAD_COUNTS) * FPS
    assert abs(labelled[0] - first) <= 1 and len(labelled) == pytest.approx(move.counts * 60 / 110 * FPS, abs=2)


def test_moves_are_data_with_the_promised_vocabulary():
    names = {m.name for m in mv.MOVES}
    for required in ("step_touch", "box_step", "grapevine", "kick_ball_change", "shuffle", "march", "slide",
                     "lunge", "squat_bounce", "hip_sway", "body_wave", "pivot_half", "pivot_full", "spin", "hop",
                     "jump", "arm_wave", "clap_step", "punch", "point", "cha_cha", "charleston", "cabbage_patch"):
        assert required in names
    assert len(names) >= 24 and len({s for m in mv.MOVES for s in m.styles}) >= 5
    for m in mv.MOVES:
        for plant in m.left + m.right:
            assert 0 <= plant.on <= m.counts, m.name
        for a, b in m.jumps:
            assert a < b <= m.counts, m.name


def test_jumps_fly_a_ballistic_arc_with_both_feet_off_the_floor():
    for name in ("jump", "jump_turn", "leap", "hop"):
        poses, trans, _, _ = move_sheet.dance_move(mv.BY_NAME[name])
        joints = _joints(poses, trans)
        lowest = joints[..., list(skeleton.FOOT_JOINTS), 1].min(-1)
        air = lowest > 0.01
        runs = np.split(np.flatnonzero(air), np.flatnonzero(np.diff(np.flatnonzero(air)) > 1) + 1)
        longest = max(runs, key=len)
        assert len(longest) / FPS >= 0.2, f"{name}: {len(longest)} frames in the air"
        y = trans[longest, 1].astype(np.float64)
        accel = np.diff(y, 2) * FPS ** 2
        assert np.allclose(accel, -performer.GRAVITY, atol=0.05), (name, accel)
        if name != "hop":
            assert lowest[longest].max() > 0.05  # clearly off the floor


def _click_track(bpm: float, seconds: float, offset: float = 0.21) -> music_synth.Track:
    """A track of clicks every beat from ``offset`` s, four beats a bar, in two sections."""
    sr = 8000
    beats = offset + np.arange(int((seconds - offset) * bpm / 60) + 1) * 60.0 / bpm
    wave = np.zeros(int(seconds * sr), dtype=np.float32)
    for b in beats:
        i = int(b * sr)
        wave[i:i + 80] += np.hanning(160)[80:].astype(np.float32) * 0.8
    half = beats[len(beats) // 8 * 4]
    sections = (music_synth.Section(0.0, half, "verse", 0.6), music_synth.Section(half, seconds, "chorus", 0.9))
    return music_synth.Track(wave, sr, bpm, "house", "C", beats, beats[::4], sections)


def test_steps_and_move_starts_land_on_the_beats_of_a_click_track():
    track = _click_track(123.0, 24.0)  # 14.63 frames a beat: not a whole number of frames
    dance = cs.dance_for_track(track, 4, seed=5)
    joints = _joints(dance.smpl_poses, dance.root_trans)
    half_beats = track.beat_times[0] + np.arange(2 * len(track.beat_times)) * 30.0 / 123.0
    err = []
    for i in range(4):
        for toe in TOES:
            h = joints[i, :, toe, 1]
            landing = np.flatnonzero((h[1:] < 0.003) & (h[:-1] > 0.01)) + 1  # the frame the toe is down
            err += [np.abs(half_beats - f / FPS).min() for f in landing]
        starts = np.flatnonzero(np.diff(dance.move_ids[i]) != 0) + 1
        bar_err = [np.abs(track.beat_times - f / FPS).min() for f in starts]
        assert max(bar_err) <= 3.5 / FPS  # moves start on beats (a dancer's own timing is within 2.5 frames)
    assert len(err) > 40
    assert np.median(err) < 1.5 / FPS and np.percentile(err, 90) < 3.5 / FPS, np.percentile(err, [50, 90])


def test_labels_line_up_with_frames_and_reach_the_files(tmp_path):
    root = write_dataset(tmp_path / "d", SynthConfig(groups=2, seed=4, duration_s=12.0), progress=False)
    for path in sorted((root / "motions_smpl").glob("*.pkl")):
        with open(path, "rb") as fh:
            data = pickle.load(fh)
        n, t = data["smpl_poses"].shape[:2]
        ids = np.asarray(data["move_ids"])
        assert ids.shape == (n, t) and ids.dtype.kind == "i"
        assert data["move_names"] == list(mv.MOVE_NAMES)
        assert ids.min() >= -1 and ids.max() < len(mv.MOVE_NAMES) and (ids >= 0).mean() > 0.95
        poses, trans, meta = gdance.read_motion(path)  # readers ignore the new keys
        assert poses.shape == (n, t, 72) and meta["synthetic"]
    # in a dance, frames labelled with a jump hold airborne frames and frames labelled spin a whole turn
    for index in range(8):
        _, _, dance = make_group(index, SynthConfig(groups=1, seed=21, duration_s=20.0))
        joints = _joints(dance.smpl_poses, dance.root_trans)
        lowest = joints[..., list(skeleton.FOOT_JOINTS), 1].min(-1)
        for name in ("jump", "jump_turn"):
            mask = dance.move_ids == mv.MOVE_INDEX[name]
            if mask.any():
                assert (lowest[mask] > 0.05).mean() > 0.05, name
            assert (lowest[dance.move_ids == mv.MOVE_INDEX["groove"]] <= 0.05).all()


def _walk_group():
    for index in range(40):
        _, track, dance = make_group(index, SynthConfig(groups=1, seed=11, duration_s=20.0, min_dancers=4))
        if (dance.move_ids == mv.MOVE_INDEX[mv.WALK]).any():
            return track, dance
    raise AssertionError("no formation change in 40 groups")


def test_a_formation_change_travels_by_steps():
    track, dance = _walk_group()
    joints = _joints(dance.smpl_poses, dance.root_trans)
    walking = dance.move_ids == mv.MOVE_INDEX[mv.WALK]
    moved = 0
    for i in range(len(joints)):
        frames = np.flatnonzero(walking[i])
        if len(frames) < 10:
            continue
        distance = np.linalg.norm(dance.root_trans[i, frames[-1], [0, 2]] - dance.root_trans[i, frames[0], [0, 2]])
        toes = joints[i][frames][:, TOES]
        down = toes[..., 1] < 0.003
        # where the feet touch down: each touch-down a footfall; a foot moves at most MAX_STRIDE per step
        falls = []
        for k in range(2):
            starts = np.flatnonzero(down[1:, k] & ~down[:-1, k]) + 1
            falls.append(toes[starts, k][:, [0, 2]])
            strides = np.linalg.norm(np.diff(falls[-1], axis=0), axis=-1)
            assert strides.size == 0 or strides.max() <= cs.MAX_STRIDE + 0.05
        both = down.all(-1)
        glide = np.linalg.norm(np.diff(toes[..., [0, 2]], axis=0), axis=-1)[down[1:] & down[:-1]]
        assert glide.size == 0 or glide.max() < 0.002  # planted feet never glide
        if distance > 1.0:
            moved += 1
            assert sum(len(f) for f in falls) >= distance / cs.MAX_STRIDE
            assert both.mean() < 0.9  # the dancer is stepping, not standing on both feet
    assert moved >= 1


@pytest.mark.parametrize("index", range(4))
def test_dancers_stay_apart_and_on_the_floor(index):
    _, _, dance = make_group(index, SynthConfig(groups=1, seed=21, duration_s=20.0, min_dancers=5, max_dancers=8))
    joints = _joints(dance.smpl_poses, dance.root_trans)
    assert joints[..., list(skeleton.FOOT_JOINTS), 1].min() > -0.01
    xz = dance.root_trans[..., [0, 2]]
    d = np.linalg.norm(xz[:, None] - xz[None], axis=-1)
    d[np.arange(len(xz)), np.arange(len(xz))] = np.inf
    assert d.min() > 0.6


def test_the_move_table_in_the_docs_is_the_vocabulary():
    from pathlib import Path

    docs = Path(__file__).resolve().parents[2] / "docs"
    text = (docs / "moves.md").read_text()
    assert move_sheet.move_table() in text  # regenerate with python -m troupe.synth.move_sheet docs/images/moves.png
    assert (docs / "images" / "moves.png").is_file()
    for name in mv.MOVE_NAMES:
        assert f"| `{name}` |" in text
