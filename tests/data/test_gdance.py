import logging
import pickle
import shutil

import numpy as np
import pytest
import torch

from troupe.data import datasets, gdance
from troupe.data.windows import GroupWindowDataset, WindowConfig, collate, window_starts
from troupe.errors import TroupeError
from troupe.motion import MotionLayout
from troupe.music import audio, feature_cache


def test_reads_back_every_split(small_dataset):
    total = 0
    for split in ("train", "val", "test"):
        seqs = gdance.load_split(small_dataset, split, progress=False)
        for seq in seqs:
            assert seq.smpl_poses.shape == (seq.num_dancers, seq.num_frames, 72)
            assert seq.root_trans.shape == (seq.num_dancers, seq.num_frames, 3)
            assert seq.music.features.shape == (seq.num_frames, audio.FEATURE_DIM)
            assert seq.num_frames == 300 and seq.fps == 30
            assert len(seq.music.beat_frames) > 5
            assert seq.joints().shape == (seq.num_dancers, 300, 24, 3)
        total += len(seqs)
    assert total == 5


def test_features_are_cached_by_content(small_dataset, monkeypatch, tmp_path):
    wav = next((small_dataset / "music").glob("*.wav"))
    first = feature_cache.cached_music_features(wav, cache=tmp_path)
    assert len(list((tmp_path / "features").glob("*.npz"))) == 1
    monkeypatch.setattr(audio, "music_features", lambda *a, **k: pytest.fail("cache was not used"))
    again = feature_cache.cached_music_features(wav, cache=tmp_path)
    np.testing.assert_array_equal(first.features, again.features)
    np.testing.assert_array_equal(first.beat_frames, again.beat_frames)


def _copy(small_dataset, tmp_path):
    root = tmp_path / "ds"
    shutil.copytree(small_dataset, root)
    name = gdance.read_split(root, "train")[0]
    return root, name


def _rewrite(root, name, **changes):
    path = root / "motions_smpl" / f"{name}.pkl"
    with open(path, "rb") as fh:
        data = pickle.load(fh)
    data.update(changes)
    for key in [k for k, v in changes.items() if v is None]:
        data.pop(key)
    with open(path, "wb") as fh:
        pickle.dump(data, fh)
    return data


def test_69_column_poses_with_separate_orients(small_dataset, tmp_path):
    root, name = _copy(small_dataset, tmp_path)
    original = gdance.load_sequence(root, name)
    poses = original.smpl_poses
    _rewrite(root, name, smpl_poses=poses[..., 3:], smpl_orients=poses[..., :3])
    again = gdance.load_sequence(root, name)
    np.testing.assert_array_equal(again.smpl_poses, poses)


@pytest.mark.parametrize("change, message", [
    (dict(smpl_poses=np.zeros((2, 10, 50))), "smpl_poses must be"),
    (dict(root_trans=np.zeros((1, 3, 3))), "root_trans must be"),
    (dict(root_trans=None), "missing root_trans"),
])
def test_broken_file_is_named(small_dataset, tmp_path, change, message):
    root, name = _copy(small_dataset, tmp_path)
    _rewrite(root, name, **change)
    with pytest.raises(TroupeError, match=message) as info:
        gdance.load_split(root, "train", progress=False)
    assert name in str(info.value) and "\n" not in str(info.value)


def test_nan_and_missing_music_and_skip_broken(small_dataset, tmp_path):
    root, name = _copy(small_dataset, tmp_path)
    data = _rewrite(root, name)
    bad = data["smpl_poses"].copy()
    bad[0, 5, 7] = np.nan
    _rewrite(root, name, smpl_poses=bad)
    with pytest.raises(TroupeError, match="NaN"):
        gdance.load_split(root, "train", progress=False)
    n_train = len(gdance.read_split(root, "train"))
    kept = gdance.load_split(root, "train", skip_broken=True, progress=False)
    assert len(kept) == n_train - 1
    other = gdance.read_split(root, "test")[0]
    (root / "music" / f"{other}.wav").unlink()
    with pytest.raises(TroupeError, match="no music"):
        gdance.load_split(root, "test", progress=False)


def test_not_a_dataset(tmp_path):
    with pytest.raises(TroupeError, match="AIOZ-GDance layout"):
        gdance.load_split(tmp_path, "train", progress=False)


