"""Hostile input: crafted pickles and checkpoints, random and truncated files, absurd sizes.

Every reader that takes a file from outside must either return a correct result or raise
a one-line TroupeError, never run code from the file, never hang, never raise anything else.
The property tests draw random bytes, cuts and mutations of valid files; the CLI tests check
the exit status, the one-line message and the peak memory of the process.
"""

import io
import json
import os
import pickle
import resource
import subprocess
import sys
import zipfile

import numpy as np
import pytest
import soundfile as sf
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from troupe import skeleton
from troupe.data import bvh as bvh_reader
from troupe.data import gdance, retargeting
from troupe.data.aistpp import read_aist_motion
from troupe.errors import TroupeError
from troupe.music import audio
from troupe.outputs.choreography import Choreography
from troupe.outputs.export.bvh import write_bvh
from troupe.start_positions import load_start_file
from troupe.train.checkpoint import load_checkpoint

from cli_helpers import assert_one_line_error, run_cli

# TROUPE_FUZZ_EXAMPLES=2000 turns these into a long fuzz run with fresh random inputs (benchmarks/fuzz.py
# tallies the outcomes); without it the 40 inputs are the same every run, so a test run passes or fails
# for what changed in the code, not for the inputs it drew (a found case gets its own regression test).
_FUZZ_EXAMPLES = os.environ.get("TROUPE_FUZZ_EXAMPLES")
FUZZ = settings(max_examples=int(_FUZZ_EXAMPLES or "40"), derandomize=_FUZZ_EXAMPLES is None, deadline=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
MAGICS = [b"", b"RIFF", b"RIFF\x24\x00\x00\x00WAVEfmt ", b"ID3\x03\x00", b"\xff\xfb", b"OggS", b"fLaC",
          b"\x80\x04", b"\x80\x02}q\x00", b"PK\x03\x04", b"HIERARCHY\nROOT "]


def payload_pickle(target) -> bytes:
    """A pickle that, loaded by plain ``pickle.load``, writes the file ``target``."""

    class Evil:
        def __reduce__(self):
            return (exec, (f"open({str(target)!r}, 'w').write('pwned')",))

    return pickle.dumps({"smpl_poses": np.zeros((1, 2, 72), np.float32), "root_trans": Evil()})


def expect_clean(call):
    """Run ``call``; a TroupeError must be one line. Returns the result or None."""
    try:
        return call()
    except TroupeError as err:
        assert "\n" not in str(err) and str(err)
        return None


def mutate(data: bytes, cut: int, flips: list[tuple[int, int]]) -> bytes:
    """``data`` cut to ``cut`` bytes with some bytes replaced."""
    out = bytearray(data[: max(0, min(cut, len(data)))])
    for pos, value in flips:
        if out:
            out[pos % len(out)] = value
    return bytes(out)


mutations = st.tuples(st.integers(0, 1 << 20), st.lists(st.tuples(st.integers(0, 1 << 20), st.integers(0, 255)),
                                                         max_size=8))


# ----------------------------------------------------------------------------- code in files
def test_dataset_pickle_with_a_payload_is_refused_and_runs_nothing(tmp_path):
    target = tmp_path / "pwned.txt"
    for reader, name in ((gdance.read_motion, "group.pkl"), (read_aist_motion, "gBR_sBM_cAll_d04_mBR0_ch01.pkl")):
        path = tmp_path / name
        path.write_bytes(payload_pickle(target))
        with pytest.raises(TroupeError, match="refusing to load"):
            reader(path)
    assert not target.exists()
    pickle.loads(path.read_bytes())  # the same file does run code under plain pickle: the test is real
    assert target.read_text() == "pwned"


def test_checkpoint_with_a_payload_is_refused_and_runs_nothing(tmp_path, capsys):
    target = tmp_path / "pwned.txt"

    class Evil:
        def __reduce__(self):
            return (exec, (f"open({str(target)!r}, 'w').write('pwned')",))

    ckpt = tmp_path / "evil.ckpt"
    torch.save({"state_dict": {}, "config": Evil()}, ckpt)
    with pytest.raises(TroupeError):
        load_checkpoint(ckpt)
    song = tmp_path / "song.wav"
    sf.write(song, 0.3 * np.sin(np.linspace(0, 2000, 16000 * 2)).astype(np.float32), 16000)
    code, _, err = run_cli(["generate", str(song), "--dancers", "2", "--checkpoint", str(ckpt),
                            "--out", str(tmp_path / "d.npz"), "--quiet"], capsys)
    assert code == 2
    assert_one_line_error(err)
    assert not target.exists() and not (tmp_path / "d.npz").exists()


# ----------------------------------------------------------------------------- audio
@pytest.fixture(scope="module")
def audio_files(tmp_path_factory):
    """A 3 s click track in every format troupe reads: {suffix: bytes}."""
    folder = tmp_path_factory.mktemp("audio")
    sr = 22050
    wave = np.zeros(sr * 3, np.float32)
    for k in range(6):
        wave[k * sr // 2: k * sr // 2 + 200] = 0.8
    out = {}
    for suffix, fmt in ((".wav", "WAV"), (".flac", "FLAC"), (".ogg", "OGG"), (".mp3", "MP3")):
        path = folder / f"click{suffix}"
        sf.write(path, wave, sr, format=fmt)
        out[suffix] = path.read_bytes()
    return out


def check_audio(path):
    result = expect_clean(lambda: audio.load_audio(path))
    if result is not None:
        wave, sr = result
        assert wave.ndim == 1 and wave.size > 0 and np.isfinite(wave).all() and sr >= 4000


@FUZZ
@given(magic=st.sampled_from(MAGICS), body=st.binary(max_size=4096), suffix=st.sampled_from([".wav", ".mp3", ".ogg"]))
def test_audio_loader_on_random_bytes(tmp_path, magic, body, suffix):
    path = tmp_path / f"x{suffix}"
    path.write_bytes(magic + body)
    check_audio(path)


@FUZZ
@given(suffix=st.sampled_from([".wav", ".flac", ".ogg", ".mp3"]), mutation=mutations)
def test_audio_loader_on_cut_and_damaged_files(tmp_path, audio_files, suffix, mutation):
    path = tmp_path / f"x{suffix}"
    path.write_bytes(mutate(audio_files[suffix], *mutation))
    check_audio(path)


def test_ten_hour_file_is_refused_before_decoding(tmp_path):
    path = tmp_path / "ten_hours.wav"
    sr, seconds = 8000, 36_000
    with sf.SoundFile(path, "w", samplerate=sr, channels=1, subtype="PCM_16") as f:
        f.write(np.full(sr, 0.5, np.float32))
    data = bytearray(path.read_bytes())
    size = sr * seconds * 2  # patch the header to ten hours and extend the file sparsely
    data[4:8] = (36 + size).to_bytes(4, "little")
    data[40:44] = size.to_bytes(4, "little")
    path.write_bytes(bytes(data))
    with open(path, "r+b") as fh:
        fh.truncate(44 + size)
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with pytest.raises(TroupeError, match="over the limit of 1800 s"):
        audio.load_audio(path)
    wave, _ = audio.load_audio(path, duration=2.0)  # a part of it is fine
    assert wave.shape == (2 * sr,)
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0 < 200_000  # kB: nothing like 576 MB decoded
    with pytest.raises(TroupeError, match="over the limit of 30 s"):
        audio.load_audio(path, max_seconds=30)


@pytest.mark.parametrize("sr", [1, 8, 3999])
def test_absurd_sample_rates_are_refused(tmp_path, sr):
    path = tmp_path / "low.wav"
    sf.write(path, np.random.default_rng(0).uniform(-0.5, 0.5, max(sr * 10, 10)).astype(np.float32), sr)
    with pytest.raises(TroupeError, match="at least 4000 Hz"):
        audio.load_audio(path)


# ----------------------------------------------------------------------------- dataset readers
@pytest.fixture(scope="module")
def motion_pickle():
    rng = np.random.default_rng(0)
    return pickle.dumps({"smpl_poses": rng.normal(0, 0.2, (2, 30, 72)).astype(np.float32),
                         "root_trans": rng.normal(0, 1, (2, 30, 3)).astype(np.float32)}, protocol=4)


def check_motion(path):
    result = expect_clean(lambda: gdance.read_motion(path))
    if result is not None:
        poses, trans, _ = result
        assert poses.ndim == 3 and poses.shape[-1] == 72 and trans.shape == poses.shape[:2] + (3,)
        assert np.isfinite(poses).all() and np.isfinite(trans).all()


@FUZZ
@given(magic=st.sampled_from(MAGICS), body=st.binary(max_size=2048))
def test_motion_reader_on_random_bytes(tmp_path, magic, body):
    path = tmp_path / "m.pkl"
    path.write_bytes(magic + body)
    check_motion(path)


@FUZZ
@given(mutation=mutations)
def test_motion_reader_on_cut_and_damaged_pickles(tmp_path, motion_pickle, mutation):
    path = tmp_path / "m.pkl"
    path.write_bytes(mutate(motion_pickle, *mutation))
    check_motion(path)


plain = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
                     lambda inner: st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=5), inner,
                                                                                 max_size=4), max_leaves=12)
