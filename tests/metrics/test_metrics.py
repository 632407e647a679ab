"""Per-dancer metrics on cases whose answer is known: kinetic and geometric features, Frechet
distance and diversity, beat alignment, PFC."""

import numpy as np
import pytest

from troupe import metrics as M
from troupe import skeleton
from troupe.metrics import geometric

FPS = 30
REST = skeleton.rest_joints().astype(np.float64) + np.array([0.0, skeleton.REST_PELVIS_HEIGHT, 0.0])


def moving_body(velocity, frames=20, fps=FPS, start=(0.0, 0.0, 0.0)):
    """One dancer (1, t, 24, 3): the rest pose translating at a constant velocity (m/s)."""
    t = np.arange(frames)[:, None, None] / fps
    return (REST[None] + np.asarray(start) + t * np.asarray(velocity))[None]


def reference_kinetic(p, fps, w=2, bug=False):
    """The AIST++ definition written out frame by frame (module docstring of metrics.kinetic)."""
    t, dt = p.shape[0], 1.0 / fps
    out = np.zeros((t - 1, 24, 3))
    for i in range(1, t):
        ks = [k for k in range(i - w, i + w + 1) if 1 <= k <= t - 1]
        v = sum(p[k] - p[k - 1] for k in ks) / (len(ks) * dt)
        acc_ks = [k for k in range(i - w, i + w + 1) if 1 <= k <= t - 2]
        if bug:
            accs = [((p[k + 1] - p[k]) / dt - (p[k] - p[k - 1] / dt)) / dt for k in acc_ks]
        else:
            accs = [(p[k + 1] - 2 * p[k] + p[k - 1]) / dt ** 2 for k in acc_ks]
        out[i - 1, :, 0] = v[:, 0] ** 2 + v[:, 2] ** 2
        out[i - 1, :, 1] = v[:, 1] ** 2
        out[i - 1, :, 2] = np.linalg.norm(sum(accs) / len(accs), axis=-1)
    return out


# ----------------------------------------------------------------------------- kinetic
def test_kinetic_features_of_constant_velocity_are_the_analytic_energies():
    v = np.array([0.6, -0.3, 0.8])
    feats = M.kinetic_features(moving_body(v), FPS).reshape(24, 3)
    np.testing.assert_allclose(feats[:, 0], v[0] ** 2 + v[2] ** 2, rtol=1e-9)
    np.testing.assert_allclose(feats[:, 1], v[1] ** 2, rtol=1e-9)
    np.testing.assert_allclose(feats[:, 2], 0.0, atol=1e-6)


@pytest.mark.parametrize("bug", [False, True])
def test_vectorised_kinetic_matches_the_frame_by_frame_definition(bug):
    p = np.random.default_rng(0).normal(size=(2, 13, 24, 3))
    got = M.kinetic.kinetic_energy_per_frame(p, FPS, published_bug=bug)
    for n in range(2):
        np.testing.assert_allclose(got[n], reference_kinetic(p[n], FPS, bug=bug), rtol=1e-10)
    np.testing.assert_allclose(M.kinetic_features(p, FPS, bug), got.mean(axis=1).reshape(2, 72))


def test_published_bug_adds_position_times_fps_times_fps_minus_one():
    body = moving_body([0.5, 0.0, 0.0], frames=12, start=(3.0, 0.0, -1.0))[0]
    correct = M.kinetic.kinetic_energy_per_frame(body, FPS)
    bugged = M.kinetic.kinetic_energy_per_frame(body, FPS, published_bug=True)
    np.testing.assert_array_equal(correct[..., :2], bugged[..., :2])  # velocities are untouched
    t = body.shape[0]
    for i in range(1, t):  # constant velocity: the bugged acceleration is p_k * fps * (fps - 1)
        ks = [k for k in range(i - 2, i + 3) if 1 <= k <= t - 2]
        expected = np.linalg.norm(body[ks].mean(axis=0) * FPS * (FPS - 1), axis=-1)
        np.testing.assert_allclose(bugged[i - 1, :, 2], expected, rtol=1e-9)
    assert np.all(correct[..., 2] < 1e-6)


def test_group_and_frame_features_shapes_and_log_scale():
    body = np.concatenate([moving_body([1.0, 0.0, 0.0]), moving_body([0.0, 0.0, 1.0])])
    np.testing.assert_allclose(M.group_kinetic_features(body, FPS).reshape(24, 3)[:, 0], np.log1p(1.5))
    frame = M.frame_kinetic_features(body, FPS)
    assert frame.shape == (2, 19, 72)
    np.testing.assert_allclose(frame[..., 0], np.log1p(1.5))


