"""Directed paths: keyframe files, named formation changes, and identities that stay put."""

import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.optimize import linear_sum_assignment

from troupe import metrics as M
from troupe.constants import FORMATION_SPEED, MAX_TRAVEL_SPEED
from troupe.errors import TroupeError
from troupe.generate.generator import DanceGenerator
from troupe.generate.options import GenerateOptions
from troupe.generate.keyframes import (
    Keyframes,
    facing_degrees,
    follow_paths,
    formation_keyframes,
    formation_times,
    keyframe_frames,
    load_keyframes,
    parse_keyframes,
    section_times,
)
from troupe.metrics import motion
from troupe.outputs.choreography import Choreography
from troupe.synth import music_synth

from cli_helpers import assert_one_line_error, run_cli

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


#: The formations of the keyframe tests, per group size: a line of 64 dancers is 63 m long, too far
#: from any circle to walk to in 8 s.
SEQUENCES = {8: ["line", "circle", "grid"], 64: ["grid", "random", "grid"]}


@pytest.mark.parametrize("dancers", [8, 64])
def test_dancers_reach_every_keyframe_without_touching(gen, song, dancers):
    keys = formation_keyframes(SEQUENCES[dancers], dancers, [0, 8, 16], 24.0)
    assert len(keys.times) == 5  # first, (hold) first -> second, (hold) second -> third
    dance = gen.generate(song, dancers=dancers, seed=2, keyframes=keys)
    errors = keyframe_errors(dance, keys)
    assert errors.max() < TOLERANCE_M and errors.mean() < MEAN_TOLERANCE_M
    assert M.tif(dance.joints) == 0
    assert motion.clip_stats(dance.joints, motion.root_rotations(dance.smpl_poses), dance.root_trans,
                             dance.fps)["max_1s_speed"] <= 1.5


def test_formation_moves_are_walked_and_wait_when_too_far():
    """A formation change takes what its farthest dancer needs at FORMATION_SPEED: a short one
    still ends at its change time, a long one starts when the last has arrived and arrives late,
    and one that cannot arrive before the end is left out."""
    keys = formation_keyframes(["line", "circle", "grid"], 8, [0, 8, 16], 24.0)
    np.testing.assert_allclose(keys.times[[2, 4]], [8.0, 16.0])  # on time
    speed = np.linalg.norm(np.diff(keys.positions, axis=0), axis=-1).max(1) / np.diff(keys.times)
    assert speed.max() <= FORMATION_SPEED + 1e-6
    far = formation_keyframes(["line", "circle", "grid"], 20, [0, 8, 16], 24.0)
    assert far.times[1] > 8.0 and far.times[1] == pytest.approx(
        np.linalg.norm(far.positions[1] - far.positions[0], axis=-1).max() / FORMATION_SPEED)
    assert far.times[-1] > 16.0  # the next move waited for the first to arrive
    none = formation_keyframes(["line", "circle"], 64, [0, 8], 24.0)  # 32 m to walk: after the end
    assert len(none.times) == 1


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
    from troupe.music import audio

    feats = audio.extract_features(track.wave, track.sr)
    times = section_times(feats.features, feats.fps, every_s=12.0)
    assert times[0] == 0 and 2 <= len(times) <= 5 and all(b > a for a, b in zip(times, times[1:]))
    dance = gen.generate(song, dancers=6, formations=["line", "circle"], every="sections")
    assert dance.num_frames == 24 * 30 and M.tif(dance.joints) == 0


def test_formation_times_are_shown_and_misuse_refused_or_warned(song, caplog):
    """formation_times names each change in one stage line; changes that cannot happen are refused,
    changes that change nothing are warned about in one line."""
    from troupe.music.feature_cache import cached_music_features

    feats = cached_music_features(song, fps=30)
    caplog.set_level("INFO", logger="troupe")
    times = formation_times(("line", "circle"), "sections", feats.features, 30, 5)
    assert times == section_times(feats.features, 30) and len(times) >= 2
    said = [r.getMessage() for r in caplog.records if r.levelname == "INFO"]
    assert said == ["formations at the music's section changes: " + ", ".join(
        f"{('line', 'circle')[i % 2]} at {t:.1f} s" for i, t in enumerate(times))]
    caplog.clear()
    assert formation_times(("grid",), 10.0, feats.features, 30, 5) == [0.0, 10.0, 20.0]
    assert [r.getMessage() for r in caplog.records] == [
        "--formations grid names one formation, so the changes change nothing; name two or more, e.g. --formations "
        "grid,circle", "formations every 10 s: grid at 0.0 s, grid at 10.0 s, grid at 20.0 s"]
    caplog.clear()
    formation_times(("line", "circle"), 8.0, feats.features, 30, 1)
    assert "with one dancer" in caplog.records[0].getMessage() and caplog.records[0].levelname == "WARNING"
    caplog.clear()
    formation_times(("random",), 8.0, feats.features, 30, 4)  # random: a new draw each time
    assert [r.levelname for r in caplog.records] == ["INFO"]
    with pytest.raises(TroupeError, match=r"^--formations would change every 30 s, so never in the 24.0-s dance"):
        GenerateOptions(formations=("line", "circle"), every=30.0).check_changes(len(feats.features) / 30)
    with pytest.raises(TroupeError, match=r"^--every sections: no section change found in the 10.0-s dance"):
        formation_times(("line", "circle"), "sections", feats.features[:300], 30, 4)


