"""Bad inputs to every command, in one table (issue #53): each is exit status 2 with one line ``troupe: error:
...`` on stderr, no traceback, no output file left behind, and found before any long work (the model never
loads: every case runs in-process with checkpoint loading made to fail).

Placeholders in a case's arguments: ``{song}`` a 3-s click track, ``{dance}`` a 2-s two-dancer choreography
(60 frames at 30 fps), ``{text}`` a text file named .mp3, ``{short}`` 0.5 s of clicks, ``{silent}`` 2 s of
silence, ``{inputs}`` the folder that holds them and the rest of ``benchmarks/cli_fuzz.py``'s ``make_inputs``
(an empty folder ``empty``, a folder ``folder.npz``, a file ``plain``, an earlier ``old.glb``). Relative
output names land in the test's own empty folder.
"""

import importlib.util
import os
from pathlib import Path

import pytest

from troupe.cli.main import main

from cli_helpers import assert_one_line_error

GEN = ["generate", "{song}", "--dancers", "2"]
BIG = "99999999999999999999"

CASES = [
    # generate: flags' limits, in one wording for either end
    ("generate seed negative", GEN + ["--out", "x.npz", "--seed", "-1"], "--seed: must be between 0 and 4294967295"),
    ("generate seed huge", GEN + ["--out", "x.npz", "--seed", BIG], "--seed: must be between 0 and 4294967295"),
    ("generate no dancers", ["generate", "{song}", "--dancers", "0", "--out", "x.npz"],
     "--dancers must be between 1 and 10000 (raise the limit with --max-dancers), got 0"),
    ("generate 100000 dancers", ["generate", "{song}", "--dancers", "100000", "--out", "x.npz"],
     "--dancers must be between 1 and 10000 (raise the limit with --max-dancers), got 100000"),
    ("generate dancers over own limit", GEN[:3] + ["5", "--max-dancers", "4", "--out", "x.npz"],
     "--dancers must be between 1 and 4"),
    ("generate temperature high", GEN + ["--out", "x.npz", "--temperature", "3.5"],
     "--temperature must be between 0 and 3, got 3.5"),
    ("generate temperature negative", GEN + ["--out", "x.npz", "--temperature", "-1"],
     "--temperature must be between 0 and 3, got -1"),
    ("generate unison", GEN + ["--out", "x.npz", "--unison", "2"], "--unison must be between 0 and 1, got 2"),
    ("generate duration over the limit", GEN + ["--out", "x.npz", "--duration", "5000"],
     "--duration must be between 0 and 1800 s"),
    ("generate batch", GEN + ["--out", "x.npz", "--batch", "0"], "--batch: must be at least 1"),
    # generate: every output path, before the model loads
    ("generate out in /proc", GEN + ["--out", "/proc/x.npz"], "cannot write in folder /proc"),
    ("generate out in /sys", GEN + ["--out", "/sys/x.mp4"], "cannot write in folder /sys"),
    ("generate out inside a file", GEN + ["--out", "{song}/x.npz"], "song.wav is a file, not a folder"),
    ("generate out in a missing folder", GEN + ["--out", "nowhere/x.npz"], "folder nowhere does not exist"),
    ("generate out suffix", GEN + ["--out", "x.txt"], "unknown suffix .txt; give a name ending in one of .npz, .mp4"),
    ("generate out no suffix", GEN + ["--out", "dance"], "no suffix; give a name ending in one of .npz"),
    ("generate out is a folder", GEN + ["--out", "{inputs}/folder.npz"], "folder.npz is a folder"),
    ("generate out exists", GEN + ["--out", "{dance}"], "dance.npz already exists; pass --overwrite"),
    ("generate keep-npz exists", GEN + ["--out", "{inputs}/dance.mp4", "--keep-npz"], "dance.npz already exists"),
    ("generate name too long", GEN + ["--out", "n" * 300 + ".npz"], "is too long"),
    # generate: the music, read before the model loads
    ("generate missing song", ["generate", "{inputs}/none.wav", "--dancers", "2", "--out", "x.npz"], "does not exist"),
    ("generate song is a folder", ["generate", "{inputs}/empty", "--dancers", "2", "--out", "x.npz"], "is a folder"),
    ("generate text as mp3", ["generate", "{text}", "--dancers", "2", "--out", "x.npz"], "is not readable audio"),
    ("generate half a second", ["generate", "{short}", "--dancers", "2", "--out", "x.npz"],
     "the music lasts 0.50 s; give at least 1 s"),
    ("generate silence", ["generate", "{silent}", "--dancers", "2", "--out", "x.npz"], "is silent"),
    ("generate missing database", GEN + ["--out", "x.npz", "--engine", "match", "--database", "none.npz"],
     "motion database none.npz not found"),
    # demo
    ("demo out-dir is a file", ["demo", "--out-dir", "{song}"], "song.wav is a file, not a folder"),
    ("demo out-dir in /proc", ["demo", "--out-dir", "/proc/demo"], "cannot write in folder /proc"),
    ("demo dancers", ["demo", "--dancers", "0", "--out-dir", "d"], "--dancers must be between 1 and 10000, got 0"),
    ("demo seed", ["demo", "--seed", "-5", "--out-dir", "d"], "--seed: must be between 0 and"),
    ("demo duration", ["demo", "--duration", "5000", "--out-dir", "d"], "--duration must be at most 1800 s"),
    # render: by suffix, sizes bounded, the window
    ("render webm", ["render", "{dance}", "--out", "r.webm"], "unknown suffix .webm; give a name ending in .mp4"),
    ("render gif", ["render", "{dance}", "--out", "r.gif"], "unknown suffix .gif; give a name ending in .mp4"),
    ("render avi", ["render", "{dance}", "--out", "r.avi"], "unknown suffix .avi"),
    ("render mkv", ["render", "{dance}", "--out", "r.mkv"], "unknown suffix .mkv"),
    ("render txt", ["render", "{dance}", "--out", "r.txt"], "unknown suffix .txt"),
    ("render out in /sys", ["render", "{dance}", "--out", "/sys/r.mp4"], "cannot write in folder /sys"),
    ("render huge", ["render", "{dance}", "--out", "r.mp4", "--width", "100000", "--height", "100000"],
     "--width must be an even number of pixels from 16 to 4096, got 100000"),
    ("render odd", ["render", "{dance}", "--out", "r.mp4", "--height", "541"], "--height must be an even number"),
    ("render tiny", ["render", "{dance}", "--out", "r.mp4", "--width", "-4"], "--width must be an even number"),
    ("render from past the end", ["render", "{dance}", "--out", "r.mp4", "--from", "1.99"],
     "--from 1.99 s is after the dance's last frame (1.967 s; --from picks the nearest of its 60 frames"),
    ("render missing input", ["render", "{inputs}/none.npz", "--out", "r.mp4"], "none.npz not found"),
    ("render missing music", ["render", "{dance}", "--out", "r.mp4", "--music", "none.wav"], "none.wav not found"),
    # view
    ("view out in /sys", ["view", "{dance}", "--out", "/sys/r.html"], "cannot write in folder /sys"),
    ("view suffix", ["view", "{dance}", "--out", "r.txt"], "give a name ending in one of .html, .htm"),
    ("view from", ["view", "{dance}", "--out", "r.html", "--from", "3"], "after the dance's last frame"),
    # export: the suffix of every format
    ("export gdance txt", ["export", "{dance}", "--format", "gdance", "--out", "r.txt"], "give a name ending in .pkl"),
    ("export gltf bvh", ["export", "{dance}", "--format", "gltf", "--out", "r.bvh"], "give a name ending in .glb"),
    ("export bvh txt", ["export", "{dance}", "--format", "bvh", "--out", "r.txt"], "give a name ending in .bvh"),
    ("export bvh one file no suffix", ["export", "{dance}", "--format", "bvh", "--one-file", "--out", "r"],
     "no suffix; give a name ending in .bvh"),
    ("export bvh in /proc", ["export", "{dance}", "--format", "bvh", "--out", "/proc/r.bvh"],
     "cannot write in folder /proc"),
    ("export bvh folder is a file", ["export", "{dance}", "--format", "bvh", "--out", "{inputs}/plain"],
     "plain is a file, not a folder"),
    ("export gltf exists", ["export", "{dance}", "--format", "gltf", "--out", "{inputs}/old.glb"], "already exists"),
    # plot
    ("plot beats suffix", ["plot", "beats", "{dance}", "--out", "r.jpg"], "give a name ending in .png"),
    ("plot curves in /proc", ["plot", "curves", "{inputs}", "--out", "/proc/x.png"], "cannot write in folder /proc"),
    ("plot phase suffix", ["plot", "phase", "{inputs}", "--out", "x.svg"], "give a name ending in .png"),
    # evaluate, bench
    ("evaluate suffix", ["evaluate", "{inputs}", "--reference", "{inputs}", "--out", "r.csv"],
     "give a name ending in .json"),
    ("evaluate in /proc", ["evaluate", "{inputs}", "--reference", "{inputs}", "--out", "/proc/r.json"],
     "cannot write in folder /proc"),
    ("bench in /proc", ["bench", "--out", "/proc/b.json"], "cannot write in folder /proc"),
    ("bench suffix", ["bench", "--out", "b.txt"], "give a name ending in .json"),
    ("bench dancers", ["bench", "--dancers", "0"], "--dancers: must be at least 1"),
    # data
    ("data synth out is a file", ["data", "synth", "--out", "{song}"], "song.wav is a file, not a folder"),
    ("data synth in /proc", ["data", "synth", "--out", "/proc/ds"], "cannot write in folder /proc"),
    ("data synth missing parent", ["data", "synth", "--out", "no/ds"], "folder no does not exist"),
    ("data synth not empty", ["data", "synth", "--out", "{inputs}"], "is not empty; pass --overwrite"),
    ("data synth seed", ["data", "synth", "--out", "ds", "--seed", "-1"], "--seed: must be between 0 and"),
    ("data build out inside a file", ["data", "build", "--motion", "{inputs}/empty", "--music", "{inputs}/empty",
                                      "--out", "{song}/ds"], "song.wav is a file, not a folder"),
    ("data build seed", ["data", "build", "--motion", ".", "--music", ".", "--out", "ds", "--seed", BIG],
     "--seed: must be between 0 and"),
    ("data index in /sys", ["data", "index", "{inputs}", "--out", "/sys/db.npz"], "cannot write in folder /sys"),
    ("data index suffix", ["data", "index", "{inputs}", "--out", "db.txt"], "give a name ending in .npz"),
    # train, serve
    ("train out is a file", ["train", "--data", "{inputs}", "--out", "{song}"], "song.wav is a file, not a folder"),
    ("train in /proc", ["train", "--data", "{inputs}", "--out", "/proc/run"], "cannot write in folder /proc"),
    ("train seed", ["train", "--data", "{inputs}", "--out", "run", "--seed", "-1"], "--seed: must be between 0"),
    ("serve folder is a file", ["serve", "--folder", "{song}", "--port", "7999"], "song.wav is a file, not a folder"),
    ("serve port", ["serve", "--port", "0"], "--port: must be at least 1"),
]