shapes = st.lists(st.integers(0, 80), min_size=0, max_size=4).map(tuple)
weird = st.sampled_from([np.nan, np.inf, -np.inf, 1e38, 0.0])


@FUZZ
@given(poses_shape=shapes, trans_shape=shapes, fill=weird, extra=plain, use_69=st.booleans())
def test_motion_reader_on_wrong_shapes_and_values(tmp_path, poses_shape, trans_shape, fill, extra, use_69):
    data = {"smpl_poses": np.full(poses_shape, fill, np.float32), "root_trans": np.zeros(trans_shape, np.float32),
            "meta": extra}
    if use_69:
        data["smpl_orients"] = np.zeros(poses_shape[:-1] + (3,), np.float32)
    path = tmp_path / "m.pkl"
    path.write_bytes(pickle.dumps(data))
    check_motion(path)
    path.write_bytes(pickle.dumps(extra))  # not even a dict
    check_motion(path)


@FUZZ
@given(mutation=mutations)
def test_aist_reader_on_damaged_pickles(tmp_path, mutation):
    rng = np.random.default_rng(1)
    good = pickle.dumps({"smpl_poses": rng.normal(0, 0.2, (60, 72)), "smpl_trans": rng.normal(0, 50, (60, 3)),
                         "smpl_scaling": np.array([90.0])})
    path = tmp_path / "gBR_sBM_cAll_d04_mBR0_ch01.pkl"
    path.write_bytes(mutate(good, *mutation))
    result = expect_clean(lambda: read_aist_motion(path))
    if result is not None:
        poses, trans = result
        assert poses.shape[-1] == 72 and np.isfinite(poses).all() and np.isfinite(trans).all()


