"""Group metrics on cases whose answer is known: GMC, GMR, capsule intersections and TIF."""

import itertools

import numpy as np
import pytest

from troupe import metrics as M
from troupe import skeleton
from troupe.metrics import collisions

FPS = 30
REST = skeleton.rest_joints().astype(np.float64) + np.array([0.0, skeleton.REST_PELVIS_HEIGHT, 0.0])


def dancing(frames=90, seed=0, phase=0.0):
    """One dancer (t, 24, 3): the rest pose with limbs swinging at a few frequencies."""
    rng = np.random.default_rng(seed)
    t = np.arange(frames)[:, None, None] / FPS
    amp = rng.uniform(0.02, 0.15, size=(1, 24, 3))
    freq = rng.uniform(0.5, 2.5, size=(1, 24, 3))
    return REST[None] + amp * np.sin(2 * np.pi * freq * t + phase)


def yaw(points, angle):
    c, s = np.cos(angle), np.sin(angle)
    rot = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    return points @ rot.T


# ----------------------------------------------------------------------------- GMC, GMR
def test_identical_dancers_give_the_largest_gmc():
    a, b = dancing(seed=0), dancing(seed=1)
    same = M.gmc(np.stack([a, a]), FPS)
    assert same == pytest.approx(100.0)
    assert M.gmc(np.stack([a, b]), FPS) < same - 20
    # placement and facing do not matter: the features are speeds and acceleration magnitudes
    moved = yaw(a, 1.3) + np.array([2.0, 0.0, -1.0])
    assert M.gmc(np.stack([a, moved]), FPS) == pytest.approx(100.0)
    # a delay of 0.2 s is matched by the warping path (band 2 s), not by a band of one frame
    a = dancing(frames=300)
    delayed = np.stack([a, np.concatenate([np.repeat(a[:1], 6, axis=0), a[:-6]])])
    assert M.gmc(delayed, FPS) > 90.0 > 50.0 > M.gmc(delayed, FPS, window_s=1 / FPS)


def test_gmc_modes_and_single_dancer():
    a, b = dancing(seed=0), dancing(seed=1)
    fa, fb = M.frame_kinetic_features(a, FPS), M.frame_kinetic_features(b, FPS)
    assert M.pair_correlation(fa, fa, FPS, mode="cosine") == pytest.approx(100.0)
    assert M.pair_correlation(fa, fb, FPS, mode="cosine") < 100.0
    assert M.pair_correlation(fa, fb, FPS, mode="raw") == pytest.approx(
        M.pair_correlation(fa, fb, FPS, mode="raw", window_s=2.0))
    # two still dancers are identical; a still one against a moving one is not
    still = np.zeros_like(fa)
    assert M.pair_correlation(still, still, FPS, mode="cosine") == pytest.approx(100.0)
    assert M.pair_correlation(still, fa, FPS, mode="cosine") == pytest.approx(0.0)
    assert np.isnan(M.gmc(a[None], FPS))
    with pytest.raises(ValueError):
        M.pair_correlation(fa, fb, FPS, mode="pearson")


def test_gmr_of_a_set_with_itself_is_zero():
    groups = np.stack([M.group_kinetic_features(np.stack([dancing(seed=s), dancing(seed=s + 50)]), FPS)
                       for s in range(12)])
    assert M.gmr(groups, groups) < 1e-3
    assert M.gmr(groups * 1.5, groups) > 1.0


# ----------------------------------------------------------------------------- capsules, TIF
def test_segment_distance_known_cases():
    p = np.array
    assert collisions.segment_distance(p([0, 0, 0.]), p([1, 0, 0.]), p([0, 1, 0.]), p([1, 1, 0.])) == pytest.approx(1)
    assert collisions.segment_distance(p([0, 0, 0.]), p([1, 0, 0.]), p([.5, -1, 1.]), p([.5, 1, 1.])) == pytest.approx(1)
    assert collisions.segment_distance(p([0, 0, 0.]), p([1, 0, 0.]), p([2, 0, 0.]), p([3, 0, 0.])) == pytest.approx(1)
    assert collisions.segment_distance(p([0, 0, 0.]), p([0, 0, 0.]), p([3, 4, 0.]), p([3, 4, 0.])) == pytest.approx(5)
    assert collisions.segment_distance(p([0, 2, 0.]), p([0, 2, 0.]), p([-1, 0, 0.]), p([1, 0, 0.])) == pytest.approx(2)