@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """The placeholders' files, made once by the CLI fuzz's own maker (see the module docstring)."""
    spec = importlib.util.spec_from_file_location("cli_fuzz", Path(__file__).parents[2] / "benchmarks" / "cli_fuzz.py")
    cli_fuzz = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(cli_fuzz)
    folder = tmp_path_factory.mktemp("inputs")
    cli_fuzz.make_inputs(folder, dataset=False)
    return folder


def _tree(folder) -> list[str]:
    return sorted(os.path.relpath(os.path.join(root, name), folder)
                  for root, dirs, files in os.walk(folder) for name in dirs + files)


@pytest.mark.parametrize("argv, expect", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_a_bad_input_is_one_line_exit_2_and_leaves_nothing(inputs, tmp_path, monkeypatch, capsys, argv, expect):
    import troupe.train.checkpoint

    def never(*args, **kwargs):
        raise AssertionError("a model was loaded before the bad input was refused")

    monkeypatch.setattr(troupe.train.checkpoint, "load_checkpoint", never)
    monkeypatch.chdir(tmp_path)
    names = {k: str(inputs / f) for k, f in (("song", "song.wav"), ("dance", "dance.npz"), ("text", "text.mp3"),
                                             ("short", "short.wav"), ("silent", "silent.wav"))}
    argv = [a.format(inputs=inputs, **names) for a in argv]
    before = _tree(inputs)
    try:
        code = main(argv)
    except SystemExit as stop:  # argparse's usage errors
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2, err
    assert_one_line_error(err)
    assert expect in err, err
    assert _tree(tmp_path) == [] and _tree(inputs) == before  # nothing written, nothing replaced


def test_every_command_has_a_bad_input_in_the_table():
    import argparse

    from troupe.cli.main import build_parser

    def commands(parser, prefix=()):
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        if not subs:
            yield " ".join(prefix)
            return
        for name, sub in subs[0].choices.items():
            yield from commands(sub, prefix + (name,))

    tested = {" ".join(argv[:2]) if argv[0] in ("data", "plot") else argv[0] for _, argv, _ in CASES}
    assert set(commands(build_parser())) <= tested


@pytest.mark.parametrize("argv", [["render", "d.npz", "--out", "r.webm"], ["render", "d.npz", "--out", "r.mp4",
                                   "--width", "100000"], ["view", "d.npz", "--out", "r.txt"],
                                  ["plot", "beats", "d.npz", "--out", "b.txt"]])
def test_output_names_are_refused_before_torch_loads(argv, tmp_path):
    """A wrong suffix or size is refused in a fraction of a second: torch (seconds to import) is never loaded."""
    import subprocess
    import sys

    (tmp_path / "d.npz").write_bytes(b"")
    code = ("import sys; from troupe.cli.main import main; rc = main(%r); "
            "print(rc, 'torch' in sys.modules)" % (argv,))
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert out.stdout.split() == ["2", "False"], out.stdout + out.stderr
