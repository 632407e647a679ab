"""``troupe evaluate`` on the synthetic dataset and on generated choreography files."""

import json

import numpy as np
import pytest

from troupe.data import gdance
from troupe.metrics.evaluate import COLUMNS, evaluate, format_table, seed_summary, seed_wins
from troupe.outputs.choreography import Choreography, file_sha256

from cli_helpers import assert_one_line_error as _one_line_error
from cli_helpers import run_cli as _run


def _write_generated(small_dataset, folder, names, noise=0.0, music="path", seed=0):
    """Choreography files of dataset sequences plus pose noise (radians); ``music`` is "path", "none"."""
    rng = np.random.default_rng(seed)
    folder.mkdir(exist_ok=True)
    for name in names:
        poses, trans, _ = gdance.read_motion(small_dataset / "motions_smpl" / f"{name}.pkl")
        poses = poses + rng.normal(0, noise, poses.shape).astype(np.float32) if noise else poses
        meta = {}
        if music == "path":
            wav = gdance.find_music(small_dataset, name)
            meta = {"music": str(wav), "music_sha256": file_sha256(wav)}
        Choreography.from_smpl(poses, trans, fps=30, **meta).save(folder / f"{name}.npz")
    return folder


def test_evaluate_a_dataset_split_with_the_floor(small_dataset, tmp_path, capsys):
    out = tmp_path / "metrics.json"
    argv = ["evaluate", str(small_dataset), "--reference", str(small_dataset), "--generated-split", "train",
            "--out", str(out), "--quiet"]
    code, stdout, _ = _run(argv, capsys)
    assert code == 0, stdout
    for _, heading, _ in COLUMNS:
        assert heading in stdout
    assert "floor (train vs test)" in stdout
    data = json.loads(out.read_text())
    assert data["reference"]["split"] == "test" and data["generated"]["split"] == "train"
    metrics = data["metrics"]
    assert set(metrics) >= {"fid_k", "fid_g", "div_k", "div_g", "mmc", "bas", "bas_fact", "pfc", "gmr", "gmc", "tif"}
    assert metrics == data["floor_metrics"]  # the generated set is the train split itself
    assert metrics["fid_k"] > 0 and 0 <= metrics["mmc"] <= 1 and -100 <= metrics["gmc"] <= 100
    assert metrics["gmr"] is None  # one test group: a Frechet distance needs two
    # an existing output is kept unless --overwrite is given
    before = out.read_text()
    code, _, err = _run(argv, capsys)
    assert code == 2 and out.read_text() == before
    _one_line_error(err)
    code, _, _ = _run(argv + ["--overwrite", "--no-floor"], capsys)
    assert code == 0 and json.loads(out.read_text())["floor_metrics"] is None


def test_test_split_against_itself_scores_zero_fid(small_dataset, tmp_path):
    test = gdance.read_split(small_dataset, "test")
    exact = _write_generated(small_dataset, tmp_path / "exact", test)
    result = evaluate(exact, small_dataset, floor=False, progress=False)
    assert result.metrics["fid_k"] < 1e-3 and result.metrics["fid_g"] < 1e-3
    same = evaluate(small_dataset, small_dataset, floor=False, progress=False)  # the dataset folder itself
    assert same.metrics["fid_k"] < 1e-3
    assert result.metrics["mmc"] == pytest.approx(same.metrics["mmc"], abs=1e-6)
    published = evaluate(exact, small_dataset, floor=False, published_bug=True, progress=False)
    assert published.metrics["fid_k"] < 1e-3 and "--published-bug" in format_table(published)
    assert published.metrics["gmc"] != pytest.approx(result.metrics["gmc"])  # its frame features change too
    noisy = _write_generated(small_dataset, tmp_path / "noisy", test, noise=0.05)
    worse = evaluate(noisy, small_dataset, floor=False, progress=False)
    assert worse.metrics["fid_k"] > 1.0 and worse.metrics["pfc"] > result.metrics["pfc"]
    assert worse.metrics["gmc"] < result.metrics["gmc"]


def test_generated_files_find_their_music_or_are_noted(small_dataset, tmp_path):
    names = gdance.read_split(small_dataset, "train")
    folder = _write_generated(small_dataset, tmp_path / "gen", names[:2], noise=0.02, music="path")
    _write_generated(small_dataset, folder, names[2:3], noise=0.02, music="none")  # a reference name: its music
    unknown = Choreography.load(folder / f"{names[0]}.npz")
    Choreography(unknown.smpl_poses, unknown.root_trans, unknown.joints, 30).save(folder / "mystery.npz")
    result = evaluate(folder, small_dataset, progress=False)
    assert result.info["generated"]["groups"] == 4
    music_notes = [n for n in result.notes if ".npz" in n]
    assert len(music_notes) == 1 and "mystery.npz" in music_notes[0] and "beat alignment skipped" in music_notes[0]
    assert np.isfinite(result.metrics["mmc"]) and result.floor is not None
    table = format_table(result)
    assert table.splitlines()[1].startswith("generated") and "floor" in table.splitlines()[2]