# ----------------------------------------------------------------------------- BVH
@pytest.fixture(scope="module")
def bvh_text(tmp_path_factory):
    rng = np.random.default_rng(2)
    poses = rng.normal(0, 0.2, (1, 20, 72)).astype(np.float32)
    trans = np.tile(np.array([0, 0.95, 0], np.float32), (1, 20, 1))
    chor = Choreography(poses, trans, skeleton.smpl_to_joints(poses, trans), 30, {})
    folder = tmp_path_factory.mktemp("bvh")
    write_bvh(chor, folder / "d.bvh")
    (path,) = folder.glob("*.bvh")
    return path.read_text()


def check_bvh(text):
    parsed = expect_clean(lambda: bvh_reader.parse_bvh(text, "x.bvh"))
    if parsed is not None:
        assert parsed.num_frames >= 1
        moved = expect_clean(lambda: retargeting.retarget(parsed))
        if moved is not None:
            assert np.isfinite(moved.smpl_poses).all() and np.isfinite(moved.root_trans).all()


@FUZZ
@given(text=st.text(max_size=2000), magic=st.sampled_from(["", "HIERARCHY\n", "HIERARCHY\nROOT Hips\n{\n"]))
def test_bvh_reader_on_random_text(magic, text):
    check_bvh(magic + text)


@FUZZ
@given(cut=st.integers(0, 200_000), edits=st.lists(st.tuples(st.integers(0, 1 << 20),
                                                           st.sampled_from(["nan", "inf", "-1", "0", "}", "{", "1e308",
                                                                            "Frames:", "ROOT", "CHANNELS 9", "x"])),
                                                 max_size=6))