def test_metrics_never_modify_their_input():
    p = np.random.default_rng(1).normal(size=(2, 10, 24, 3)).astype(np.float32)
    before = p.copy()
    for fn in (lambda x: M.kinetic_features(x, FPS, True), lambda x: M.geometric_features(x, FPS),
               lambda x: M.pfc(x, FPS), lambda x: M.beat_align_gcd(x, np.array([3, 6]), FPS),
               lambda x: M.group_kinetic_features(x, FPS), M.tif, lambda x: M.gmc(x, FPS)):
        fn(p)
    np.testing.assert_array_equal(p, before)


# ----------------------------------------------------------------------------- geometric
def feature(pose, index, frames=2, fps=FPS, published_bug=False):
    """Relation ``index`` on a still pose (24, 3) held for ``frames`` frames."""
    return M.geometric_features(np.repeat(pose[None], frames, axis=0), fps, published_bug)[index]


J = skeleton.JOINT_INDEX


def test_geometric_relations_on_the_rest_pose():
    assert len(geometric.RELATIONS) == 32
    assert feature(REST, 8) == 1.0  # T-pose: hands further apart than 2.5 shoulder widths
    assert feature(REST, 23) == 1.0 and feature(REST, 24) == 1.0  # upper arms away from the torso
    assert feature(REST, 6) == 0.0 and feature(REST, 7) == 0.0  # elbows straight
    assert feature(REST, 2) == 0.0 and feature(REST, 16) == 0.0 and feature(REST, 29) == 0.0
    assert feature(REST, 12) == 0.0 and feature(REST, 31) == 0.0  # nothing moves


def test_hand_above_head_and_bent_elbow_fire():
    pose = REST.copy()
    pose[J["r_wrist"]] = pose[J["head"]] + [0.0, 0.2, 0.0]
    assert feature(pose, 2) == 1.0 and feature(pose, 3) == 0.0
    pose = REST.copy()
    pose[J["r_wrist"]] = pose[J["r_elbow"]] + [0.0, 0.25, 0.0]
    assert feature(pose, 6) == 1.0 and feature(pose, 7) == 0.0


def test_raised_foot_and_hand_at_floor_fire():
    pose = REST.copy()
    pose[[J["r_ankle"], J["r_foot"]]] += [0.0, 0.5, 0.0]
    assert feature(pose, 16) == 1.0 and feature(pose, 17) == 0.0
    pose = REST.copy()
    pose[J["l_wrist"]] = [0.7, pose[:, 1].min() + 0.1, 0.0]
    assert feature(pose, 30) == 1.0 and feature(pose, 29) == 0.0


def test_fast_relation_and_the_published_frame_time():
    clip = np.repeat(REST[None], 4, axis=0)
    clip[:, J["r_wrist"], 0] += 0.01 * np.arange(4)  # 0.3 m/s at 30 fps
    at_fps = M.geometric_relations(clip, FPS)[:, 12]
    published = M.geometric_relations(clip, FPS, published_bug=True)[:, 12]  # AIST++: 1/120 s a frame
    threshold = 2.5 * geometric.HUMERUS
    assert 0.3 < threshold < 0.01 * 120
    assert not at_fps.any() and published.all()
    # a translating body is fast at the pelvis
    assert M.geometric_features(moving_body([1.0, 0.0, 0.0])[0], FPS)[31] == 1.0


# ----------------------------------------------------------------------------- frechet, diversity
def test_frechet_distance_of_diagonal_gaussians_is_analytic():
    a, b = np.array([1.0, 4.0, 0.25]), np.array([4.0, 1.0, 0.25])
    mu1, mu2 = np.zeros(3), np.array([1.0, 2.0, 0.0])
    expected = 5.0 + np.sum((np.sqrt(a) - np.sqrt(b)) ** 2)
    assert M.frechet_distance(mu1, np.diag(a), mu2, np.diag(b)) == pytest.approx(expected, rel=1e-9)
    # a singular product (sqrtm of 0) is handled: tr = 1 + 1 - 0
    assert M.frechet_distance(np.zeros(2), np.diag([1.0, 0.0]), np.zeros(2), np.diag([0.0, 1.0])) == \
        pytest.approx(2.0, abs=1e-5)