def test_formation_misuse_is_refused_on_the_command_line(song, tmp_path, capsys, monkeypatch):
    """Options that cannot act: one line, exit 2; known from the options alone, before the model loads."""
    def no_model(*args, **kwargs):
        raise AssertionError("the model was loaded")

    base = ["generate", str(song), "--dancers", "3", "--quiet", "--out", str(tmp_path / "x.npz")]
    with monkeypatch.context() as m:
        m.setattr(DanceGenerator, "from_checkpoint", no_model)
        for extra, message in ((["--every", "sections"], "--every sections acts only with --formations"),
                               (["--formation", "line", "--every", "4"], "--every 4 acts only with --formations"),
                               (["--formations", "line,circle", "--every", "100", "--duration", "20"],
                                "never in the 20.0-s dance")):
            code, _, err = run_cli(base + extra, capsys)
            assert code == 2 and message in err, (extra, err)
            assert_one_line_error(err)
    # known from the music: before the model runs
    code, _, err = run_cli(base + ["--formations", "line,circle", "--every", "100"], capsys)
    assert code == 2 and "--formations would change every 100 s, so never in the 24.0-s dance" in err
    assert_one_line_error(err)
    assert not (tmp_path / "x.npz").exists()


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


def two_keys(second_time, second_positions, first=((0.0, 0.0), (2.0, 0.0))):
    return {"keyframes": [{"time": 0, "positions": [list(p) for p in first]},
                          {"time": second_time, "positions": [list(p) for p in second_positions]}]}


def test_keyframes_faster_than_a_dancer_are_refused_naming_dancer_time_and_speed():
    with pytest.raises(TroupeError) as info:
        parse_keyframes(two_keys(1, [(50, 0), (2, 0)]), source="keys.json")
    message = str(info.value)
    assert message.startswith("keys.json: dancer 0 ") and "(at 1 s)" in message and "50.0 m/s" in message
    assert f"at most {MAX_TRAVEL_SPEED:g} m/s" in message and "\n" not in message
    # the fastest dancer of the first keyframe out of reach is named; the distance is straight-line (3-4-5)
    def later(time):
        hold = two_keys(2, [(0, 0), (2, 0)])["keyframes"]
        return {"keyframes": [*hold, {"time": time, "positions": [[0, 0], [5, 4]]}]}

    parse_keyframes(later(4))  # 5 m in 2 s
    with pytest.raises(TroupeError, match=r"dancer 1 would need 3\.3 m/s to reach keyframe 2 \(at 3\.5 s\)"):
        parse_keyframes(later(3.5))  # 5 m in 1.5 s
    # just under the limit is accepted, just over is not
    below, above = 0.98 * MAX_TRAVEL_SPEED, 1.02 * MAX_TRAVEL_SPEED
    parse_keyframes(two_keys(2, [(2 * below, 0), (2, 0)]))
    with pytest.raises(TroupeError, match="dancer 0 would need"):
        parse_keyframes(two_keys(2, [(2 * above, 0), (2, 0)]))


def test_keyframes_after_the_end_of_the_dance_are_refused():
    keys = parse_keyframes(two_keys(500, [(1, 0), (3, 0)]), source="late.json")
    with pytest.raises(TroupeError) as info:
        follow_paths(np.zeros((2, 300, 2), np.float32), keys, 30)
    assert str(info.value) == ("late.json: keyframe 1 is at 500 s, after the end of the dance (10.0 s long: the "
                               "music, or --duration); keyframes must fall within it")
    at_end = parse_keyframes(two_keys(10, [(1, 0), (3, 0)]))  # a keyframe at the very end is the last frame
    assert np.allclose(follow_paths(np.zeros((2, 300, 2), np.float32), at_end, 30)[:, -1], [[1, 0], [3, 0]])


def test_command_line_refuses_impossible_keyframes_in_one_line(song, tmp_path, capsys, monkeypatch):
    from troupe.generate.generator import DanceGenerator

    def never(*args, **kwargs):
        raise AssertionError("the model ran before the keyframes were checked")

    monkeypatch.setattr(DanceGenerator, "_dance", never)  # both are refused before any dancing
    for name, keys, words in [("fast", two_keys(1, [(50, 0), (2, 0)]), ("dancer 0", "50.0 m/s", "at 1 s")),
                              ("late", two_keys(6, [(1, 0), (3, 0)]), ("at 6 s", "4.0 s long"))]:
        (tmp_path / f"{name}.json").write_text(json.dumps(keys))
        code, _, err = run_cli(["generate", str(song), "--dancers", "2", "--keyframes", str(tmp_path / f"{name}.json"),
                                "--duration", "4", "--quiet", "--out", str(tmp_path / f"{name}.npz")], capsys)
        assert code == 2 and all(w in err for w in words), err
        assert_one_line_error(err)
        assert not (tmp_path / f"{name}.npz").exists()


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
