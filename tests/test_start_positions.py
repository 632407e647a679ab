"""The default start of a crowd: staggered rows at the data's spacing, no single files trailing out."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import cKDTree

from troupe.start_positions import (
    CROWD_DANCERS,
    FORMATION_SPACING,
    crowd_rows,
    default_start,
    formation,
    sample_start_positions,
)

#: A mixture like the shipped model's: a wide, thin line component beside compact ones.
MIXTURE = {"weights": [0.3, 0.35, 0.35], "means": [[0.0, 0.0], [1.5, 1.0], [-1.5, -1.0]],
           "covariances": [[[5.8, 0.0], [0.0, 0.001]], [[0.2, 0.0], [0.0, 0.2]], [[0.2, 0.0], [0.0, 0.2]]],
           "median_dancers": 5.0}


def _nn(pos: np.ndarray) -> np.ndarray:
    return cKDTree(pos).query(pos, 2)[0][:, 1]


@pytest.mark.parametrize("n, width, depth", [(100, 17.25, 10.4), (300, 27.75, 19.5), (1000, 51.75, 36.4)])
def test_a_crowd_starts_in_rows_at_the_data_spacing(n, width, depth):
    """Every neighbour 1.5 m away (the training data's median), a block about 4:3 in metres, centred."""
    pos = default_start(n, MIXTURE, seed=3)
    assert pos.shape == (n, 2) and np.allclose(pos.mean(0), 0, atol=1e-3)
    nn = _nn(pos)
    assert nn.min() == pytest.approx(FORMATION_SPACING, abs=1e-4) and nn.max() == pytest.approx(FORMATION_SPACING, abs=1e-4)
    assert np.ptp(pos, 0) == pytest.approx([width, depth], abs=0.05)
    assert 1.2 < width / depth < 1.8
    # each row stands in the gaps of the one in front: no dancer straight behind its nearest front neighbour
    rows = np.unique(pos[:, 1].round(3))
    assert len(rows) == round(depth / (FORMATION_SPACING * math.sqrt(3) / 2)) + 1
    for front, back in zip(rows[::-1], rows[-2::-1]):
        xf, xb = pos[np.isclose(pos[:, 1], front, atol=1e-3), 0], pos[np.isclose(pos[:, 1], back, atol=1e-3), 0]
        assert np.abs(xb[:, None] - xf[None]).min() == pytest.approx(FORMATION_SPACING / 2, abs=1e-3)


@pytest.fixture(scope="module")
def shipped_mixture() -> dict:
    from troupe.train.checkpoint import load_checkpoint, shipped_checkpoint

    return load_checkpoint(shipped_checkpoint())[2]["troupe"]["start_mixture"]


@pytest.mark.parametrize("n", [100, 300, 1000])
def test_the_widened_mixture_trails_single_files_the_rows_do_not(n, shipped_mixture):
    """What the crowd default replaces: the shipped model's mixture widened by sqrt(n / 5) stretches its
    line component (weight 0.31, 2.4 m by 3 cm) into a file of dancers reaching far beyond the block (300
    dancers: 87 m wide); the rows keep every dancer within the block."""
    old = sample_start_positions(shipped_mixture, n, seed=0)
    new = default_start(n, shipped_mixture, seed=0)
    assert np.ptp(old[:, 0]) > 1.5 * np.ptp(new[:, 0])
    for pos in (old, new):
        assert _nn(pos).min() >= 1.0 - 1e-6  # the spacing collisions were measured at stays
    far = old[np.argsort(-np.abs(old[:, 0]))[:max(5, n // 20)]]  # the 5 % farthest out to the sides
    assert np.abs(far[:, 0]).min() > np.abs(new[:, 0]).max()  # all beyond where the rows reach
    assert (np.abs(far[:, 1] - np.median(far[:, 1])) < 1.0).mean() > 0.5  # most of them in one file, 2 m thick


def test_small_groups_keep_the_training_mixture():
    for n in (1, 5, CROWD_DANCERS):
        assert np.array_equal(default_start(n, MIXTURE, seed=2), sample_start_positions(MIXTURE, n, seed=2))
    assert np.array_equal(default_start(6, None), formation("grid", 6))  # a checkpoint without a mixture
    assert np.array_equal(default_start(CROWD_DANCERS + 1, MIXTURE), formation("rows", CROWD_DANCERS + 1))


@pytest.mark.parametrize("n", [1, 2, 3, 7, 11, 13, 50, 333, 10000])
def test_rows_of_any_count_keep_their_spacing(n):
    pos = crowd_rows(n)
    assert pos.shape == (n, 2)
    if n > 1:
        assert _nn(pos).min() == pytest.approx(FORMATION_SPACING, abs=1e-4)
    assert np.array_equal(formation("rows", n, spacing=2.0), formation("rows", n, spacing=2.0))