def test_bvh_reader_on_cut_and_edited_files(bvh_text, cut, edits):
    tokens = bvh_text[:cut].split(" ")
    for pos, word in edits:
        tokens[pos % len(tokens)] = word
    check_bvh(" ".join(tokens))


def test_bvh_huge_but_finite_root_position_is_refused_not_turned_into_inf(bvh_text):
    """Found by the fuzz test above: 1e308 in a channel parses (finite in float64) but the root,
    scaled and cast to float32, became inf."""
    head, motion = bvh_text.split("Frame Time:", 1)
    lines = motion.split("\n")
    lines[1] = "1e308 " + lines[1].split(" ", 1)[1]  # frame 0's root x
    bvh = bvh_reader.parse_bvh(head + "Frame Time:" + "\n".join(lines), "x.bvh")
    with pytest.raises(TroupeError, match="corrupt") as err:
        retargeting.retarget(bvh)
    assert "\n" not in str(err.value)


@pytest.mark.parametrize("edit", [("CHANNELS 6", "CHANNELS nan"), ("CHANNELS 6", "CHANNELS inf"),
                                  ("CHANNELS 6", "CHANNELS 6.5"), ("OFFSET 0.000000", "OFFSET nan")])
def test_bvh_non_finite_or_fractional_header_numbers(bvh_text, edit):
    """Found by the fuzz test above: a CHANNELS count of nan or inf crashed int()."""
    with pytest.raises(TroupeError, match="CHANNELS count|OFFSET"):
        bvh_reader.parse_bvh(bvh_text.replace(*edit, 1), "x.bvh")


@pytest.mark.parametrize("frames", ["0", "-5", "99999999999", "1e9", "nan"])
def test_bvh_absurd_frame_counts(bvh_text, frames):
    text = bvh_text.replace("Frames: 20", f"Frames: {frames}")
    with pytest.raises(TroupeError):
        bvh_reader.parse_bvh(text, "x.bvh")


# ----------------------------------------------------------------------------- --start JSON
json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4),
                           lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=3), inner,
                                                                                       max_size=3), max_leaves=20)


@FUZZ
@given(value=json_values, dancers=st.one_of(st.none(), st.integers(1, 5)))
def test_start_file_on_random_json(tmp_path, value, dancers):
    path = tmp_path / "start.json"
    path.write_text(json.dumps(value))
    pos = expect_clean(lambda: load_start_file(path, dancers))
    if pos is not None:
        assert pos.ndim == 2 and pos.shape[1] == 2 and np.isfinite(pos).all()
        assert dancers is None or len(pos) == dancers


@FUZZ
@given(body=st.binary(max_size=500))
def test_start_file_on_random_bytes(tmp_path, body):
    path = tmp_path / "start.json"
    path.write_bytes(body)
    expect_clean(lambda: load_start_file(path))


# ----------------------------------------------------------------------------- choreography / checkpoint files
@FUZZ
@given(magic=st.sampled_from(MAGICS), body=st.binary(max_size=2048))
def test_choreography_and_checkpoint_readers_on_random_bytes(tmp_path, magic, body):
    path = tmp_path / "x.npz"
    path.write_bytes(magic + body)
    expect_clean(lambda: Choreography.load(path))
    expect_clean(lambda: load_checkpoint(path))


@FUZZ
@given(arrays=st.dictionaries(st.sampled_from(["smpl_poses", "root_trans", "joints", "fps", "seed"]),
                              st.tuples(shapes, weird), min_size=0, max_size=5))
def test_choreography_reader_on_wrong_arrays(tmp_path, arrays):
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name, (shape, fill) in arrays.items():
            arr = io.BytesIO()
            np.save(arr, np.full(shape, fill, np.float32))
            zf.writestr(f"{name}.npy", arr.getvalue())
    path = tmp_path / "x.npz"
    path.write_bytes(buf.getvalue())
    chor = expect_clean(lambda: Choreography.load(path))
    if chor is not None:
        assert chor.fps > 0 and np.isfinite(chor.joints).all()


