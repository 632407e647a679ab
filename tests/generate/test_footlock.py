"""Foot locking (two-bone IK on the SMPL legs) and the foot-skate metric."""

import numpy as np
import pytest

from troupe import metrics as M
from troupe import skeleton
from troupe.generate.footlock import (HOLD_LEASH_M, RELEASE_LIFT_M, detect_contacts, foot_lock, lifted,
                                      lock_targets, with_touchdown)
from troupe.generate.generator import DanceGenerator
from troupe.synth import music_synth

from cli_helpers import run_cli

LEFT_LEG, RIGHT_LEG = [1, 4, 7, 10], [2, 5, 8, 11]


def sliding_body(n=2, t=60, slide=0.6, height=0.9, seed=0):
    rng = np.random.default_rng(seed)
    poses = rng.normal(0, 0.05, (n, t, 72)).astype(np.float32)
    poses[..., 4 * 3] += 0.3  # knees a little bent
    poses[..., 5 * 3] += 0.3
    root = np.zeros((n, t, 3), np.float32)
    root[..., 1] = height
    root[..., 0] = np.linspace(0, slide, t)
    return poses, root


def test_locked_ankle_stays_put_and_nothing_else_changes():
    poses, root = sliding_body()
    contact = np.zeros((2, 60, 2), bool)
    contact[:, 10:40, 0] = True
    before = skeleton.smpl_to_joints(poses, root)
    new_poses, new_root = foot_lock(poses, root, contact, leash=None)
    after = skeleton.smpl_to_joints(new_poses, new_root)
    assert np.ptp(after[:, 10:40, 7], axis=1).max() < 1e-4  # held (it slid 0.35 m before)
    assert np.ptp(before[:, 10:40, 7], axis=1).max() > 0.3
    drop = (new_root - root)[:, :, None]
    others = [j for j in range(24) if j not in LEFT_LEG]
    np.testing.assert_allclose(after[:, :, others], before[:, :, others] + drop, atol=1e-5)
    for a, b in ((1, 4), (4, 7), (7, 10)):  # bone lengths kept
        np.testing.assert_allclose(np.linalg.norm(after[..., a, :] - after[..., b, :], axis=-1),
                                   np.linalg.norm(before[..., a, :] - before[..., b, :], axis=-1), atol=1e-5)
    np.testing.assert_allclose(after[..., 10, :] - after[..., 7, :], before[..., 10, :] - before[..., 7, :],
                               atol=1e-5)  # the foot keeps its world orientation
    untouched = np.r_[0:10 - 5, 40 + 5:60]  # outside the lock and its blend, the pose is bit for bit the same
    np.testing.assert_array_equal(new_poses[:, untouched], poses[:, untouched])


def test_a_held_foot_stays_on_its_leash():
    """The body carries a still pose 45 cm during a 30-frame contact: the held ankle never strays
    more than the leash from its own path, so on release it has at most that to make up."""
    t = 90
    poses = np.zeros((1, t, 72), np.float32)
    poses[..., 4 * 3] = poses[..., 5 * 3] = 0.3  # knees a little bent
    root = np.zeros((1, t, 3), np.float32)
    root[..., 1] = 0.9
    root[..., 0] = np.linspace(0, 1.35, t)  # 0.455 m/s
    contact = np.zeros((1, t, 2), bool)
    contact[:, 30:60, 0] = True
    before = skeleton.smpl_to_joints(poses, root)[0, :, 7]

    def locked(leash):
        p, r = foot_lock(poses, root, contact, leash=leash)
        return skeleton.smpl_to_joints(p, r)[0, :, 7]

    def top_speed(ankle):
        return np.linalg.norm(np.diff(ankle, axis=0), axis=-1).max() * 30

    free, held = locked(None), locked(HOLD_LEASH_M)
    assert np.linalg.norm((free - before)[:, [0, 2]], axis=-1).max() > 0.2  # a plain hold is 22 cm off at the ends
    assert np.linalg.norm((held - before)[:, [0, 2]], axis=-1).max() < HOLD_LEASH_M + 1e-3
    assert np.ptp(held[30:60, 0]) < np.ptp(before[30:60, 0]) - 2 * HOLD_LEASH_M + 1e-3  # still held as far as it goes
    assert top_speed(free) > 2.3 and top_speed(held) < 1.0


