import torch

from troupe import skeleton
from troupe.motion import BLOCKS, MotionLayout, Normalizer


def _random_motion(n=2, t=12, seed=0):
    g = torch.Generator().manual_seed(seed)
    poses = torch.randn(n, t, 72, generator=g) * 0.3
    trans = torch.randn(n, t, 3, generator=g) * 0.1 + torch.tensor([0.0, 0.95, 0.0])
    return poses, trans


def test_layout_size_and_slices_cover_the_vector():
    layout = MotionLayout()
    assert layout.dim == sum(size for _, size in BLOCKS) == 3 + 144 + 72 + 72 + 4
    covered = sorted(i for sl in layout.slices.values() for i in range(sl.start, sl.stop))
    assert covered == list(range(layout.dim))


def test_pack_unpack_round_trip():
    layout = MotionLayout()
    poses, trans = _random_motion()
    frames = layout.pack(poses, trans)
    assert frames.shape == (2, 12, layout.dim)
    aa, tr = layout.to_smpl(frames)
    torch.testing.assert_close(tr, trans)
    # axis-angle is not unique; compare through the rotation matrices and FK
    torch.testing.assert_close(skeleton.axis_angle_to_matrix(aa.reshape(2, 12, 24, 3)),
                               skeleton.axis_angle_to_matrix(poses.reshape(2, 12, 24, 3)), atol=1e-5, rtol=0)
    joints = skeleton.forward_kinematics(poses.reshape(2, 12, 24, 3), trans)
    torch.testing.assert_close(layout.to_joints(frames), joints, atol=1e-5, rtol=0)


def test_derived_blocks_are_consistent():
    layout = MotionLayout(fps=30)
    poses, trans = _random_motion(t=20)
    parts = layout.split(layout.pack(poses, trans))
    joints = skeleton.forward_kinematics(poses.reshape(2, 20, 24, 3), trans)
    pos = parts["positions"]
    # positions are joints relative to the pelvis' floor point: the pelvis sits at (0, h, 0)
    torch.testing.assert_close(pos[..., 0, [0, 2]], torch.zeros(2, 20, 2), atol=1e-6, rtol=0)
    torch.testing.assert_close(pos[..., 0, 1], trans[..., 1], atol=1e-6, rtol=0)
    torch.testing.assert_close(pos[..., 5, 1], joints[..., 5, 1], atol=1e-6, rtol=0)
    vel = parts["velocities"]
    torch.testing.assert_close(vel[:, 5], (pos[:, 5] - pos[:, 4]) * 30, atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(vel[:, 0], vel[:, 1])


def test_foot_contacts_standing_still_and_jumping():
    layout = MotionLayout()
    t = 10
    poses = torch.zeros(1, t, 72)
    standing = torch.tensor([0.0, skeleton.REST_PELVIS_HEIGHT, 0.0]).expand(1, t, 3)
    contacts = layout.split(layout.pack(poses, standing))["contacts"]
    assert contacts.shape == (1, t, 4) and bool((contacts == 1).all())
    flying = standing + torch.tensor([0.0, 0.5, 0.0])
    assert bool((layout.split(layout.pack(poses, flying))["contacts"] == 0).all())
    # sliding fast along the floor is not contact either
    sliding = standing + torch.linspace(0, 1, t)[None, :, None] * torch.tensor([3.0, 0.0, 0.0])
    assert bool((layout.split(layout.pack(poses, sliding))["contacts"] == 0).all())


def test_split_rejects_wrong_size():
    import pytest

    with pytest.raises(ValueError):
        MotionLayout().split(torch.zeros(3, 100))


def test_normalizer_fit_round_trip_and_state_dict():
    x = torch.randn(4, 50, 7) * torch.tensor([1, 2, 3, 4, 5, 6, 0.0]) + 3.0
    norm = Normalizer(7).fit(x)
    z = norm.normalize(x)
    torch.testing.assert_close(z[..., :6].reshape(-1, 6).mean(0), torch.zeros(6), atol=1e-4, rtol=0)
    torch.testing.assert_close(z[..., :6].reshape(-1, 6).std(0, unbiased=False), torch.ones(6), atol=1e-4, rtol=0)
    assert abs(float(norm.std[6]) - norm.min_std) < 1e-7  # constant dimension is floored, not divided by zero
    torch.testing.assert_close(norm.denormalize(z), x, atol=1e-5, rtol=0)
    other = Normalizer(7)
    other.load_state_dict(norm.state_dict())
    torch.testing.assert_close(other.normalize(x), z)


def test_normalizer_mask_ignores_padding():
    x = torch.cat((torch.randn(1, 20, 3), torch.full((1, 20, 3), 1e6)))
    mask = torch.tensor([[True] * 20, [False] * 20])
    norm = Normalizer(3).fit(x, mask)
    assert float(norm.mean.abs().max()) < 2.0