def test_fid_of_a_set_with_itself_is_zero_and_grows_with_a_shift():
    x = np.random.default_rng(2).normal(size=(40, 72)) * np.linspace(0.1, 3, 72)
    assert M.fid(x, x) < 1e-3  # 40 samples in 72 dimensions: singular covariances
    values = [M.fid(x + s, x) for s in (0.0, 0.5, 1.0, 2.0)]
    assert values[0] < 1e-3 and all(b > a for a, b in zip(values, values[1:]))
    assert np.isnan(M.fid(x[:1], x))


def test_constant_reference_channel_is_centred_not_exploded():
    ref = np.random.default_rng(3).normal(size=(30, 4))
    ref[:, 3] = 0.25
    gen = ref + np.array([0.0, 0.0, 0.0, 0.5])
    assert M.fid(gen, ref) == pytest.approx(0.25, abs=1e-3)  # only the shift of 0.5 in channel 3


def test_diversity_is_the_mean_pairwise_distance_in_reference_units():
    ref = np.array([[-1.0, -2.0], [1.0, 2.0]])  # mean 0, std (1, 2)
    gen = np.array([[0.0, 0.0], [3.0, 8.0], [0.0, 0.0]])  # normalised: (0,0), (3,4), (0,0)
    assert M.diversity(gen, ref) == pytest.approx((5.0 + 0.0 + 5.0) / 3)


# ----------------------------------------------------------------------------- beat alignment
def beat_dance(minima, frames=120):
    """One dancer whose per-frame displacement has strict minima exactly at frames ``minima``."""
    t = np.arange(frames)
    dist = np.min(np.abs(t[:, None] - np.asarray(minima)[None]), axis=1)
    step = 0.01 + 0.004 * dist  # metres per frame, smallest on the given frames
    x = np.cumsum(step)
    return (REST[None] + x[:, None, None] * np.array([1.0, 0.0, 0.0]))[None]


def test_motion_beats_on_music_beats_score_one_and_shifted_less():
    beats = np.arange(10, 115, 15)
    dance = beat_dance(beats)
    assert M.beat_align_fact(dance, beats, FPS)[0] == pytest.approx(1.0)
    assert M.beat_align_gcd(dance, beats, FPS)[0] == pytest.approx(1.0)
    shifted = M.beat_align_gcd(dance, beats + 3, FPS)[0]
    assert shifted == pytest.approx(np.exp(-9 / (2 * 2.12 ** 2)), rel=1e-6)  # sigma 2.12 frames at 30 fps
    assert M.beat_align_fact(dance, beats + 3, FPS)[0] == pytest.approx(np.exp(-9 / (2 * 1.5 ** 2)), rel=1e-6)
    # Bailando puts the speed between frames k and k+1 at k, and averages over music beats
    assert M.beat_align_bailando(dance, beats - 1, FPS)[0] == pytest.approx(1.0)
    assert M.beat_align_bailando(dance, beats + 3, FPS)[0] < 0.5


def test_sigma_scales_with_fps():
    beats = np.arange(20, 230, 30)
    dance60 = beat_dance(beats, frames=240)
    assert M.beat_align_fact(dance60, beats + 3, 60)[0] == pytest.approx(np.exp(-9 / (2 * 3.0 ** 2)), rel=1e-6)


def test_beat_alignment_without_beats():
    still = np.repeat(REST[None, None], 30, axis=1)
    assert M.beat_align_fact(still, np.array([5, 10]), FPS)[0] == 0.0  # no motion beat
    assert np.isnan(M.beat_align_gcd(beat_dance([10, 25]), np.array([], int), FPS)[0])  # no music beat


# ----------------------------------------------------------------------------- PFC
def test_pfc_standing_still_is_zero():
    assert M.pfc(np.repeat(REST[None, None], 30, axis=1), FPS)[0] == 0.0


def test_pfc_of_sliding_feet_under_upward_acceleration():
    t = np.arange(30) / FPS
    body = np.repeat(REST[None], 30, axis=0)
    slide = 0.02  # metres per frame, horizontal
    body[..., 0] += slide * np.arange(30)[:, None]
    up = body.copy()
    up[..., 1] += 0.5 * 4.0 * t[:, None] ** 2  # constant upward acceleration: normalised term 1
    assert M.pfc(up, FPS)[0] == pytest.approx(1e4 * slide ** 2, rel=1e-6)
    down = body.copy()
    down[..., 1] -= 0.5 * 4.0 * t[:, None] ** 2  # falling: the up component is clamped to 0
    assert M.pfc(down, FPS)[0] == 0.0