def test_the_joints_foot_lock_returns_are_the_forward_kinematics_of_its_result():
    """with_joints saves three forward-kinematics passes; its joints must be those of the new poses."""
    poses, root = sliding_body(n=3, t=50)
    root[1, :, 1] += 0.2 * np.sin(np.linspace(0, np.pi, 50))  # out of reach: the pelvis drops too
    contact = np.zeros((3, 50, 2), bool)
    contact[:, 5:30, 0] = True
    contact[1:, 20:45, 1] = True
    new_poses, new_root, joints = foot_lock(poses, root, contact, with_joints=True)
    again_poses, again_root = foot_lock(poses, root, contact)
    np.testing.assert_array_equal(new_poses, again_poses)
    np.testing.assert_array_equal(new_root, again_root)
    np.testing.assert_allclose(joints, skeleton.smpl_to_joints(new_poses, new_root), atol=2e-5)
    free_poses, free_root, free_joints = foot_lock(poses, root, np.zeros_like(contact), with_joints=True)
    np.testing.assert_allclose(free_joints, skeleton.smpl_to_joints(poses, root), atol=1e-6)


def test_contacts_found_from_the_joints_need_no_second_forward_kinematics():
    """foot_lock(contact=f) gives f the input's joints from its own forward kinematics pass (what
    troupe.generate.generator uses): the same result, bit for bit, as the contacts computed beforehand."""
    poses, root = sliding_body(n=2, t=40)
    predicted = np.zeros((2, 40, 4), np.float32)
    predicted[:, 5:25] = 1.0
    seen = []

    def contacts_of(joints):
        seen.append(joints.copy())
        return detect_contacts(predicted, joints, 30)

    given = foot_lock(poses, root, detect_contacts(predicted, skeleton.smpl_to_joints(poses, root), 30),
                      with_joints=True)
    found = foot_lock(poses, root, contacts_of, with_joints=True)
    np.testing.assert_array_equal(seen[0], skeleton.smpl_to_joints(poses, root))
    for a, b in zip(given, found):
        np.testing.assert_array_equal(a, b)


def test_blend_weights_ease_in_and_out():
    contact = np.zeros((1, 40), bool)
    contact[0, 15:25] = True
    ankles = np.zeros((1, 40, 3))
    ankles[0, :, 0] = np.arange(40) * 0.01
    targets, weight = lock_targets(ankles, contact, blend=4)
    assert (weight[0, 15:25] == 1).all() and (weight[0, :10] == 0).all() and (weight[0, 30:] == 0).all()
    ramp = weight[0, 10:16]
    assert (np.diff(ramp) > 0).all()  # rises smoothly into the contact
    np.testing.assert_allclose(targets[0, 15:25, 0], ankles[0, 15:25, 0].mean(), atol=1e-6)


def test_a_foot_out_of_reach_lowers_the_pelvis():
    poses, root = sliding_body(n=1, t=40, slide=0.0)
    root[0, :, 1] += 0.25 * np.sin(np.linspace(0, np.pi, 40))  # the body bobs up 25 cm while the feet are down
    contact = np.ones((1, 40, 2), bool)
    before = skeleton.smpl_to_joints(poses, root)
    held = before[0, :, 7].mean(0)  # where the left ankle is held: its mean over the contact
    new_poses, new_root = foot_lock(poses, root, contact, leash=None)  # (the noisy pose jitters 10 cm)
    after = skeleton.smpl_to_joints(new_poses, new_root)
    assert (new_root[0, 20, 1] < root[0, 20, 1] - 0.05) and np.allclose(new_root[0, :2], root[0, :2], atol=1e-3)
    assert np.linalg.norm(after[0, :, 7] - held, axis=-1).max() < 0.02


def test_foot_skate_metric():
    rest = skeleton.rest_joints() + [0, skeleton.REST_PELVIS_HEIGHT, 0]
    still = np.repeat(rest[None, None], 30, axis=1)
    assert M.foot_skate(still, 30)[0] == pytest.approx(0.0)
    sliding = still + np.arange(30)[None, :, None, None] * np.array([0.01, 0, 0])  # 1 cm per frame
    assert M.foot_skate(sliding, 30)[0] == pytest.approx(1.0)
    flying = still + [0, 1.0, 0]
    assert np.isnan(M.foot_skate(flying, 30)[0])


def test_contacts_come_from_the_model_or_from_the_motion():
    rest = skeleton.rest_joints() + [0, skeleton.REST_PELVIS_HEIGHT, 0]  # standing on the floor
    joints = np.repeat(rest[None, None], 20, axis=1).astype(np.float32)
    none = np.zeros((1, 20, 4))
    assert detect_contacts(none, joints, 30).all()  # standing still on the floor: in contact
    air = joints + [0, 1.0, 0]
    assert not detect_contacts(none, air, 30).any()
    said = none.copy()
    said[..., 0] = 0.9  # the model says the left ankle is down
    assert detect_contacts(said, air, 30)[..., 0].all() and not detect_contacts(said, air, 30)[..., 1].any()


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 8.0, seed=3), path)
    return path


