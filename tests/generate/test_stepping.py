"""Travel by stepping (troupe.generate.stepping, and foot locking with steps=True)."""

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.generate.footlock import foot_lock
from troupe.generate.generator import DanceGenerator
from troupe.generate.keyframes import parse_keyframes
from troupe.generate.stepping import LIFT_M, MAX_STEP_M, footfalls, plan_steps, travel_segments
from troupe.metrics import motion
from troupe.synth import music_synth

FPS = 30


def walking_body(t=150, start=30, stop=120, distance=2.4, n=1):
    """A standing SMPL body (n, t) that glides ``distance`` m along +x between frames ``start`` and
    ``stop`` (smoothstep), its feet flat."""
    poses = np.zeros((n, t, 72), np.float32)
    poses[..., 4 * 3] = poses[..., 5 * 3] = 0.25  # knees a little bent
    poses[..., 7 * 3] = poses[..., 8 * 3] = -0.1
    root = np.zeros((n, t, 3), np.float32)
    u = np.clip((np.arange(t) - start) / (stop - start), 0, 1)
    root[..., 0] = distance * u * u * (3 - 2 * u)
    joints = skeleton.smpl_to_joints(poses, root)
    root[..., 1] -= joints[..., list(skeleton.FOOT_JOINTS), 1].min()  # feet on the floor
    return poses, root


def test_travel_is_found_where_the_path_moves_and_only_there():
    _, root = walking_body()
    segments = travel_segments(root[0][:, [0, 2]], FPS)
    assert len(segments) == 1
    a, b = segments[0]
    assert 20 <= a <= 50 and 100 <= b <= 130
    still = np.zeros((150, 2))
    still[:, 0] = 0.05 * np.sin(np.arange(150) / 3)  # swaying in place
    assert travel_segments(still, FPS) == []


def test_a_dancer_turning_on_the_spot_steps_round_instead_of_twisting_on_held_feet():
    """A half turn in 0.7 s in place, both feet "in contact" all along: held, the feet would stay where the turn
    found them and skate once the leash lets go; stepped (``turn_steps``, which generation sets for the turn plan's
    turns), they are planted around the dancer at its new heading."""
    t = 150
    poses, root = walking_body(t=t, distance=0.0)
    yaw = np.pi * np.clip((np.arange(t) - 60) / 21, 0, 1)  # a half turn from frame 60 to 81
    spin = np.zeros((1, t, 3), np.float32)
    spin[..., 1] = yaw
    poses[..., :3] = skeleton.matrix_to_axis_angle(skeleton.axis_angle_to_matrix(torch.from_numpy(spin))).numpy()
    still = np.zeros((t, 2))
    assert travel_segments(still, FPS) == []  # no travel
    segments = travel_segments(still, FPS, heading=yaw)
    assert len(segments) == 1 and segments[0][0] <= 60 and segments[0][1] >= 81  # but a turn
    contact = np.ones((1, t, 2), bool)
    beats = np.arange(0, t, 15.0)
    held_p, held_r = foot_lock(poses, root, contact, steps=True, fps=FPS, beats=beats)  # travel only: held
    step_p, step_r = foot_lock(poses, root, contact, steps=True, fps=FPS, beats=beats, turn_steps=True)
    held, stepped = skeleton.smpl_to_joints(held_p, held_r), skeleton.smpl_to_joints(step_p, step_r)
    turn = slice(50, 100)
    lifts, skate = {}, {}
    for name, joints in (("held", held), ("stepped", stepped)):
        ankles = joints[0, :, [7, 8], 1].T - joints[0, :, [7, 8], 1].min()
        lifts[name] = sum(motion.count_steps(ankles[turn, leg]) for leg in range(2))
        down = ankles[turn][1:] < 0.01  # an ankle on the floor
        slide = np.linalg.norm(np.diff(joints[0, turn][:, [7, 8]][..., [0, 2]], axis=0), axis=-1) * 100
        skate[name] = slide[down].mean()
    assert lifts["held"] == 0 and lifts["stepped"] >= 2, lifts  # the feet step round
    assert skate["stepped"] < 0.25 * skate["held"], skate  # and a planted ankle stays (nearly) put
    # after the turn the feet are on either side of the turned body: left on its left (now -x), right on its right
    assert stepped[0, -1, 7, 0] < stepped[0, -1, 0, 0] < stepped[0, -1, 8, 0]


def test_footfalls_land_on_the_beats_and_halve_for_long_steps():
    beats = np.arange(0, 300, 15.0)  # 120 bpm
    falls = footfalls(40, 100, beats, 1.0, FPS)
    assert set(falls) <= set(beats) and falls[0] <= 40 and falls[-1] >= 100
    fast = footfalls(40, 100, beats, 2.5, FPS)  # a step a beat long would be 1.25 m
    assert np.median(np.diff(fast)) == 7.5 and 2.5 * 7.5 / FPS <= MAX_STEP_M


