"""Usage errors are one line and the command line starts at once (issue #40, items 1 and 7)."""

import subprocess
import sys

import pytest

from troupe.cli import main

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
    (["generate", "X", "--dancers", "0", "--out", "x.npz"], "argument --dancers: must be at least 1, got 0"),
    (["generate", "X", "--dancers", "-3", "--out", "x.npz"], "argument --dancers: must be at least 1, got -3"),
    (["generate", "X", "--dancers", "2.5", "--out", "x.npz"], "argument --dancers: expected a whole number"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--duration", "0"], "argument --duration"),
    (["generate", "X", "--dancers", "2", "--out", "x.npz", "--duration", "-5"], "argument --duration"),
    (["generate", "X", "--dancers", "2"], "the following arguments are required: --out"),
    (["export", "d.npz", "--format", "fbx", "--out", "x.fbx"], "invalid choice: 'fbx'"),
    (["render", "d.npz", "--out", "x.mp4", "--from", "-1"], "argument --from: must be 0 or more"),
])
def test_argument_errors_are_one_line_naming_the_subcommands_help(capsys, argv, expect):
    line = _usage_error(argv, capsys)
    assert expect in line and line.endswith(f"(see 'troupe {argv[0]} --help')")


def test_no_command_and_nested_commands_are_one_line_too(capsys):
    assert _usage_error([], capsys) == ("troupe: error: the following arguments are required: COMMAND "
                                        "(see 'troupe --help')")
    assert _usage_error(["nonsense"], capsys).startswith("troupe: error: argument COMMAND: invalid choice")
    assert _usage_error(["plot", "beats", "d.npz"], capsys).endswith("(see 'troupe plot beats --help')")
    assert _usage_error(["data", "synth", "--out", "x", "--groups", "0"], capsys).endswith(
        "(see 'troupe data synth --help')")


def test_the_command_line_imports_no_heavy_library():
    """`troupe --help`, `--version`, every `troupe SUB --help` and usage errors need only the parser:
    building it must not import torch, scipy, librosa, matplotlib (4-5 s before)."""
    code = ("import sys, troupe.cli; troupe.cli.build_parser(); "
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "[]"