def test_generation_locks_feet_by_default_and_no_foot_lock_turns_it_off(song, tmp_path, capsys):
    gen = DanceGenerator.from_checkpoint()
    on = gen.generate(song, dancers=4, seed=1)
    off = gen.generate(song, dancers=4, seed=1, foot_lock=False)
    skate_on, skate_off = np.nanmean(M.foot_skate(on.joints, 30)), np.nanmean(M.foot_skate(off.joints, 30))
    assert skate_on < 0.92 * skate_off  # shipped model, this track, seeds 1-5: 0.45-0.50 (the models of the old data: 0.79-0.90)
    assert M.tif(on.joints) == 0
    np.testing.assert_allclose(on.joints[..., 12:, :] - on.root_trans[..., None, :],
                               off.joints[..., 12:, :] - off.root_trans[..., None, :], atol=1e-5)  # upper body kept
    for flag, name in (([], "on"), (["--no-foot-lock"], "off")):
        code, _, err = run_cli(["generate", str(song), "--dancers", "4", "--seed", "1", "--quiet",
                                "--out", str(tmp_path / f"{name}.npz"), *flag], capsys)
        assert code == 0, err
    from troupe.outputs.choreography import Choreography

    np.testing.assert_allclose(Choreography.load(tmp_path / "off.npz").joints, off.joints, atol=1e-6)
    np.testing.assert_allclose(Choreography.load(tmp_path / "on.npz").joints, on.joints, atol=1e-6)


def test_ground_stands_the_feet_in_contact_on_the_floor_and_keeps_a_flight_arc():
    from troupe.generate.footlock import ground

    poses, root = sliding_body(n=1, t=40, slide=0.0, height=0.8)  # the body 10-15 cm too low: feet under the floor
    joints = skeleton.smpl_to_joints(poses, root)
    contact = np.ones((1, 40, 2), bool)
    contact[0, 15:25] = False  # a flight: no foot in contact
    lift = np.zeros(40, np.float32)
    lift[15:25] = 0.2 * np.sin(np.linspace(0, np.pi, 10))
    root[0, :, 1] += lift
    joints[0, :, :, 1] += lift[:, None]
    out = ground(joints, root, contact, smooth_frames=0.01)
    lowest = (joints[..., list(skeleton.FOOT_JOINTS), 1] + (out - root)[..., 1:2]).min(-1)[0]
    assert np.abs(lowest[contact[0].any(-1)]).max() < 1e-5  # planted feet exactly on the floor
    assert (lowest[17:23] > 0.05).all()  # the flight keeps its arc above it
    assert np.allclose(out[..., [0, 2]], root[..., [0, 2]])  # only the height changes


def test_generation_grounds_by_default_and_no_ground_turns_it_off(song, tmp_path, capsys):
    gen = DanceGenerator.from_checkpoint()
    on = gen.generate(song, dancers=4, seed=1)
    off = gen.generate(song, dancers=4, seed=1, ground=False)
    sunk = [(d.joints[..., list(skeleton.FOOT_JOINTS), 1].min(-1) < -0.02).mean() for d in (on, off)]
    assert sunk[0] <= 0.01 and sunk[0] < sunk[1], sunk  # measured on this track, seeds 1-3: 0 % against 5.3-7.3 %
    assert on.meta["ground"] and not off.meta["ground"]
    code, _, err = run_cli(["generate", str(song), "--dancers", "4", "--seed", "1", "--quiet", "--no-ground",
                            "--out", str(tmp_path / "off.npz")], capsys)
    assert code == 0, err
    from troupe.outputs.choreography import Choreography

    np.testing.assert_allclose(Choreography.load(tmp_path / "off.npz").joints, off.joints, atol=1e-6)


def test_a_lifted_foot_is_released_whatever_the_contacts_say():
    """The contact test passes a foot that rises slowly (under 10 cm, slower than 0.4 m/s): held, its
    6 cm lift is flattened to the contact's mean; with ``release`` the lift is kept and the frames
    with the foot down are still held."""
    t = 60
    poses = np.zeros((1, t, 72), np.float32)
    poses[..., 4 * 3] = poses[..., 5 * 3] = 0.3  # knees a little bent
    lift = np.zeros(t)
    lift[20:50] = np.sin(np.linspace(0, np.pi, 30))  # left hip and knee flex and unflex over 1 s
    poses[0, :, 1 * 3] = -0.3 * lift
    poses[0, :, 4 * 3] += 0.6 * lift
    root = np.zeros((1, t, 3), np.float32)
    root[..., 1] = 0.9
    root[0, :, 0] = np.linspace(0, 0.1, t)  # and the body creeps 10 cm forwards
    before = skeleton.smpl_to_joints(poses, root)[0, :, 7]
    height = before[:, 1] - before[:, 1].min()
    assert 0.05 < height.max() < 0.1 and (np.linalg.norm(np.diff(before, axis=0), axis=-1) * 30 < 0.4).all()  # slow
    contact = np.zeros((1, t, 2), bool)
    contact[:, :, 0] = True  # what the contact test says
    held = skeleton.smpl_to_joints(*foot_lock(poses, root, contact, leash=None))[0, :, 7]
    freed = skeleton.smpl_to_joints(*foot_lock(poses, root, contact, leash=None, release=RELEASE_LIFT_M))[0, :, 7]
    assert np.ptp(held[:, 1]) < 0.01  # flattened
    assert freed[:, 1].max() - freed[:, 1].min() > 0.05  # the lift is kept
    down = np.flatnonzero(height <= RELEASE_LIFT_M)
    first = down[down < 20]  # the stretch before the lift is still held in place
    assert np.ptp(freed[first[:-5], 0]) < 1e-3 < np.ptp(before[first[:-5], 0])


