import torch

from troupe.config import preset
from troupe.model.global_motion import GlobalMotionPredictor, integrate, training_neighbours


def test_integrate_constant_velocity():
    v = torch.tensor([1.5, -0.5]).expand(2, 31, 2)
    path = integrate(torch.tensor([[1.0, 2.0], [0.0, 0.0]]), v, fps=30)
    assert path.shape == (2, 31, 2)
    torch.testing.assert_close(path[0, -1], torch.tensor([1.0 + 1.5, 2.0 - 0.5]))
    torch.testing.assert_close(path[:, 0], torch.tensor([[1.0, 2.0], [0.0, 0.0]]))


def test_training_neighbours_follow_a_generation_order():
    b, m, t, k = 3, 5, 8, 2
    g = torch.Generator().manual_seed(0)
    root = torch.randn(b, m, t, 2, generator=g) * 3
    mask = torch.tensor([[True] * 5, [True] * 3 + [False] * 2, [True] + [False] * 4])
    rel, ok = training_neighbours(root, mask, k, torch.Generator().manual_seed(1))
    assert rel.shape == (b, m, k, t, 2) and ok.shape == (b, m, k)
    # in each window the first dancer of the drawn order sees nobody; counts grow along the order
    for i in range(b):
        n_real = int(mask[i].sum())
        counts = sorted(int(ok[i, j].sum()) for j in range(m) if mask[i, j])
        assert counts == [min(r, k) for r in range(n_real)]
        assert int(ok[i, ~mask[i]].sum()) == 0  # padded slots get no neighbours
    # the lone dancer of the last window has none, and absent neighbours are zeros
    assert not ok[2].any() and torch.all(rel[2] == 0)
    # a present neighbour's path is relative to the dancer's own start
    i, j = torch.nonzero(ok[0, :, 0])[0, 0], 0
    assert torch.isfinite(rel[0, i, j]).all()
    starts = root[0, :, 0]
    diffs = (root[0, :, :, None] - starts[i]).permute(0, 2, 1, 3)[:, 0]  # candidate relative paths
    assert any(torch.allclose(rel[0, i, j], diffs[c]) for c in range(m))


def test_predictor_shapes():
    cfg = preset("tiny").model
    gmp = GlobalMotionPredictor(cfg)
    local = torch.randn(2, 3, cfg.window, cfg.motion_dim)
    phase = torch.randn(2, 3, cfg.window, cfg.phase_channels, 2)
    nb = torch.randn(2, 3, cfg.neighbours, cfg.window, 2)
    vel, height = gmp(local, phase, nb, torch.ones(2, 3, cfg.neighbours, dtype=torch.bool))
    assert vel.shape == (2, 3, cfg.window, 2) and height.shape == (2, 3, cfg.window)