# ----------------------------------------------------------------------------- the command line
HOSTILE = [
    ("random bytes as music", ["generate", "{noise}", "--dancers", "2"]),
    ("a damaged mp3 (its decoder prints notes)", ["generate", "{bad_mp3}", "--dancers", "2"]),
    ("a million dancers", ["generate", "{song}", "--dancers", "1000000"]),
    ("a ten-year duration", ["generate", "{song}", "--dancers", "2", "--duration", "3e8"]),
    ("a start file with NaN", ["generate", "{song}", "--dancers", "2", "--start", "{nan_start}"]),
    ("a start file with a million dancers", ["generate", "{song}", "--dancers", "3", "--start", "{big_start}"]),
    ("a pickle as a checkpoint", ["generate", "{song}", "--dancers", "2", "--checkpoint", "{noise}"]),
    ("random bytes as a choreography", ["render", "{noise}", "--out", "{out}.mp4"]),
    ("random bytes as BVH for a dataset", ["data", "build", "--motion", "{bvh_dir}", "--music", "{song}", "--out", "{out}"]),
]


@pytest.mark.parametrize("case", HOSTILE, ids=[c[0] for c in HOSTILE])
def test_hostile_command_lines_fail_cleanly_in_bounded_memory(tmp_path, case):
    noise = tmp_path / "noise.wav"
    noise.write_bytes(b"RIFF" + np.random.default_rng(0).bytes(5000))
    song = tmp_path / "song.wav"
    sf.write(song, 0.3 * np.sin(np.linspace(0, 3000, 16000 * 3)).astype(np.float32), 16000)
    sf.write(tmp_path / "ok.mp3", np.sin(np.linspace(0, 3000, 16000 * 2)).astype(np.float32), 16000, format="MP3")
    good = (tmp_path / "ok.mp3").read_bytes()
    (tmp_path / "bad.mp3").write_bytes(good[:400] + bytes(2000) + good[400:800])
    (tmp_path / "ok.mp3").unlink()
    (tmp_path / "nan.json").write_text("[[0, 0], [NaN, 1]]")
    (tmp_path / "big.json").write_text(json.dumps([[i, 0] for i in range(1_000_000)]))
    bvh_dir = tmp_path / "mocap"
    bvh_dir.mkdir()
    (bvh_dir / "a.bvh").write_bytes(np.random.default_rng(1).bytes(3000))
    names = {"noise": noise, "song": song, "bad_mp3": tmp_path / "bad.mp3", "nan_start": tmp_path / "nan.json", "big_start": tmp_path / "big.json",
             "out": tmp_path / "out", "bvh_dir": bvh_dir}
    argv = [a.format(**names) for a in case[1]]
    if argv[0] == "generate":
        argv += ["--out", str(tmp_path / "d.npz")]
    before = set(tmp_path.rglob("*"))
    script = "import sys, resource; from troupe.cli.main import main; code = main(sys.argv[1:]); " \
             "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss, file=sys.stderr); sys.exit(code)"
    proc = subprocess.run([sys.executable, "-c", script, *argv, "--quiet"] if argv[0] == "generate"
                          else [sys.executable, "-c", script, *argv], capture_output=True, text=True, timeout=180)
    assert proc.returncode == 2, proc.stderr
    *message, rss_kb = proc.stderr.strip().splitlines()
    assert_one_line_error("\n".join(message))
    assert int(rss_kb) < 3_000_000  # kB
    assert set(tmp_path.rglob("*")) == before  # no half-written output


# ----------------------------------------------------------------------------- nothing is overwritten unasked
@pytest.fixture(scope="module")
def inputs(tmp_path_factory, small_dataset):
    folder = tmp_path_factory.mktemp("inputs")
    rng = np.random.default_rng(3)
    poses = rng.normal(0, 0.1, (2, 30, 72)).astype(np.float32)
    trans = np.tile(np.array([0, 0.95, 0], np.float32), (2, 30, 1))
    trans[1, :, 0] = 1.5
    Choreography(poses, trans, skeleton.smpl_to_joints(poses, trans), 30, {}).save(folder / "dance.npz")
    (folder / "music").mkdir()
    song = folder / "music" / "song.wav"
    sf.write(song, 0.3 * np.sin(np.linspace(0, 3000, 16000 * 3)).astype(np.float32), 16000)
    mocap = folder / "mocap"
    mocap.mkdir()
    chor = Choreography.load(folder / "dance.npz")
    write_bvh(Choreography(chor.smpl_poses[:1], chor.root_trans[:1], chor.joints[:1], 30, {}), mocap / "a.bvh")
    return {"dance": folder / "dance.npz", "song": song, "music": folder / "music", "mocap": mocap,
            "data": small_dataset}


