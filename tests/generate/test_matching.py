"""The match engine (troupe.generate.matching) and its database (troupe.generate.motion_db), on the tests'
small synthetic dataset and tiny checkpoint."""

import json
import zipfile

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.cli.main import main
from troupe.data.gdance import load_split
from troupe.errors import TroupeError
from troupe.generate import footlock, matching, motion_db
from troupe.generate.generator import DanceGenerator
from troupe.generate.keyframes import load_keyframes
from troupe.synth import music_synth


@pytest.fixture(scope="module")
def gen(tiny_checkpoint):
    return DanceGenerator.from_checkpoint(tiny_checkpoint)


@pytest.fixture(scope="module")
def database(small_dataset, tiny_checkpoint, tmp_path_factory):
    out = tmp_path_factory.mktemp("db") / "db.npz"
    assert main(["data", "index", str(small_dataset), "--checkpoint", str(tiny_checkpoint), "--out", str(out),
                 "--dancers-per-group", "2", "--quiet"]) == 0
    return out


@pytest.fixture(scope="module")
def db(database, gen):
    return motion_db.load_database(database, gen.model)


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 8.0, seed=3), path)
    return path


def _joints(rot6d, height, xz):
    aa = skeleton.sixd_to_axis_angle(torch.from_numpy(np.ascontiguousarray(rot6d)).reshape(
        *rot6d.shape[:2], skeleton.NUM_JOINTS, 6)).reshape(*rot6d.shape[:2], -1).numpy()
    return skeleton.smpl_to_joints(aa, np.stack((xz[..., 0], height, xz[..., 1]), -1))


def test_database_holds_the_split(db, small_dataset):
    seqs = load_split(small_dataset, "train", progress=False)
    assert db.num_clips == sum(min(2, s.num_dancers) for s in seqs)
    assert len(db.entries) > 0 and np.all(db.entry_of[db.entries] == np.arange(len(db.entries)))
    for name, block in db.blocks.items():
        assert block.shape[0] == len(db.entries) and np.isfinite(block).all(), name


def test_search_picks_the_clip_a_query_describes(db):
    search = matching.Search(db, matching.MatchSettings())
    rng = np.random.default_rng(0)
    for e in rng.choice(len(db.entries), 20, replace=False):
        raw = {k: db.blocks[k][e:e + 1] * db.scales[k] for k in db.blocks}
        query = search.weighted(raw)
        assert search.nearest(query)[0] == e
        other = search.nearest(query, exclude_clip=db.clip_of[db.entries[[e]]])[0]
        assert db.clip_of[db.entries[other]] != db.clip_of[db.entries[e]]  # its clip barred: another one


def test_decay_is_continuous_and_vanishes():
    x0, v0 = np.ones((1, 3), np.float32), np.zeros((1, 3), np.float32)
    off = matching.decay(x0, v0, np.arange(60)[None], halflife=3.0)
    assert np.allclose(off[0, 0], 1.0) and np.abs(off[0, -1]).max() < 1e-3
    assert np.all(np.diff(off[0, :, 0]) <= 1e-6)  # no overshoot from rest


def test_transitions_are_continuous(gen, db, small_dataset):
    seq = load_split(small_dataset, "test", progress=False)[0]
    rot6d, contacts, height, xz = matching.match(gen.model, db, seq.music.features, seq.music.beat_positions,
                                                 seq.root_trans[:, 0, [0, 2]], seed=0,
                                                 settings=matching.MatchSettings(max_run_s=0.3))
    joints = _joints(rot6d, height, xz)
    jump = np.linalg.norm(np.diff(joints, axis=1), axis=-1).max()
    data = seq.joints()
    data_step = np.linalg.norm(np.diff(data, axis=1), axis=-1).max()
    assert jump <= 1.2 * data_step  # jumps every 0.3 s, and no joint moves more in a frame than the data's do
    assert contacts.shape == rot6d.shape[:2] + (4,) and set(np.unique(contacts)) <= {0.0, 1.0}


def test_generate_match_end_to_end(song, database, tiny_checkpoint, tmp_path):
    out = tmp_path / "m.npz"
    assert main(["generate", str(song), "--dancers", "4", "--engine", "match", "--database", str(database),
                 "--checkpoint", str(tiny_checkpoint), "--out", str(out), "--quiet"]) == 0
    with np.load(out, allow_pickle=False) as f:
        joints = f["joints"]
        assert joints.shape[:2] == (4, 8 * 30)
        assert joints[..., 1].min() > -0.02  # feet on the floor
        assert str(f["engine"]) == "match" and str(f["database"]) == database.name