def test_lifted_measures_each_ankle_from_its_own_floor():
    h = np.full((2, 50, 2), 0.08)
    h[0, 10:20, 0] += 0.05
    h[1] += 1.0  # another dancer, higher up: its floor is its own
    h[1, 30:35, 1] += 0.02
    out = lifted(h, 0.03)
    assert out[0, 10:20, 0].all() and out.sum() == 10


def test_a_lift_keeps_its_shape_through_the_blend():
    """Next to a contact the held point is blended in horizontally, but vertically the ankle keeps its
    own lift, moved by the correction the contact needed at its edge: a foot that rises 1 cm a frame
    after a contact held 2 cm lower rises 1 cm a frame in the targets."""
    t = 30
    ankles = np.zeros((1, t, 3))
    ankles[0, :, 0] = np.arange(t) * 0.01  # drifting forwards
    ankles[0, :10, 1] = 0.10 + np.linspace(0.0, 0.02, 10)  # creeping up 2 cm in the contact
    ankles[0, 10:, 1] = 0.12 + 0.01 * np.arange(1, t - 9)  # then lifting off
    contact = np.zeros((1, t), bool)
    contact[0, :10] = True
    targets, weight = lock_targets(ankles, contact, blend=4)
    held = ankles[0, :10].mean(0)
    after = np.arange(10, 14)  # the blend frames
    assert (weight[0, after] > 0).all() and (weight[0, 15:] == 0).all()
    np.testing.assert_allclose(targets[0, after, 0], held[0], atol=1e-6)  # horizontally the held point
    np.testing.assert_allclose(targets[0, after, 1], ankles[0, after, 1] + held[1] - ankles[0, 9, 1], atol=1e-6)
    assert (np.diff(targets[0, 9:14, 1]) > 0.009).all()  # rising all the way, not pulled down to the contact


def test_a_planted_toe_is_held_exactly_on_the_floor():
    """The match engine's lock (toe_contact, no leash, exact): a planted toe stays to a micrometre where it
    was put down, on the floor, while the body slides 6 cm under it and the heel lifts; the file's joints are
    the forward kinematics of its float32 poses and root."""
    t = 40
    poses = np.zeros((1, t, 72), np.float32)
    poses[..., 4 * 3] = poses[..., 5 * 3] = 0.3  # knees a little bent
    poses[..., 7 * 3] = np.linspace(0.0, -0.5, t)  # the left ankle points the foot down: the heel lifts
    root = np.zeros((1, t, 3), np.float32)
    root[..., 0] = np.linspace(0, 0.06, t)
    root[..., 1] = 0.88
    contact = np.zeros((1, t, 2), bool)
    contact[:, 5:35, 0] = True
    toe_contact = contact.copy()
    new_poses, new_root, joints = foot_lock(poses, root, contact, toe_contact=toe_contact, leash=None, exact=True,
                                            floor=True, with_joints=True)
    toe = joints[0, 5:35, 10]
    assert np.ptp(toe[:, [0, 2]], axis=0).max() < 1e-6
    assert np.abs(toe[:, 1]).max() < 1e-6
    before = skeleton.smpl_to_joints(poses, root)
    assert np.ptp(before[0, 5:35, 10, 0]) > 0.04  # it slid with the body before
    np.testing.assert_array_equal(joints, skeleton.smpl_to_joints(new_poses, new_root))
    assert new_poses.dtype == np.float32 and new_root.dtype == np.float32


def test_touchdown_frames_are_held_too():
    held = np.zeros((1, 10, 2), bool)
    held[0, 4:6, 0] = True
    out = with_touchdown(held)
    assert np.flatnonzero(out[0, :, 0]).tolist() == [3, 4, 5, 6] and not out[0, :, 1].any()
