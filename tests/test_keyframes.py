"""Directed paths: keyframe files, named formation changes, and identities that stay put."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from cli_helpers import assert_one_line_error, run_cli
from troupe import metrics as M
from troupe.choreography import Choreography
from troupe.data import music_synth
from troupe.errors import TroupeError
from troupe.generate import DanceGenerator
from troupe.keyframes import (Keyframes, facing_degrees, formation_keyframes, keyframe_frames, load_keyframes,
                              parse_keyframes, section_times)

#: The capsule pass keeps bodies apart over hitting a keyframe exactly: in a tight formation a
#: dancer whose arms swing wide is moved off its spot (benchmarks/footwork.py: up to 0.2-0.4 m for
#: a few dancers), while the mean stays a few cm.
TOLERANCE_M = 0.35
MEAN_TOLERANCE_M = 0.03


@pytest.fixture(scope="module")
def gen():
    return DanceGenerator.from_checkpoint()


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("latin", 24.0, seed=1), path)
    return path


def keyframe_errors(dance: Choreography, keys: Keyframes) -> np.ndarray:
    at = keyframe_frames(keys, dance.fps, dance.num_frames)
    return np.linalg.norm(dance.root_trans[:, at][..., [0, 2]] - keys.positions.transpose(1, 0, 2), axis=-1)


@pytest.mark.parametrize("dancers", [8, 64])
def test_dancers_reach_every_keyframe_without_touching(gen, song, dancers):
    keys = formation_keyframes(["line", "circle", "grid"], dancers, [0, 8, 16], 24.0)
    assert len(keys.times) == 5  # line, (hold) line -> circle, (hold) circle -> grid
    dance = gen.generate(song, dancers=dancers, seed=2, keyframes=keys)
    errors = keyframe_errors(dance, keys)
    assert errors.max() < TOLERANCE_M and errors.mean() < MEAN_TOLERANCE_M
    assert M.tif(dance.joints) == 0


def test_dancers_swap_places_and_turn_when_told(gen, song):
    pos = np.array([[-1.5, 0], [1.5, 0], [0, 2.0], [0, -2.0]], np.float32)
    facing = np.array([[0, 0, 0, 0], [90, 90, -90, -90], [180, 180, 180, 180]], np.float64)
    keys = Keyframes(np.array([0.0, 6.0, 12.0]), np.stack([pos, pos[[1, 0, 3, 2]], pos]), facing)
    dance = gen.generate(song, dancers=4, seed=0, keyframes=keys, duration=14)
    assert keyframe_errors(dance, keys).max() < TOLERANCE_M
    assert M.tif(dance.joints) == 0
    at = keyframe_frames(keys, dance.fps, dance.num_frames)
    got = facing_degrees(dance.smpl_poses[:, at, :3])
    assert np.abs((got - facing.T + 180) % 360 - 180).max() < 5.0


def test_identities_stay_put_across_window_boundaries_on_long_music(gen, tmp_path):
    path = tmp_path / "long.wav"
    music_synth.write_wav(music_synth.synthesize("hiphop", 60.0, seed=4), path)
    dance = gen.generate(path, dancers=16, seed=3, formation_name="grid")
    xz = dance.root_trans[..., [0, 2]]
    step = np.linalg.norm(np.diff(xz, axis=1), axis=-1)
    assert step.max() < 0.25  # nobody teleports: under 7.5 m/s at 30 fps
    for f in range(0, dance.num_frames - 1):  # frame to frame, the nearest match of every dancer is itself
        cost = ((xz[:, f, None] - xz[None, :, f + 1]) ** 2).sum(-1)
        _, cols = linear_sum_assignment(cost)
        assert (cols == np.arange(16)).all(), f
    window = gen.cfg.window  # the pose is as continuous at window seams as inside windows
    pose_step = np.abs(np.diff(dance.joints - dance.root_trans[..., None, :], axis=1)).max(axis=(0, 2, 3))
    seams = np.arange(window // 2, dance.num_frames - 1, window // 2)
    assert pose_step[seams].max() < 3 * np.percentile(pose_step, 99)


def test_sections_build_formation_changes(gen, song):
    track = music_synth.synthesize("rock", 36.0, seed=5)
    from troupe import audio

    feats = audio.extract_features(track.wave, track.sr)
    times = section_times(feats.features, feats.fps, every_s=12.0)
    assert times[0] == 0 and 2 <= len(times) <= 5 and all(b > a for a, b in zip(times, times[1:]))
    dance = gen.generate(song, dancers=6, formations=["line", "circle"], every="sections")
    assert dance.num_frames == 24 * 30 and M.tif(dance.joints) == 0


BAD = [
    ({"frames": []}, "expected"),
    ({"keyframes": []}, "expected"),
    ({"keyframes": [{"time": 0}]}, "needs a time and positions"),
    ({"keyframes": [{"time": -1, "positions": [[0, 0]]}]}, "time must be"),
    ({"keyframes": [{"time": 0, "positions": [[0, 0]]}, {"time": 0, "positions": [[1, 0]]}]}, "must increase"),
    ({"keyframes": [{"time": 0, "positions": [[0, 0], [1, 0]]}, {"time": 1, "positions": [[0, 0]]}]}, "same number"),
    ({"keyframes": [{"time": 0, "positions": [[0, 0], [0.1, 0]]}]}, "closer than a body width"),
    ({"keyframes": [{"time": 0, "positions": [[0, 1e9]]}]}, "finite metres"),
    ({"keyframes": [{"time": 0, "positions": [[0, 0]], "facing": [1, 2]}]}, "one finite angle"),
    ({"keyframes": [{"time": 0, "positions": [["a", 0]]}]}, "positions must"),
]


@pytest.mark.parametrize("data,message", BAD)
def test_bad_keyframe_files_say_what_is_wrong(data, message):
    with pytest.raises(TroupeError, match=message):
        parse_keyframes(data)


json_values = st.recursive(st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=4),
                           lambda inner: st.lists(inner, max_size=4) | st.dictionaries(
                               st.sampled_from(["keyframes", "time", "positions", "facing", "x"]), inner, max_size=4),
                           max_leaves=25)


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(value=json_values)
def test_keyframe_reader_on_random_json(tmp_path, value):
    path = tmp_path / "keys.json"
    path.write_text(json.dumps(value))
    try:
        keys = load_keyframes(path)
    except TroupeError as exc:
        assert "\n" not in str(exc)
        return
    assert keys.positions.ndim == 3 and np.isfinite(keys.positions).all()


def test_command_line_keyframes_and_formations(song, tmp_path, capsys):
    keys = {"keyframes": [{"time": 0, "positions": [[-1.5, 0], [1.5, 0]]},
                          {"time": 5, "positions": [[1.5, 0], [-1.5, 0]], "facing": [90, -90]}]}
    (tmp_path / "keys.json").write_text(json.dumps(keys))
    code, out, err = run_cli(["generate", str(song), "--dancers", "2", "--keyframes", str(tmp_path / "keys.json"),
                              "--duration", "8", "--quiet", "--out", str(tmp_path / "a.npz")], capsys)
    assert code == 0, err
    dance = Choreography.load(tmp_path / "a.npz")
    assert keyframe_errors(dance, parse_keyframes(keys)).max() < TOLERANCE_M
    code, _, err = run_cli(["generate", str(song), "--dancers", "3", "--keyframes", str(tmp_path / "keys.json"),
                            "--quiet", "--out", str(tmp_path / "b.npz")], capsys)
    assert code == 2 and "lists 2 dancers but --dancers is 3" in err
    assert_one_line_error(err)
    code, _, err = run_cli(["generate", str(song), "--dancers", "5", "--formations", "circle,line", "--every", "6",
                            "--quiet", "--out", str(tmp_path / "c.npz")], capsys)
    assert code == 0, err