def test_feet_stay_planted_across_jumps(gen, song, database, monkeypatch):
    seen = {}
    real = matching.match

    def spy(*args, **kwargs):
        kwargs["settings"] = matching.MatchSettings(max_run_s=0.3)
        seen["out"] = real(*args, **kwargs)
        return seen["out"]

    monkeypatch.setattr(matching, "match", spy)
    dance = gen.generate(song, dancers=3, seed=1, engine="match", database=str(database), beat_snap=False)
    contacts = seen["out"][1] > 0.5  # (n, t, 4) the clips' planted feet
    feet = dance.joints[:, :, list(skeleton.FOOT_JOINTS)]
    slide = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=1), axis=-1)  # (n, t - 1, 4) m per frame
    held = contacts[:, 1:] & contacts[:, :-1]
    assert held.sum() > 100
    assert np.median(slide[held]) < 0.002 and np.percentile(slide[held], 95) < 0.01
    toes = held[..., 2:] & (feet[:, 1:, 2:, 1] < footlock.RELEASE_LIFT_M)  # planted toes, the data's contact
    assert toes.sum() > 50
    assert slide[..., 2:][toes].max() < 1e-5  # exactly where they were put down, jumps or not
    assert np.abs(feet[:, 1:, 2:, 1][toes]).max() < 1e-5  # on the floor
    np.testing.assert_allclose(dance.joints, skeleton.smpl_to_joints(dance.smpl_poses, dance.root_trans), atol=1e-6)


def test_both_engines_hit_the_keyframes(gen, song, database, tmp_path):
    keys = {"keyframes": [{"time": 0.0, "positions": [[-1, 0], [1, 0]]},
                          {"time": 4.0, "positions": [[-2, 1], [2, 1]]},
                          {"time": 7.5, "positions": [[0, -1], [0, 1]]}]}
    path = tmp_path / "k.json"
    path.write_text(json.dumps(keys))
    places = []
    for engine in ("neural", "match"):
        extra = {"database": str(database)} if engine == "match" else {}
        d = gen.generate(song, dancers=2, seed=0, engine=engine, keyframes=load_keyframes(path, 2), **extra)
        places.append(np.stack([d.root_trans[:, int(round(k["time"] * 30)), [0, 2]] for k in keys["keyframes"]]))
    for p in places:
        assert np.abs(p - np.array([k["positions"] for k in keys["keyframes"]])).max() < 0.05
    assert np.abs(places[0] - places[1]).max() < 0.05


def _rewrite(src, dst, **changes):
    with np.load(src, allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    arrays.update(changes)
    np.savez(dst, **arrays)
    return dst


@pytest.mark.parametrize("kind", ["fingerprint", "version", "truncated", "pickle", "random", "nan", "window"])
def test_bad_databases_are_one_line_errors(kind, database, song, tiny_checkpoint, tmp_path, capsys):
    bad = tmp_path / f"{kind}.npz"
    if kind == "fingerprint":
        _rewrite(database, bad, fingerprint=np.array("0123456789abcdef"))
    elif kind == "version":
        _rewrite(database, bad, version=np.array(99))
    elif kind == "truncated":
        bad.write_bytes(database.read_bytes()[:5000])
    elif kind == "pickle":  # an object array needs pickle to load: never loaded
        _rewrite(database, bad, poses=np.array([{"x": 1}], dtype=object))
    elif kind == "random":
        bad.write_bytes(np.random.default_rng(0).bytes(4000))
    elif kind == "nan":
        with np.load(database, allow_pickle=False) as f:
            root = f["root"].copy()
        root[3, 0] = np.nan
        _rewrite(database, bad, root=root)
    else:
        _rewrite(database, bad, win_start=np.full(1, 10 ** 6))
    code = main(["generate", str(song), "--dancers", "2", "--engine", "match", "--database", str(bad),
                 "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "x.npz"), "--quiet"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and err[0].startswith("troupe: error:"), err
    assert not (tmp_path / "x.npz").exists()


def test_index_refuses_bad_input(small_dataset, tmp_path, capsys):
    assert main(["data", "index", str(tmp_path), "--out", str(tmp_path / "d.npz"), "--quiet"]) == 2
    assert main(["data", "index", str(small_dataset), "--out", str(tmp_path / "d.txt"), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("troupe: error:") for e in err)


def test_beat_phase_on_a_grid():
    phase, period = motion_db.beat_phase(np.array([10.0, 20.0, 30.0]), 40, 30)
    assert np.allclose(phase[[10, 15, 20, 25, 35]], [0.0, 0.5, 0.0, 0.5, 0.5])
    assert np.allclose(period, 10.0)


def test_database_is_plain_arrays(database):
    with zipfile.ZipFile(database) as z:
        assert all(name.endswith(".npy") for name in z.namelist())
    with np.load(database, allow_pickle=False) as f:
        assert all(f[k].dtype != object for k in f.files)


def test_searches_fall_on_the_beats():
    beats = np.array([10.2, 25.0, 40.0, 80.0, 81.0])
    frames = matching.search_frames(beats, 100, most=18)
    assert frames[0] == 0 and all(b in frames for b in (10, 25, 40, 80))
    assert 81 not in frames  # a gap under 3 frames is merged
    gaps = np.diff(frames + [100])
    assert gaps.max() <= 18 and gaps.min() >= 3