def test_short_sequences_are_skipped(small_dataset):
    assert len(gdance.load_split(small_dataset, "train", min_frames=200, progress=False)) >= 1
    with pytest.raises(TroupeError, match="no usable"):
        gdance.load_split(small_dataset, "train", min_frames=10_000, progress=False)


def test_window_starts_cover_the_sequence():
    cfg = WindowConfig(length=100, stride=40)
    assert window_starts(99, cfg) == []
    assert window_starts(100, cfg) == [0]
    assert window_starts(250, cfg) == [0, 40, 80, 120, 150]


def test_windows_pad_and_subsample_dancers(small_dataset):
    seqs = gdance.load_split(small_dataset, "train", progress=False)
    cfg = WindowConfig(length=120, max_dancers=3)
    ds = GroupWindowDataset(seqs, cfg, seed=1)
    layout = MotionLayout()
    assert len(ds) == sum(len(window_starts(s.num_frames, cfg)) for s in seqs)
    batch = collate([ds[i] for i in range(len(ds))])
    b = len(ds)
    assert batch["motion"].shape == (b, 3, 120, layout.dim)
    assert batch["music"].shape == (b, 120, audio.FEATURE_DIM)
    assert batch["mask"].shape == (b, 3) and batch["mask"].dtype == torch.bool
    for i in range(b):
        n = seqs[int(batch["group"][i])].num_dancers
        assert int(batch["mask"][i].sum()) == min(n, 3)
        assert torch.all(batch["motion"][i][~batch["mask"][i]] == 0)
    # the packed window is the sequence's own motion
    item = ds[0]
    seq, start = seqs[int(item["group"])], int(item["start"])
    who = ds.dancer_subset(0)
    expected = layout.pack(torch.from_numpy(seq.smpl_poses[who, start:start + 120]),
                           torch.from_numpy(seq.root_trans[who, start:start + 120]))
    torch.testing.assert_close(item["motion"][: len(who)], expected)


def test_dancer_subsets_are_deterministic_and_change_per_epoch(small_dataset):
    seqs = gdance.load_split(small_dataset, "train", progress=False)
    ds = GroupWindowDataset(seqs, WindowConfig(length=120, max_dancers=1), seed=0)
    first = [tuple(ds.dancer_subset(i)) for i in range(len(ds))]
    assert first == [tuple(ds.dancer_subset(i)) for i in range(len(ds))]
    changed = False
    for epoch in range(1, 6):
        ds.set_epoch(epoch)
        changed |= first != [tuple(ds.dancer_subset(i)) for i in range(len(ds))]
    assert changed


# ----------------------------------------------------------------------------- what all readers share
def test_motion_at_another_frame_rate_is_resampled(small_dataset, tmp_path):
    root, name = _copy(small_dataset, tmp_path)
    original = gdance.load_sequence(root, name)
    doubled_poses, doubled_trans = gdance.sample_motion(original.smpl_poses, original.root_trans,
                                                        np.arange(2 * original.num_frames - 1) / 2)
    data = _rewrite(root, name, smpl_poses=doubled_poses, root_trans=doubled_trans)
    data["meta"]["fps"] = 60
    _rewrite(root, name, meta=data["meta"])
    again = gdance.load_sequence(root, name)
    np.testing.assert_array_equal(again.smpl_poses, original.smpl_poses[:, : again.num_frames])
    assert again.num_frames >= original.num_frames - 1


def test_slerp_resampling_follows_the_rotation():
    axis = np.array([0.0, 0.6, 0.8])
    t = np.arange(11)
    poses = np.zeros((11, 72))
    poses[:, 3:6] = axis * (0.3 * t)[:, None]  # constant angular velocity, 0.3 rad per frame
    poses[:, 0:3] = axis * 3.0  # and a constant root beyond half a turn
    trans = np.stack([t, t**2, -t], 1).astype(np.float64)
    times = np.array([0.0, 0.5, 2.25, 9.9, 10.0])
    got_p, got_t = gdance.sample_motion(poses, trans, times)
    np.testing.assert_allclose(got_p[:, 3:6], axis * (0.3 * times)[:, None], atol=1e-6)
    np.testing.assert_allclose(got_p[:, 0:3], np.broadcast_to(axis * 3.0, (5, 3)), atol=1e-6)
    np.testing.assert_allclose(got_t[:, 0], times, atol=1e-6)  # linear between frames
    # averaging axis-angles would be wrong here: frames 0 and 1 of a half-turn-flipping axis
    flip = np.zeros((2, 72))
    flip[0, 3:6], flip[1, 3:6] = [0.0, 0.0, 3.0], [0.0, 0.0, -3.0]  # 3 rad and -3 rad: 0.28 rad apart
    mid, _ = gdance.sample_motion(flip, np.zeros((2, 3)), np.array([0.5]))
    assert abs(abs(mid[0, 5]) - np.pi) < 1e-5  # the half turn between them, not the identity
    p30, t30 = gdance.resample_motion(poses, trans, 60, 30)
    np.testing.assert_array_equal(p30, poses[::2].astype(np.float32))
    assert gdance.resample_motion(poses, trans, 30, 25)[0].shape == (9, 72)