def test_a_single_file_too_small_a_set_is_noted(small_dataset, tmp_path, capsys, caplog):
    """One generated .npz of one dancer, 3 s long, against a one-group test split: every figure that
    means little or is left out says so, in the JSON and on the terminal after the table."""
    name = gdance.read_split(small_dataset, "test")[0]
    poses, trans, _ = gdance.read_motion(small_dataset / "motions_smpl" / f"{name}.pkl")
    one = tmp_path / f"{name}.npz"
    Choreography.from_smpl(poses[:1, :90], trans[:1, :90], fps=30).save(one)
    out = tmp_path / "m.json"
    code, stdout, err = _run(["evaluate", str(one), "--reference", str(small_dataset), "--out", str(out), "--quiet"],
                             capsys)
    assert code == 0, err
    data = json.loads(out.read_text())
    assert data["generated"]["groups"] == 1 and data["generated"]["dancers"] == 1
    notes = data["notes"]
    assert data["metrics"]["gmr"] is None and data["metrics"]["gmc"] is None and data["metrics"]["div_k"] is None
    assert any(n.startswith("FID_k and FID_g and Div_k and Div_g left out (-): the generated set has 1 dancer")
               for n in notes), notes
    assert any(n.startswith("GMR left out (-): the reference (test split) has 1 group") for n in notes), notes
    assert any(n.startswith("GMC left out (-): undefined in every group of the generated set (each has a single")
               for n in notes), notes
    assert any("the generated dances last 3.0 s on average, the reference's 10.0 s" in n for n in notes), notes
    assert any(n.startswith("floor: FID_k and FID_g mean little: the train split has") and "rank at most" in n
               for n in notes), notes
    assert "GMR" in stdout and "note" not in stdout
    assert [r.getMessage() for r in caplog.records if r.levelname == "WARNING"] == [f"note: {n}" for n in notes]
    # a file that is not a choreography .npz is refused in one line
    code, _, err = _run(["evaluate", str(small_dataset / "synth_info.json"), "--reference", str(small_dataset)], capsys)
    assert code == 2 and "neither a folder nor a choreography .npz file" in err
    _one_line_error(err)


def test_sample_notes_by_set_size():
    """No note for a set larger than its feature dimensions; a rank note at or below them; left out below 2."""
    from troupe.metrics.evaluate import SetFeatures, sample_notes

    def feats(dancers, groups):
        return SetFeatures(np.zeros((dancers, 72)), np.zeros((dancers, 32)), np.zeros((groups, 72)), {}, groups,
                           dancers, 100 * groups, 30)

    assert sample_notes("generated set", feats(200, 80)) == []
    assert sample_notes("generated set", feats(50, 80)) == [
        "FID_k means little: the generated set has 50 dancers of 80 groups for 72 feature dimensions, so its "
        "covariance has rank at most 49 and the distance reflects how few they are as much as the dances; "
        "73 dancers or more are needed"]
    (gmr,) = sample_notes("reference (test split)", feats(200, 40), generated=False)
    assert gmr.startswith("GMR means little: the reference (test split) has 40 groups for 72")
    assert "rank at most 39" in gmr
    assert sample_notes("reference", feats(1, 1), generated=False) == [
        "FID_k and FID_g left out (-): the reference has 1 dancer of 1 group, and a Frechet distance or a diversity "
        "needs at least 2", "GMR left out (-): the reference has 1 group, and a Frechet distance needs at least 2"]


def test_user_errors_are_one_line(small_dataset, tmp_path, capsys):
    empty = tmp_path / "empty"
    empty.mkdir()
    cases = [
        ["evaluate", str(tmp_path / "missing"), "--reference", str(small_dataset)],
        ["evaluate", str(empty), "--reference", str(small_dataset)],
        ["evaluate", str(small_dataset), "--reference", str(empty)],
        ["evaluate", str(small_dataset), "--reference", str(tmp_path / "nowhere")],
    ]
    for argv in cases:
        code, _, err = _run(argv + ["--quiet"], capsys)
        assert code == 2, argv
        _one_line_error(err)


def test_seed_summary_and_wins():
    seeds = [{"fid_k": 40.0, "bas": 0.5, "div_k": 9.0}, {"fid_k": 44.0, "bas": 0.3, "div_k": float("nan")},
             {"fid_k": 48.0, "bas": 0.4, "div_k": 11.0}]
    s = seed_summary(seeds)
    assert s["mean"]["fid_k"] == pytest.approx(44.0) and s["sd"]["fid_k"] == pytest.approx(4.0)
    assert s["mean"]["div_k"] == pytest.approx(10.0)  # the undefined seed is left out
    assert seed_summary(seeds[:1])["sd"]["bas"] == 0.0
    # lower FID_k and higher BAS win; Div_k has no direction (closest to the data's), so it is not counted
    assert seed_wins(seeds, [{"fid_k": 45.0, "bas": 0.4, "div_k": 1.0}]) == {"fid_k": 2, "bas": 1}
    rivals = [{"fid_k": 50.0, "bas": 0.2}, {"fid_k": 44.0, "bas": 0.2}, {"fid_k": 30.0, "bas": 0.9}]
    assert seed_wins(seeds, rivals) == {"fid_k": 1, "bas": 2}  # a tie is no win
    with pytest.raises(ValueError):
        seed_wins(seeds, rivals[:2])
    with pytest.raises(ValueError):
        seed_summary([])
