"""AIST++ and AIST-M readers on a small folder written here in the AIST++ layout."""

from __future__ import annotations

import logging
import pickle

import numpy as np
import pytest

from troupe import skeleton
from troupe.data import aistpp, datasets, gdance
from troupe.errors import TroupeError
from troupe.synth import music_synth

SCALING = 93.5
SEQUENCES = {  # name -> frames at 60 fps
    "gBR_sBM_cAll_d04_mBR0_ch01": 180,
    "gBR_sBM_cAll_d05_mBR0_ch02": 180,  # on the ignore list
    "gBR_sFM_cAll_d06_mBR0_ch05": 170,  # in no official split
    "gJB_sFM_cAll_d08_mJB1_ch03": 180,
    "gJB_sBM_cAll_d09_mJB1_ch04": 176,
}


def aist_motion(frames: int, seed: int) -> dict:
    """An AIST++ motion dict: smooth poses, a translation in scaled units, 60 fps."""
    rng = np.random.default_rng(seed)
    phase = np.linspace(0, 4 * np.pi, frames)[:, None]
    poses = 0.3 * np.sin(phase * rng.uniform(0.5, 1.5, 72) + rng.uniform(0, 6, 72))
    trans = np.stack([0.3 * np.sin(phase[:, 0]), 1.2 + 0.02 * np.cos(phase[:, 0]), 0.1 * phase[:, 0]], 1)
    return {"smpl_poses": poses.astype(np.float32), "smpl_trans": (trans * SCALING).astype(np.float32),
            "smpl_scaling": np.array([SCALING], dtype=np.float32), "smpl_loss": 0.5}


def write_pickle(path, data) -> None:
    with open(path, "wb") as fh:
        pickle.dump(data, fh)


@pytest.fixture(scope="module")
def aist_root(tmp_path_factory):
    root = tmp_path_factory.mktemp("aist") / "aist_plusplus_final"
    for folder in ("motions", "wavs", "music", "splits"):
        (root / folder).mkdir(parents=True)
    for seed, (name, frames) in enumerate(SEQUENCES.items()):
        write_pickle(root / "motions" / f"{name}.pkl", aist_motion(frames, seed))
    music_synth.write_wav(music_synth.synthesize("hiphop", 3.0, seed=1, sr=16000), root / "wavs" / "mBR0.wav")
    music_synth.write_wav(music_synth.synthesize("latin", 3.0, seed=2, sr=16000), root / "music" / "mJB1.wav")
    names = list(SEQUENCES)
    (root / "splits" / "crossmodal_train.txt").write_text(f"{names[0]}\n{names[1]}\n{names[3]}\n")
    (root / "splits" / "crossmodal_test.txt").write_text(f"{names[4]}\n")
    (root / "splits" / "pose_train.txt").write_text(f"{names[2]}\n")
    (root / "ignore_list.txt").write_text(f"{names[1]}\n")
    pairs = f"# leader partner\n{names[0]} {names[2]}\n\n{names[3]}  {names[4]}.pkl  # a comment\n"
    (root / "aistm_val_pairs.txt").write_text(pairs)
    return root


def test_music_id_and_reading_one_file(aist_root):
    assert aistpp.music_id("gBR_sBM_cAll_d04_mBR0_ch01") == "mBR0"
    with pytest.raises(TroupeError, match="no music id"):
        aistpp.music_id("dance_01")
    name = next(iter(SEQUENCES))
    poses, trans = aistpp.read_aist_motion(aist_root / "motions" / f"{name}.pkl")
    raw = aist_motion(SEQUENCES[name], 0)
    np.testing.assert_array_equal(poses, raw["smpl_poses"])
    np.testing.assert_allclose(trans, raw["smpl_trans"] / SCALING, rtol=1e-6)
    assert 1.1 < trans[:, 1].mean() < 1.3  # metres


def test_aistpp_split_is_resampled_grounded_and_skips_the_ignore_list(aist_root, caplog):
    assert datasets.detect_layout(aist_root, "train") == "aistpp"
    with caplog.at_level(logging.INFO, logger="troupe.data.gdance"):
        seqs = datasets.load_dataset_split(aist_root, "train", progress=False, workers=2)
    assert "skipped 1 sequences on the ignore list" in caplog.text
    assert [s.name for s in seqs] == ["gBR_sBM_cAll_d04_mBR0_ch01", "gJB_sFM_cAll_d08_mJB1_ch03"]
    for seed, seq in zip((0, 3), seqs):
        raw = aist_motion(180, seed)
        assert seq.fps == 30 and seq.num_dancers == 1 and seq.num_frames == 90
        np.testing.assert_array_equal(seq.smpl_poses[0], raw["smpl_poses"][::2])  # 60 -> 30 fps: every other frame
        metres = raw["smpl_trans"][::2] / SCALING
        np.testing.assert_allclose(seq.root_trans[0][:, [0, 2]], metres[:, [0, 2]], rtol=1e-5, atol=1e-6)
        shift = seq.root_trans[0][:, 1] - metres[:, 1]
        assert np.ptp(shift) < 1e-5  # grounding moves the whole dancer ...
        feet = seq.joints()[0][:, list(skeleton.FOOT_JOINTS), 1].min(1)
        assert np.percentile(feet, gdance.FLOOR_PERCENTILE) == pytest.approx(0.0, abs=1e-5)  # ... onto the floor
        assert seq.music.features.shape[0] == 90
    assert seqs[0].music_path == aist_root / "wavs" / "mBR0.wav"
    assert seqs[1].music_path == aist_root / "music" / "mJB1.wav"
    assert datasets.load_dataset_split(aist_root, "test", progress=False)[0].num_frames == 88