def test_short_sequences_are_counted_in_the_log(small_dataset, caplog):
    n = len(gdance.read_split(small_dataset, "train"))
    with caplog.at_level(logging.INFO, logger="troupe.data.gdance"), pytest.raises(TroupeError, match="no usable"):
        gdance.load_split(small_dataset, "train", min_frames=301, progress=False)
    assert f"skipped {n} shorter than 301 frames" in caplog.text


def test_features_are_computed_in_parallel_once_and_invalidated(tmp_path):
    from troupe.synth import music_synth

    paths = []
    for k in range(3):
        paths.append(music_synth.write_wav(music_synth.synthesize("rock", 2.0, seed=k, sr=8000),
                                           tmp_path / f"t{k}.wav"))
    paths.append(tmp_path / "copy.wav")
    paths[-1].write_bytes(paths[0].read_bytes())  # same content: computed once
    cache = tmp_path / "cache"
    assert feature_cache.precompute_music_features(paths, cache=cache, workers=2, progress=False) == 3
    assert len(list((cache / "features").glob("*.npz"))) == 3
    assert feature_cache.precompute_music_features(paths, cache=cache, workers=2, progress=False) == 0
    assert feature_cache.precompute_music_features(paths, fps=25, cache=cache, workers=2, progress=False) == 3
    music_synth.write_wav(music_synth.synthesize("rock", 2.0, seed=9, sr=8000), paths[1])  # the file changes
    assert feature_cache.precompute_music_features(paths, cache=cache, workers=1, progress=False) == 1
    broken = tmp_path / "broken.wav"
    broken.write_bytes(b"RIFF....not audio")
    assert feature_cache.precompute_music_features([broken], cache=cache, progress=False) == 1  # left for the reader
    with pytest.raises(TroupeError, match="broken.wav"):
        feature_cache.cached_music_features(broken, cache=cache)


def test_dataset_statistics_are_exact_and_cached(small_dataset, tmp_path, monkeypatch):
    from troupe import motion

    seqs = gdance.load_split(small_dataset, "train", progress=False)
    layout = MotionLayout()
    mean, std = gdance.dataset_statistics(seqs, layout, cache=tmp_path)
    frames = np.concatenate([motion.pack_numpy(layout, s.smpl_poses, s.root_trans).reshape(-1, layout.dim)
                             for s in seqs]).astype(np.float64)
    np.testing.assert_allclose(mean, frames.mean(0), rtol=1e-5, atol=1e-5)
    np.testing.assert_allclose(std, frames.std(0), rtol=1e-4, atol=1e-5)
    assert mean.shape == (layout.dim,) and mean.dtype == np.float32
    monkeypatch.setattr(motion, "pack_numpy", lambda *a: pytest.fail("statistics were not cached"))
    again = gdance.dataset_statistics(list(reversed(seqs)), layout, cache=tmp_path)
    np.testing.assert_array_equal(again[0], mean)
    monkeypatch.undo()
    other = gdance.dataset_statistics(seqs, MotionLayout(contact_height=0.05), cache=tmp_path)
    assert len(list((tmp_path / "stats").glob("*.npz"))) == 2 and other[0].shape == mean.shape


def test_any_layout_dispatcher(small_dataset, tmp_path):
    assert datasets.detect_layout(small_dataset) == "gdance"
    seqs = datasets.load_dataset_split(small_dataset, "test", progress=False)
    assert [s.name for s in seqs] == [s.name for s in gdance.load_split(small_dataset, "test", progress=False)]
    with pytest.raises(TroupeError, match="not a dataset folder"):
        datasets.load_dataset_split(tmp_path, "train", progress=False)
    with pytest.raises(TroupeError, match="unknown dataset kind"):
        datasets.load_dataset_split(small_dataset, "train", kind="h36m")
