import subprocess
import sys

import numpy as np
import pytest

from troupe.cli.main import main
from troupe.outputs.choreography import Choreography

from cli_helpers import assert_one_line_error as _one_line_error
from cli_helpers import run_cli as _run


def test_console_script_help_and_version():
    out = subprocess.run([sys.executable, "-m", "troupe", "--help"], capture_output=True, text=True, check=True)
    assert "data" in out.stdout and "render" in out.stdout
    ver = subprocess.run([sys.executable, "-m", "troupe", "--version"], capture_output=True, text=True, check=True)
    assert ver.stdout.startswith("troupe ")


def test_data_synth_then_render_a_dataset_group(tmp_path, capsys):
    data = tmp_path / "ds"
    code, out, _ = _run(["data", "synth", "--out", str(data), "--groups", "3", "--duration", "4", "--quiet"], capsys)
    assert code == 0 and "wrote 3 groups" in out
    assert len(list((data / "motions_smpl").glob("*.pkl"))) == 3
    video = tmp_path / "v.mp4"
    code, out, _ = _run(["render", str(data), "--out", str(video), "--duration", "1", "--quiet"], capsys)
    assert code == 0 and video.stat().st_size > 1000
    # an existing output is kept unless --overwrite is given
    before = video.read_bytes()
    code, _, err = _run(["render", str(data), "--out", str(video), "--quiet"], capsys)
    assert code == 2 and video.read_bytes() == before
    _one_line_error(err)
    # a dataset folder that already exists is not replaced without asking
    code, _, err = _run(["data", "synth", "--out", str(data), "--groups", "1", "--quiet"], capsys)
    assert code == 2 and "--overwrite" in err
    _one_line_error(err)


def _still_pair(folder, t=12):
    poses = np.zeros((2, t, 72), np.float32)
    trans = np.tile(np.array([[[-0.8, 0.95, 0.0]], [[0.8, 0.95, 0.0]]], np.float32), (1, t, 1))
    return Choreography.from_smpl(poses, trans, fps=30).save(folder / "c.npz")


def test_render_choreography_file(tmp_path, capsys):
    t = 12
    path = _still_pair(tmp_path, t)
    assert Choreography.load(path).joints.shape == (2, t, 24, 3)
    code, _, _ = _run(["render", str(path), "--out", str(tmp_path / "c.mp4"), "--quiet"], capsys)
    assert code == 0 and (tmp_path / "c.mp4").is_file()


@pytest.mark.parametrize("make_input, extra, expect", [
    (lambda p: p / "missing.npz", [], "not found"),
    (lambda p: (p / "junk.npz").write_bytes(b"\x00garbage") and p / "junk.npz", [], "not a readable"),
    (lambda p: p, [], "AIOZ-GDance layout"),
    (lambda p: _still_pair(p), ["--music", "/no/such/song.wav"], "song.wav"),
])
def test_render_user_errors_exit_2_with_one_line(tmp_path, capsys, make_input, extra, expect):
    target = make_input(tmp_path)
    code, _, err = _run(["render", str(target), "--out", str(tmp_path / "x.mp4"), "--quiet", *extra], capsys)
    assert code == 2 and expect in err
    _one_line_error(err)
    assert not (tmp_path / "x.mp4").exists()


def test_argument_errors_exit_2(capsys):
    with pytest.raises(SystemExit) as info:
        main(["data", "synth", "--out", "x", "--groups", "0"])
    assert info.value.code == 2
    assert "must be at least 1" in capsys.readouterr().err


@pytest.mark.parametrize("value", ["1.5", "-0.2", "nan", "all"])
def test_generate_refuses_a_unison_outside_zero_to_one(capsys, value):
    try:  # not a number: argparse's usage error; out of range: the options' own check, both before any file is read
        code = main(["generate", "song.wav", "--dancers", "2", "--out", "x.npz", "--unison", value])
    except SystemExit as info:
        code = info.code
    err = capsys.readouterr().err
    assert code == 2 and "--unison" in err.splitlines()[-1]