def test_other_split_names(aist_root):
    assert aistpp.split_names(aist_root, "pose_train") == ["gBR_sFM_cAll_d06_mBR0_ch05"]
    everything = datasets.load_dataset_split(aist_root, "all", kind="aistpp", progress=False)
    assert len(everything) == len(SEQUENCES) - 1
    with pytest.raises(TroupeError, match="no split file for 'val'"):
        datasets.load_dataset_split(aist_root, "val", kind="aistpp", progress=False)


def test_aistm_pairs_are_groups_of_two(aist_root):
    assert datasets.detect_layout(aist_root, "val") == "aistm"
    seqs = datasets.load_dataset_split(aist_root, "val", progress=False)
    names = list(SEQUENCES)
    assert [s.name for s in seqs] == [f"{names[0]}+{names[2]}", f"{names[3]}+{names[4]}"]
    first = seqs[0]
    assert first.num_dancers == 2 and first.num_frames == 85  # the shorter partner
    np.testing.assert_array_equal(first.smpl_poses[0], aist_motion(180, 0)["smpl_poses"][:170:2])  # leader first
    np.testing.assert_array_equal(first.smpl_poses[1], aist_motion(170, 2)["smpl_poses"][::2])
    assert first.music_path.name == "mBR0.wav"
    assert seqs[1].num_frames == 88


def test_aistm_pair_list_errors(aist_root, tmp_path):
    bad = tmp_path / "aistm_train_pairs.txt"
    names = list(SEQUENCES)
    bad.write_text(f"{names[0]} {names[3]}\n")
    with pytest.raises(TroupeError, match=r"aistm_train_pairs.txt:1: .* different music"):
        aistpp.read_pairs(bad)
    bad.write_text(f"{names[0]}\n")
    with pytest.raises(TroupeError, match="expected 'LEADER_SEQ PARTNER_SEQ'"):
        aistpp.read_pairs(bad)
    with pytest.raises(TroupeError, match="needs a pair list"):
        aistpp.read_pairs(tmp_path / "missing.txt")


@pytest.mark.parametrize("change, message", [
    (dict(smpl_scaling=np.array([0.0])), "smpl_scaling must be one positive number"),
    (dict(smpl_trans=np.zeros((5, 3))), "smpl_trans must be"),
    (dict(smpl_poses=np.zeros((180, 69))), "smpl_poses must be"),
    (dict(smpl_poses=None), "missing smpl_poses"),
    (dict(smpl_poses=np.full((180, 72), np.nan)), "NaN"),
])
def test_broken_aist_files_are_named_or_skipped(aist_root, tmp_path, change, message):
    root = tmp_path / "aist"
    (root / "motions").mkdir(parents=True)
    (root / "wavs").symlink_to(aist_root / "wavs")
    (root / "music").symlink_to(aist_root / "music")
    good, broken = "gBR_sBM_cAll_d04_mBR0_ch01", "gJB_sFM_cAll_d08_mJB1_ch03"
    write_pickle(root / "motions" / f"{good}.pkl", aist_motion(180, 0))
    data = {k: v for k, v in {**aist_motion(180, 3), **change}.items() if v is not None}
    write_pickle(root / "motions" / f"{broken}.pkl", data)
    with pytest.raises(TroupeError, match=message) as info:
        datasets.load_dataset_split(root, "all", progress=False)
    assert f"{broken}.pkl" in str(info.value)
    kept = datasets.load_dataset_split(root, "all", skip_broken=True, progress=False)
    assert [s.name for s in kept] == [good]


def test_missing_aist_music_is_named(tmp_path):
    root = tmp_path / "aist"
    (root / "motions").mkdir(parents=True)
    write_pickle(root / "motions" / "gPO_sBM_cAll_d10_mPO3_ch01.pkl", aist_motion(30, 0))
    with pytest.raises(TroupeError, match="no music mPO3 for gPO_sBM_cAll_d10_mPO3_ch01"):
        datasets.load_dataset_split(root, "all", progress=False)
