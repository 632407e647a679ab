import numpy as np
import pytest
import torch

from troupe import skeleton


def test_tree_is_topologically_ordered():
    assert len(skeleton.PARENTS) == len(skeleton.JOINT_NAMES) == skeleton.NUM_JOINTS == 24
    assert skeleton.PARENTS[0] == -1
    assert all(0 <= p < j for j, p in enumerate(skeleton.PARENTS) if j > 0)
    assert [skeleton.JOINT_NAMES[j] for j in skeleton.FOOT_JOINTS] == ["l_ankle", "r_ankle", "l_foot", "r_foot"]


def test_rest_pose_height_is_about_158cm():
    joints = skeleton.rest_joints()
    height = joints[:, 1].max() - joints[:, 1].min()
    assert 1.55 < height < 1.60
    assert skeleton.REST_PELVIS_HEIGHT == pytest.approx(-joints[:, 1].min())


def test_fk_of_rest_pose_matches_offsets_and_translation():
    trans = torch.tensor([[1.0, 0.9, -2.0]])
    joints = skeleton.forward_kinematics(torch.zeros(1, 24, 3), trans)
    np.testing.assert_allclose(joints[0].numpy(), skeleton.rest_joints() + trans.numpy(), atol=1e-6)


def test_fk_of_known_pose_left_elbow_bent_90_degrees():
    # Rotating the left elbow by -90 degrees about y swings the forearm (+x in the T-pose) to +z.
    aa = torch.zeros(24, 3)
    aa[skeleton.JOINT_INDEX["l_elbow"], 1] = -np.pi / 2
    joints = skeleton.forward_kinematics(aa, torch.zeros(3))
    rest = torch.as_tensor(skeleton.rest_joints())
    e, w = skeleton.JOINT_INDEX["l_elbow"], skeleton.JOINT_INDEX["l_wrist"]
    off = torch.as_tensor(skeleton.REST_OFFSETS[w])
    expected = rest[e] + torch.tensor([-off[2], off[1], off[0]])  # Ry(-90): (x, y, z) -> (-z, y, x)
    torch.testing.assert_close(joints[w], expected, atol=1e-6, rtol=0)
    # joints above the elbow do not move
    torch.testing.assert_close(joints[:e + 1], rest[:e + 1], atol=1e-6, rtol=0)


def test_fk_root_rotation_turns_the_whole_body():
    aa = torch.zeros(24, 3)
    aa[0, 1] = np.pi  # turn 180 degrees about y
    joints = skeleton.forward_kinematics(aa, torch.zeros(3))
    rest = torch.as_tensor(skeleton.rest_joints())
    torch.testing.assert_close(joints[:, [0, 2]], -rest[:, [0, 2]], atol=1e-6, rtol=0)
    torch.testing.assert_close(joints[:, 1], rest[:, 1], atol=1e-6, rtol=0)


def test_fk_batched_shapes_and_matrix_input_agree():
    g = torch.Generator().manual_seed(0)
    aa = torch.randn(2, 5, 24, 3, generator=g) * 0.5
    trans = torch.randn(2, 5, 3, generator=g)
    a = skeleton.forward_kinematics(aa, trans)
    b = skeleton.forward_kinematics(skeleton.axis_angle_to_matrix(aa), trans)
    assert a.shape == (2, 5, 24, 3)
    torch.testing.assert_close(a, b)
    # bone lengths are preserved by any pose
    lengths = (a[..., 1:, :] - a[..., list(skeleton.PARENTS[1:]), :]).norm(dim=-1)
    rest_len = np.linalg.norm(skeleton.REST_OFFSETS[1:], axis=-1)
    np.testing.assert_allclose(lengths.numpy(), np.broadcast_to(rest_len, lengths.shape), atol=1e-5)


def test_fk_does_not_modify_inputs():
    aa = torch.randn(3, 24, 3)
    trans = torch.randn(3, 3)
    before = aa.clone(), trans.clone()
    skeleton.forward_kinematics(aa, trans)
    assert torch.equal(aa, before[0]) and torch.equal(trans, before[1])


def test_fk_rejects_wrong_shapes():
    with pytest.raises(ValueError):
        skeleton.forward_kinematics(torch.zeros(23, 3), torch.zeros(3))


def test_rotation_round_trips_within_1e5():
    g = torch.Generator().manual_seed(1)
    aa = torch.randn(1000, 3, generator=g, dtype=torch.float64)
    aa = aa / aa.norm(dim=-1, keepdim=True) * torch.rand(1000, 1, generator=g, dtype=torch.float64) * 3.0
    mat = skeleton.axis_angle_to_matrix(aa)
    torch.testing.assert_close(skeleton.matrix_to_axis_angle(mat), aa, atol=1e-5, rtol=0)
    d6 = skeleton.matrix_to_6d(mat)
    assert d6.shape == (1000, 6)
    torch.testing.assert_close(skeleton.sixd_to_matrix(d6), mat, atol=1e-5, rtol=0)
    torch.testing.assert_close(skeleton.sixd_to_axis_angle(skeleton.axis_angle_to_6d(aa)), aa, atol=1e-5, rtol=0)


def test_sixd_to_matrix_gives_rotations_for_any_input():
    mats = skeleton.sixd_to_matrix(torch.randn(500, 6, dtype=torch.float64))
    eye = torch.eye(3, dtype=torch.float64).expand(500, 3, 3)
    torch.testing.assert_close(mats @ mats.transpose(-1, -2), eye, atol=1e-10, rtol=0)
    torch.testing.assert_close(torch.linalg.det(mats), torch.ones(500, dtype=torch.float64), atol=1e-10, rtol=0)


def test_mirror_map_is_an_involution_swapping_sides():
    m = skeleton.MIRROR
    assert all(m[m[i]] == i for i in range(24))
    assert skeleton.JOINT_NAMES[m[skeleton.JOINT_INDEX["l_wrist"]]] == "r_wrist"
    assert m[0] == 0 and m[15] == 15


def test_smpl_to_joints_numpy():
    out = skeleton.smpl_to_joints(np.zeros((2, 4, 72)), np.zeros((2, 4, 3)))
    assert out.shape == (2, 4, 24, 3) and out.dtype == np.float32