OUTPUT_COMMANDS = [
    ("generate", ["generate", "{song}", "--dancers", "2", "--checkpoint", "{ckpt}", "--quiet", "--out"], "x.npz"),
    ("demo", ["demo", "--checkpoint", "{ckpt}", "--duration", "3", "--quiet", "--out-dir"], "demo/demo.mp4"),
    ("render", ["render", "{dance}", "--quiet", "--out"], "x.mp4"),
    ("export bvh", ["export", "{dance}", "--format", "bvh", "--one-file", "--out"], "x.bvh"),
    ("export gltf", ["export", "{dance}", "--format", "gltf", "--out"], "x.glb"),
    ("export gdance", ["export", "{dance}", "--format", "gdance", "--out"], "x.pkl"),
    ("view", ["view", "{dance}", "--out"], "x.html"),
    ("plot phase", ["plot", "phase", "{data}", "--checkpoint", "{ckpt}", "--out"], "x.png"),
    ("evaluate", ["evaluate", "{data}", "--reference", "{data}", "--no-floor", "--quiet", "--out"], "x.json"),
    ("bench", ["bench", "--checkpoint", "{ckpt}", "--dancers", "1", "--seconds", "1", "--out"], "x.json"),
    ("data synth", ["data", "synth", "--groups", "2", "--out"], "ds/keep.txt"),
    ("data build", ["data", "build", "--motion", "{mocap}", "--music", "{music}", "--quiet", "--out"], "ds/keep.txt"),
    ("train", ["train", "--data", "{data}", "--max-steps", "1", "--quiet", "--out"], "run/keep.txt"),
]


@pytest.mark.parametrize("case", OUTPUT_COMMANDS, ids=[c[0] for c in OUTPUT_COMMANDS])
def test_no_command_overwrites_an_existing_output_without_overwrite(tmp_path, capsys, inputs, tiny_checkpoint, case):
    _, argv, target = case
    existing = tmp_path / target
    existing.parent.mkdir(parents=True, exist_ok=True)
    existing.write_text("the user's work")
    out = existing if existing.parent == tmp_path else existing.parent
    names = {k: str(v) for k, v in inputs.items()} | {"ckpt": str(tiny_checkpoint)}
    code, _, err = run_cli([a.format(**names) for a in argv] + [str(out)], capsys)
    assert code == 2, err
    assert_one_line_error(err)
    assert "overwrite" in err
    assert existing.read_text() == "the user's work"
    assert sorted(p.name for p in tmp_path.rglob("*")) == sorted(p.name for p in (existing, *existing.parents)
                                                                  if tmp_path in p.parents)


def test_a_kill_mid_write_leaves_the_old_file(tmp_path):
    """SIGKILL a video render while it writes; the old output is still there, whole."""
    import signal
    import time

    rng = np.random.default_rng(4)
    poses = rng.normal(0, 0.1, (3, 600, 72)).astype(np.float32)
    trans = np.tile(np.array([0, 0.95, 0], np.float32), (3, 600, 1))
    trans[:, :, 0] = np.arange(3)[:, None] * 1.5
    Choreography(poses, trans, skeleton.smpl_to_joints(poses, trans), 30, {}).save(tmp_path / "d.npz")
    out = tmp_path / "d.mp4"
    out.write_bytes(b"the old video")
    proc = subprocess.Popen([sys.executable, "-m", "troupe", "render", str(tmp_path / "d.npz"), "--out", str(out),
                             "--overwrite", "--quiet"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    try:
        while time.time() < deadline and proc.poll() is None:
            partial = [p for p in tmp_path.glob(".d.mp4.*") if p.stat().st_size > 0]
            if partial:
                break
            time.sleep(0.05)
        else:
            pytest.fail("the render never started writing")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    assert out.read_bytes() == b"the old video"