def test_segment_distance_matches_dense_sampling():
    rng = np.random.default_rng(4)
    seg = rng.normal(size=(80, 4, 3))
    got = collisions.segment_distance(seg[:, 0], seg[:, 1], seg[:, 2], seg[:, 3])
    s = np.linspace(0, 1, 201)
    a = seg[:, None, 0] + s[None, :, None] * (seg[:, None, 1] - seg[:, None, 0])  # (80, 201, 3)
    b = seg[:, None, 2] + s[None, :, None] * (seg[:, None, 3] - seg[:, None, 2])
    brute = np.linalg.norm(a[:, :, None] - b[:, None, :], axis=-1).min(axis=(1, 2))
    assert np.all(got <= brute + 1e-9) and np.all(brute - got < 0.03)


def walk(start_x, end_x, frames=41, z=0.0, turn=0.0):
    x = np.linspace(start_x, end_x, frames)
    return yaw(REST, turn)[None] + np.stack([x, np.zeros(frames), np.full(frames, z)], axis=1)[:, None, :]


def test_dancers_walking_through_each_other_intersect_and_far_apart_do_not():
    crossing = np.stack([walk(-2.0, 2.0), walk(2.0, -2.0, turn=np.pi)])
    pairs = M.intersecting_pairs(crossing)
    assert M.tif(crossing) > 0 and len(pairs) > 0
    assert np.all(pairs[:, 1:] == [0, 1])
    assert 20 in pairs[:, 0]  # they are at the same place at the middle frame
    far = np.stack([walk(-2.0, 2.0), walk(2.0, -2.0, z=5.0)])
    assert M.tif(far) == 0.0
    assert M.tif(crossing[:1]) == 0.0


def test_broad_phase_finds_every_brute_force_intersection():
    rng = np.random.default_rng(5)
    n, t = 14, 6
    base = rng.uniform(-1.6, 1.6, size=(n, 1, 1, 3)) * np.array([1.0, 0.0, 1.0])
    crowd = yaw(REST, rng.uniform(0, 2 * np.pi))[None, None] + base + rng.normal(0, 0.05, size=(n, t, 24, 3))
    got = {tuple(r) for r in M.intersecting_pairs(crowd).tolist()}
    brute = set()
    for f, (i, j) in itertools.product(range(t), itertools.combinations(range(n), 2)):
        a, b = crowd[i, f], crowd[j, f]
        d = collisions.segment_distance(a[collisions._PARENT, None], a[collisions._CHILD, None],
                                        b[None, collisions._PARENT], b[None, collisions._CHILD])
        if (d < collisions._RADIUS_SUM).any():
            brute.add((f, i, j))
    assert got == brute and len(brute) > 0


def test_subset_gmr_scores_every_method_on_the_same_subsets():
    rng = np.random.default_rng(0)
    reference = rng.normal(size=(30, 72))
    copy = reference.copy()  # a method that dances each track exactly as its real group does
    shifted = reference + 0.5  # one whose every feature is half a spread off
    out = M.subset_gmr({"copy": copy, "shifted": shifted}, reference, size=5, draws=20, seed=1)
    assert set(out) == {"real", "copy", "shifted"} and all(v.shape == (20,) for v in out.values())
    assert np.abs(out["copy"]).max() < 1e-6  # the same subset of the reference: no distance
    # every feature about half the reference's spread off: a mean term near 72 x 0.5^2 = 18
    assert np.all(out["shifted"] > 10)
    assert np.all(out["real"] > 0)  # other real groups are not the same groups
    again = M.subset_gmr({"copy": copy, "shifted": shifted}, reference, size=5, draws=20, seed=1)
    assert all(np.array_equal(out[k], again[k]) for k in out)
    with pytest.raises(ValueError, match="2 \\* size"):
        M.subset_gmr({"copy": copy}, reference, size=16)
    with pytest.raises(ValueError, match="do not match"):
        M.subset_gmr({"copy": copy[:10]}, reference, size=5)
