import filecmp
import pickle

import numpy as np
import pytest

from troupe import skeleton
from troupe.errors import TroupeError
from troupe.synth import choreo_synth, moves, music_synth
from troupe.synth.dataset import SPLITS, SynthConfig, make_group, split_file, write_dataset


def _group(index=0, **kw):
    cfg = SynthConfig(groups=1, seed=kw.pop("seed", 3), duration_s=kw.pop("duration_s", 16.0), **kw)
    name, track, dance = make_group(index, cfg)
    return name, track, dance, skeleton.smpl_to_joints(dance.smpl_poses, dance.root_trans)


def test_layout_on_disk(small_dataset):
    names = sorted(p.stem for p in (small_dataset / "motions_smpl").glob("*.pkl"))
    assert len(names) == 5
    assert sorted(p.stem for p in (small_dataset / "music").glob("*.wav")) == names
    listed = sorted(n for s in SPLITS for n in split_file(small_dataset, s).read_text().split())
    assert listed == names  # every sequence in exactly one split
    for s in SPLITS:
        assert split_file(small_dataset, s).read_text().split(), f"{s} split is empty"
    with open(small_dataset / "motions_smpl" / f"{names[0]}.pkl", "rb") as fh:
        data = pickle.load(fh)
    n, t = data["smpl_poses"].shape[:2]
    assert data["smpl_poses"].shape == (n, t, 72) and data["root_trans"].shape == (n, t, 3)
    assert 2 <= n <= 6 and t == 300
    assert data["meta"]["orig_end"] - data["meta"]["orig_start"] == t
    assert names[0].endswith(f"_0_{t}")


def test_deterministic_for_a_seed(tmp_path, small_dataset, small_config):
    again = write_dataset(tmp_path / "again", small_config, progress=False)
    for sub in ("motions_smpl", "music"):
        cmp = filecmp.dircmp(small_dataset / sub, again / sub)
        assert not cmp.diff_files and not cmp.left_only and not cmp.right_only
    _, _, a, _ = _group(seed=1)
    _, _, b, _ = _group(seed=2)
    assert a.smpl_poses.shape != b.smpl_poses.shape or not np.allclose(a.smpl_poses, b.smpl_poses)


def test_refuses_to_overwrite_without_asking(tmp_path):
    out = tmp_path / "d"
    out.mkdir()
    (out / "precious.txt").write_text("mine")
    with pytest.raises(TroupeError, match="overwrite"):
        write_dataset(out, SynthConfig(groups=1, duration_s=4.0), progress=False)
    assert (out / "precious.txt").read_text() == "mine"
    assert [p.name for p in tmp_path.iterdir()] == ["d"]  # no temporary folder left behind


@pytest.mark.parametrize("kw", [dict(groups=0), dict(min_dancers=5, max_dancers=3), dict(duration_s=0.5)])
def test_bad_settings_are_user_errors(tmp_path, kw):
    with pytest.raises(TroupeError):
        write_dataset(tmp_path / "x", SynthConfig(**kw), progress=False)


def test_feet_stay_on_the_floor_except_in_jumps():
    for index in range(4):
        _, _, _, joints = _group(index)
        lowest = joints[..., list(skeleton.FOOT_JOINTS), 1].min(-1)  # (n, t)
        assert lowest.min() > -1e-3  # never below the floor
        assert (lowest < 0.01).mean() > 0.85  # on the floor most of the time
        assert lowest.max() < 0.3  # jumps are small


def test_dancers_never_intersect():
    for index in range(6):
        _, _, dance, _ = _group(index, min_dancers=6, max_dancers=8)
        xz = dance.root_trans[..., [0, 2]]  # (n, t, 2)
        d = np.linalg.norm(xz[:, None] - xz[None], axis=-1)
        d[np.arange(len(xz)), np.arange(len(xz))] = np.inf
        assert d.min() > 0.7, f"group {index}: pelvises {d.min():.2f} m apart"


def _speed(joints):
    return np.linalg.norm(np.diff(joints, axis=1), axis=-1).sum(-1)  # (n, t-1)


def test_motion_is_locked_to_the_beat():
    for index in range(3):
        _, track, _, joints = _group(index, duration_s=20.0)
        beat = 60.0 / track.tempo_bpm * 30  # frames per beat

        def autocorr(lag):
            lag = int(round(lag))
            out = []
            for speed in _speed(joints):  # each dancer on its own (canons shift dancers by counts)
                speed = speed - speed.mean()
                out.append(np.dot(speed[:-lag], speed[lag:]) / np.dot(speed, speed))
            return float(np.mean(out))

        on_grid = max(autocorr(beat), autocorr(2 * beat))
        off_grid = max(autocorr(0.62 * beat), autocorr(1.37 * beat))
        assert on_grid > 0.2 and on_grid > off_grid + 0.1, (index, on_grid, off_grid)


def test_size_follows_energy():
    _, track, _, joints = _group(2, duration_s=20.0)
    speed = _speed(joints).mean(0)
    t = (np.arange(len(speed)) + 0.5) / 30
    energy = track.energy_at(t)
    hi, lo = speed[energy > 0.75].mean(), speed[energy < 0.4].mean()
    assert hi > 1.3 * lo


def test_group_shares_choreography_with_individual_variation():
    _, _, dance, _ = _group(1, min_dancers=4, max_dancers=4)
    poses = dance.smpl_poses - dance.smpl_poses.mean(1, keepdims=True)
    flat = poses.reshape(4, -1)
    corr = np.corrcoef(flat)
    assert np.nanmean(np.abs(corr[np.triu_indices(4, 1)])) > 0.4
    assert not np.allclose(dance.smpl_poses[0], dance.smpl_poses[1], atol=1e-3)
    _, _, other, _ = _group(5, min_dancers=4, max_dancers=4)
    cross = np.corrcoef(flat[0], (other.smpl_poses - other.smpl_poses.mean(1, keepdims=True))[0].reshape(-1))[0, 1]
    assert abs(cross) < np.nanmean(np.abs(corr[np.triu_indices(4, 1)]))


def test_formation_slots_are_spread_out():
    for name in choreo_synth.FORMATIONS:
        for n in (2, 5, 8):
            pts = choreo_synth.formation_slots(name, n)
            d = np.linalg.norm(pts[:, None] - pts[None], axis=-1) + np.eye(n) * 1e9
            assert d.min() >= choreo_synth.SLOT_DISTANCE * 0.99, (name, n)
    with pytest.raises(ValueError):
        choreo_synth.formation_slots("blob", 3)


def test_every_style_has_a_vocabulary():
    assert set(music_synth.STYLES) <= set(choreo_synth.STYLES)
    for style in music_synth.STYLES:
        pool = moves.style_moves(style)
        assert len(pool) >= 12, style
        assert any(m.airborne for m in pool) and any(m.turning for m in pool), style


def test_kinematic_beats_fall_on_the_music_beats():
    from troupe.metrics.beat import beat_align_gcd

    on, off = [], []
    for index in range(3):
        _, track, _, joints = _group(index, duration_s=16.0)
        beats = np.round(track.beat_times * 30).astype(int)
        quarter = int(round(0.25 * 60.0 / track.tempo_bpm * 30))
        on.append(np.mean(beat_align_gcd(joints, beats, 30)))
        off.append(np.mean(beat_align_gcd(joints, beats + quarter, 30)))
    assert np.mean(on) > 0.35 and np.mean(on) > np.mean(off) + 0.1, (on, off)
