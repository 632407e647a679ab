"""Usage errors are one line and the command line starts at once (issue #40, items 1 and 7)."""

import subprocess
import sys

import pytest

from troupe.cli.main import main
from troupe.errors import TroupeError

from cli_helpers import assert_one_line_error

HEAVY = ("torch", "lightning", "librosa", "scipy", "matplotlib", "numba", "roma", "imageio_ffmpeg", "uvicorn")


def _usage_error(argv, capsys) -> str:
    with pytest.raises(SystemExit) as info:
        main(argv)
    err = capsys.readouterr().err
    assert info.value.code == 2, err
    lines = err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("troupe: error: ") and "usage:" not in err, err
    return lines[0]


@pytest.mark.parametrize("argv, expect", [
    (["generate", "X", "--dancers", "two", "--out", "x.npz"], "argument --dancers: expected a whole number"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--seed", "-1"],
     "argument --seed: must be between 0 and 4294967295, got -1"),
    (["generate", "X", "--dancers", "2.5", "--out", "x.npz"], "argument --dancers: expected a whole number"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--duration", "0"], "argument --duration"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--duration", "-5"], "argument --duration"),
    (["generate", "X", "--dancers", "2"], "the following arguments are required: --out"),
    (["export", "d.npz", "--format", "fbx", "--out", "x.fbx"], "invalid choice: 'fbx'"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--from", "3"],
     "unrecognized arguments: --from 3 (see 'troupe generate --help')"),
    (["render", "d.npz", "--out", "x.mp4", "--from", "-1"], "argument --from: must be 0 or more"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--engine", "magic"],
     "argument --engine: invalid choice: 'magic'"),
    (["demo", "--engine", "magic"], "argument --engine: invalid choice: 'magic'"),
])
def test_argument_errors_are_one_line_naming_the_subcommands_help(capsys, argv, expect):
    line = _usage_error(argv, capsys)
    assert expect in line and line.endswith(f"(see 'troupe {argv[0]} --help')")


def test_no_command_and_nested_commands_are_one_line_too(capsys):
    assert _usage_error([], capsys) == ("troupe: error: the following arguments are required: COMMAND "
                                        "(see 'troupe --help')")
    assert _usage_error(["nonsense"], capsys).startswith("troupe: error: argument COMMAND: invalid choice")
    assert _usage_error(["plot", "beats", "d.npz"], capsys).endswith("(see 'troupe plot beats --help')")
    assert _usage_error(["plot", "beats", "d.npz", "--out", "y.png", "--bogus"], capsys) == (
        "troupe: error: unrecognized arguments: --bogus (see 'troupe plot beats --help')")
    assert _usage_error(["data", "synth", "--out", "x", "--groups", "0"], capsys).endswith(
        "(see 'troupe data synth --help')")


def test_the_command_line_imports_no_heavy_library():
    """`troupe --help`, `--version`, every `troupe SUB --help` and usage errors need only the parser:
    building it must not import torch, scipy, librosa, matplotlib (4-5 s before)."""
    code = ("import sys, troupe.cli.main; troupe.cli.main.build_parser(); "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"


def test_a_missing_song_is_refused_before_the_model_loads(tmp_path, capsys, monkeypatch):
    from troupe.generate.generator import DanceGenerator

    def never(*args, **kwargs):
        raise AssertionError("the model was loaded before the music path was checked")

    monkeypatch.setattr(DanceGenerator, "from_checkpoint", classmethod(never))
    code = main(["generate", str(tmp_path / "nothere.wav"), "--dancers", "2", "--out", str(tmp_path / "x.npz")])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and "does not exist" in err[0]


def test_the_heartbeat_repeats_a_long_stage_and_stays_quiet_under_a_progress_bar():
    import logging
    import time

    from tqdm import tqdm

    from troupe.cli.main import Heartbeat

    records = []

    class Keep(logging.Handler):
        def emit(self, record):
            records.append(record.getMessage())

    handler = Keep()
    logger = logging.getLogger("troupe")
    logger.addHandler(handler)
    old = logger.level
    logger.setLevel(logging.INFO)
    beat = Heartbeat(every=0.3)
    beat.start(handler)
    try:
        logger.info("loading the model")
        time.sleep(1.6)  # the stage runs long: about one reminder every 0.3-0.55 s (the thread polls 4 times a second)
        said = [r for r in records if r.startswith("... still loading the model")]
        assert 2 <= len(said) <= 7, records
        with tqdm(total=3, disable=False, file=open("/dev/null", "w")) as bar:
            records.clear()
            time.sleep(0.8)
            bar.update(3)
        assert not records  # a progress bar is output enough
    finally:
        beat.stop()
        logger.removeHandler(handler)
        logger.setLevel(old)


# ----------------------------------------------------------------------------- --engine and --database
@pytest.fixture
def no_model(monkeypatch):
    """The model never loads; the options the command would pass to it are kept in the list returned."""
    from troupe.generate.generator import DanceGenerator

    seen = []

    class Stop:
        def generate(self, music, dancers, options=None, **kw):
            seen.append(options)
            raise TroupeError("stopped before the model ran")

    monkeypatch.setattr(DanceGenerator, "from_checkpoint", classmethod(lambda cls, path=None: Stop()))
    return seen


@pytest.fixture
def wav(tmp_path):
    import numpy as np
    import soundfile as sf

    path = tmp_path / "song.wav"  # audible and long enough: the command reads it before the model loads
    sf.write(path, 0.5 * np.sin(np.arange(12000, dtype=np.float32) * 0.3), 8000)
    return path


def test_database_without_engine_match_is_one_line_before_any_file_is_read(tmp_path, capsys, no_model):
    code = main(["generate", str(tmp_path / "nothere.wav"), "--dancers", "2", "--out", str(tmp_path / "x.npz"),
                 "--database", "db.npz"])
    err = capsys.readouterr().err
    assert code == 2 and no_model == []
    assert_one_line_error(err)
    assert "--database is only for --engine match (the engine is neural)" in err


def test_a_missing_database_is_refused_before_the_model_loads(tmp_path, capsys, no_model, wav):
    code = main(["generate", str(wav), "--dancers", "2", "--out", str(tmp_path / "x.npz"), "--engine", "match",
                 "--database", str(tmp_path / "none.npz")])
    err = capsys.readouterr().err
    assert code == 2 and no_model == []
    assert_one_line_error(err)
    assert f"motion database {tmp_path / 'none.npz'} not found" in err


def test_generate_passes_its_flags_as_one_options_object(tmp_path, capsys, no_model, wav):
    db = tmp_path / "db.npz"
    db.write_bytes(b"")
    code = main(["generate", str(wav), "--dancers", "2", "--out", str(tmp_path / "x.npz"), "--engine", "match",
                 "--database", str(db), "--seed", "7", "--no-beat-snap", "--temperature", "0.5", "--quiet"])
    assert code == 2 and "stopped before the model ran" in capsys.readouterr().err
    (opts,) = no_model
    assert (opts.engine, opts.database, opts.seed, opts.beat_snap, opts.temperature, opts.progress) == (
        "match", str(db), 7, False, 0.5, False)
    main(["generate", str(wav), "--dancers", "2", "--out", str(tmp_path / "x.npz")])
    assert no_model[-1].engine == "neural" and no_model[-1].database is None and no_model[-1].beat_snap


def test_generate_help_says_what_each_engine_is(capsys):
    with pytest.raises(SystemExit):
        main(["generate", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "--engine {neural,match}" in out and "neural = the PDVAE decoder" in out
    assert "match = each dancer's motion taken from a database of real motion clips" in out
    assert "--database DB.npz" in out