def test_planted_feet_stay_planted_while_the_body_travels():
    poses, root = walking_body()
    contact = np.ones((1, 150, 2), bool)  # the generated feet are "in contact" all along: they glide
    beats = np.arange(0, 150, 15.0)
    glide_p, glide_r = foot_lock(poses, root, contact, steps=False)
    step_p, step_r = foot_lock(poses, root, contact, steps=True, fps=FPS, beats=beats)
    glide, walk = skeleton.smpl_to_joints(glide_p, glide_r), skeleton.smpl_to_joints(step_p, step_r)
    travel = slice(40, 110)
    for joints, skates in ((glide, True), (walk, False)):
        down = motion.planted(joints)[:, travel]
        feet = joints[:, :, list(skeleton.FOOT_JOINTS)]
        horiz = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=1), axis=-1)[:, travel] * 100
        skate = horiz[down].mean()
        assert (skate > 1.0) if skates else (skate < 0.3), skate
    ankles = walk[0, :, [7, 8], 1].T - walk[0, :, [7, 8], 1].min()
    steps = sum(motion.count_steps(ankles[:, leg]) for leg in range(2))
    assert steps >= 5  # 2.4 m in 3 s at a step a beat: the feet lift and land
    assert ankles[travel].max() == pytest.approx(LIFT_M, abs=0.03)
    # the pelvis went where it was told, the feet kept up with it
    np.testing.assert_allclose(step_r[..., [0, 2]], root[..., [0, 2]])
    assert abs(walk[0, -1, 7, 0] - root[0, -1, 0]) < 0.3 and abs(walk[0, -1, 8, 0] - root[0, -1, 0]) < 0.3


def test_a_generated_walk_to_a_keyframe_steps(tmp_path):
    """The shipped model told to cross 4 m in 5 s walks there: its planted feet hold, its ankles step."""
    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 12.0, seed=3), song)
    keys = parse_keyframes({"keyframes": [{"time": 0, "positions": [[-2, 0]]}, {"time": 3, "positions": [[-2, 0]]},
                                          {"time": 8, "positions": [[2, 0]]}]}, 1)
    gen = DanceGenerator.from_checkpoint()
    figures = {}
    for steps in (False, True):
        dance = gen.generate(song, dancers=1, seed=0, keyframes=keys, steps=steps)
        seg = slice(4 * FPS, 7 * FPS)
        figures[steps] = motion.dancer_stats(dance.joints[:, seg], motion.root_rotations(dance.smpl_poses[:, seg]),
                                             dance.root_trans[:, seg], FPS)
    assert figures[True]["skate_cm"][0] < 0.5 < figures[False]["skate_cm"][0]
    assert dance.meta["steps"]
    assert figures[True]["steps_per_min"][0] >= 60


def test_no_foot_sinks_below_the_floor():
    """foot_lock(floor=True) solves a leg that would go under the floor up onto it (the other joints
    untouched); a generated dance (the shipped model, defaults) has no foot joint under the floor."""
    poses, root = walking_body(distance=0.0)
    root[..., 1] -= 0.05  # the whole body 5 cm into the floor, no leg in contact
    contact = np.zeros((1, 150, 2), bool)
    sunk = skeleton.smpl_to_joints(poses, root)
    p, r = foot_lock(poses, root, contact, floor=True)
    out = skeleton.smpl_to_joints(p, r)
    feet = list(skeleton.FOOT_JOINTS)
    assert sunk[..., feet, 1].min() < -0.04 and out[..., feet, 1].min() > -1e-3
    upper = [j for j in range(24) if j not in (1, 2, 4, 5, 7, 8, 10, 11)]
    np.testing.assert_allclose(out[..., upper, :], sunk[..., upper, :], atol=1e-5)


def test_a_generated_dance_stands_on_the_floor(tmp_path):
    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("hiphop", 20.0, seed=8), song)
    dance = DanceGenerator.from_checkpoint().generate(song, dancers=4, seed=1)
    assert dance.joints[..., list(skeleton.FOOT_JOINTS), 1].min() > -0.005


def test_no_steps_on_the_command_line_holds_the_feet(tmp_path, capsys):
    from troupe.outputs.choreography import Choreography

    from cli_helpers import run_cli

    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("latin", 10.0, seed=2), song)
    keys = tmp_path / "keys.json"
    keys.write_text('{"keyframes": [{"time": 0, "positions": [[-2, 0]]}, {"time": 2, "positions": [[-2, 0]]},'
                    ' {"time": 7, "positions": [[2, 0]]}]}')
    outs = {}
    for flag in ([], ["--no-steps"]):
        out = tmp_path / f"dance{len(flag)}.npz"
        code, _, err = run_cli(["generate", str(song), "--dancers", "1", "--keyframes", str(keys), "--quiet",
                                "--out", str(out)] + flag, capsys)
        assert code == 0, err
        outs[bool(flag)] = Choreography.load(out)
    walk = slice(3 * FPS, 6 * FPS)
    skate = {k: motion.dancer_stats(d.joints[:, walk], motion.root_rotations(d.smpl_poses[:, walk]),
                                    d.root_trans[:, walk], FPS)["skate_cm"][0] for k, d in outs.items()}
    assert skate[False] < 0.5 < skate[True], skate
