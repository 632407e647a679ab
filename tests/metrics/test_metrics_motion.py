"""troupe.metrics.motion: the motion statistics the issues measure, on hand-made motion."""

import numpy as np

from troupe import skeleton
from troupe.metrics import motion
from troupe.synth import leg_ik

FPS = 30.0


def _standing(n=1, t=90):
    """n dancers standing in the rest pose (lowest foot on y = 0) for t frames."""
    rest = skeleton.rest_joints().astype(np.float64)
    rest[:, 1] += skeleton.REST_PELVIS_HEIGHT
    joints = np.broadcast_to(rest, (n, t, 24, 3)).copy()
    rot = np.broadcast_to(np.eye(3), (n, t, 3, 3)).copy()
    return joints, rot, joints[:, :, 0].copy()


def test_a_still_dancer_is_planted_and_still():
    joints, rot, root = _standing()
    stats = motion.clip_stats(joints, rot, root, FPS)
    assert stats["skate_cm"] == 0 and stats["contact_frac"] > 0.4
    assert stats["steps_per_min"] == 0 and stats["yaw_range_deg"] == 0 and stats["airborne_frac"] == 0
    assert stats["turning_frac"] == 0 and stats["facing_back_frac"] == 0
    assert stats["knee95_deg"] < 12  # the rest pose: SMPL's thigh and shin are not quite in line (10 degrees)
    assert stats["local_speed"] == 0 and stats["centroid_drift_m"] == 0


def test_a_dancer_gliding_on_the_floor_skates():
    joints, rot, root = _standing()
    glide = np.arange(joints.shape[1]) * 0.01  # 1 cm a frame along x
    joints[..., 0] += glide[None, :, None]
    root[..., 0] += glide[None]
    stats = motion.clip_stats(joints, rot, root, FPS)
    assert abs(stats["skate_cm"] - 1.0) < 1e-6
    assert abs(stats["max_1s_speed"] - 0.3) < 1e-6 and stats["centroid_drift_m"] > 0.5


def test_steps_turns_and_flight():
    joints, rot, root = _standing(t=120)
    lift = np.zeros(120)
    for start in (10, 40, 70):  # three lifts of the left foot by 10 cm
        lift[start:start + 10] = 0.1 * np.sin(np.linspace(0, np.pi, 10))
    for j in (skeleton.JOINT_INDEX["l_ankle"], skeleton.JOINT_INDEX["l_foot"]):
        joints[0, :, j, 1] += lift
    rot[0] = leg_ik.rot_y(np.linspace(0, 2 * np.pi, 120))  # a whole turn over the clip
    stats = motion.dancer_stats(joints, rot, root, FPS)
    assert stats["steps_per_min"][0] == 3 / (120 / FPS) * 60
    assert abs(stats["yaw_range_deg"][0] - 360) < 1e-6
    assert stats["turning_frac"][0] == 1  # 90 degrees/s throughout
    assert abs(stats["facing_back_frac"][0] - 90 / 360) < 2 / 120  # headings 135-225 degrees: a quarter of the turn
    rot[0, 60:] = leg_ik.rot_y(np.full(60, np.pi))  # half turned, then held facing back
    rot[0, :60] = leg_ik.rot_y(np.linspace(0, np.pi, 60))
    held = motion.dancer_stats(joints, rot, root, FPS)
    assert abs(held["turning_frac"][0] - 60 / 120) < 1e-9  # the turn's 60 frames, not the held ones
    assert abs(held["facing_back_frac"][0] - (60 + 15) / 120) < 2 / 120
    assert stats["airborne_frac"][0] == 0  # one foot stays down
    joints[0, 100:110] += [0.0, 0.2, 0.0]  # a jump: everything 20 cm up for 10 frames
    stats = motion.dancer_stats(joints, rot, root, FPS)
    assert abs(stats["airborne_frac"][0] - 10 / 120) < 1e-9 and abs(stats["float_frac"][0] - 10 / 120) < 1e-9
    assert stats["longest_flight_s"][0] == 10 / FPS
    assert list(motion.longest_run(np.array([[0, 1, 1, 0, 1, 1, 1], [0, 0, 0, 0, 0, 0, 0]], bool))) == [3, 0]


def test_knee_flexion_of_a_right_angle():
    joints, rot, root = _standing(t=4)
    knee, ankle = skeleton.JOINT_INDEX["l_knee"], skeleton.JOINT_INDEX["l_ankle"]
    hip = skeleton.JOINT_INDEX["l_hip"]
    joints[0, :, knee] = joints[0, :, hip] - [0, 0.4, 0]
    joints[0, :, ankle] = joints[0, :, knee] - [0, 0, 0.4]
    assert np.allclose(motion.knee_flexion(joints)[0, :4], 90.0)
