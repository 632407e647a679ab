"""`troupe generate --out` by suffix, and the window --from / --duration of render, view, export
and plot beats (issue #40, items 4 and 6)."""

import base64
import logging
import re
import subprocess

import imageio_ffmpeg
import numpy as np
import pytest
import soundfile as sf

from troupe.cli.main import main
from troupe.data import gdance
from troupe.music.feature_cache import cached_music_features
from troupe.outputs import plots
from troupe.outputs.choreography import Choreography
from troupe.synth import music_synth

from cli_helpers import assert_one_line_error, run_cli

FPS = 30
CLICKS_S = (0.2, 1.6)  # two clicks, not periodic, so a wrong offset cannot line up by chance


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 3.0, seed=1), path)
    return path


@pytest.fixture(autouse=True)
def _shipped_model(monkeypatch):
    monkeypatch.delenv("TROUPE_CHECKPOINT", raising=False)


def _generate(song, out, *extra):
    return main(["generate", str(song), "--dancers", "2", "--duration", "1", "--formation", "line", "--out", str(out),
                 "--quiet", *extra])


def _decode_audio(path, tmp_path):
    """The audio of a video or an mp3 as mono float samples at 22050 Hz."""
    wav = tmp_path / f"{path.name}.wav"
    subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(path), "-vn", "-ac", "1",
                    "-ar", "22050", str(wav)], check=True)
    return sf.read(wav)[0]


def _first_click_s(wave, sr=22050):
    return np.flatnonzero(np.abs(wave) > 0.3 * np.abs(wave).max())[0] / sr


# ----------------------------------------------------------------------------- generate --out
@pytest.mark.parametrize("name", ["d.npz", "d.mp4", "d.html", "d.glb", "d.bvh"])
def test_generate_writes_what_the_out_suffix_says(song, tmp_path, name):
    out = tmp_path / name
    assert _generate(song, out, "--keep-npz") == 0
    dance = Choreography.load(tmp_path / "d.npz")  # --keep-npz: the choreography beside it, same stem
    assert dance.num_dancers == 2 and dance.num_frames == FPS
    if name.endswith(".mp4"):
        probe = subprocess.run([imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(out)],
                               capture_output=True, text=True).stderr
        assert "Video: h264" in probe and "Audio: aac" in probe
    elif name.endswith(".html"):
        text = out.read_text()
        assert '"frames":30' in text and "data:audio/mpeg;base64," in text
    elif name.endswith(".glb"):
        assert out.read_bytes()[:4] == b"glTF"
    elif name.endswith(".bvh"):
        assert not out.exists()
        for i in range(2):
            assert (tmp_path / f"d_{i:02d}.bvh").read_text().startswith("HIERARCHY")


def test_generate_without_keep_npz_writes_only_the_video(song, tmp_path):
    assert _generate(song, tmp_path / "d.mp4") == 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.mp4"]
    assert (tmp_path / "d.mp4").read_bytes()[4:8] == b"ftyp"  # an MP4, not an .npz under that name


def test_generate_announces_each_stage(song, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="troupe")
    assert _generate(song, tmp_path / "d.npz") == 0
    said = " | ".join(r.getMessage() for r in caplog.records if r.name.startswith("troupe"))
    for stage in ("loading the model", "reading the music song.wav", "generating 2 dancers x 1.0 s",
                  "beat snap", "separating paths", "joint angles", "forward kinematics and foot locking",
                  "separating bodies", "writing"):
        assert stage in said, said


def test_generate_refuses_other_suffixes_before_any_work(capsys):
    code = main(["generate", "/no/such/song.wav", "--dancers", "2", "--out", "dance.mp3"])
    err = capsys.readouterr().err
    assert code == 2 and "dance.mp3: unknown suffix .mp3; give a name ending in one of .npz, .mp4, .html, .glb, .bvh" in err
    assert_one_line_error(err)


@pytest.mark.parametrize("out, existing", [("d.mp4", "d.mp4"), ("d.mp4", "d.npz"), ("d.bvh", "d_01.bvh")])
def test_generate_checks_every_output_before_generating(tmp_path, capsys, out, existing):
    (tmp_path / existing).write_text("mine")
    # a checkpoint that does not exist: the refusal must come before the model is even loaded
    code, _, err = run_cli(["generate", "/no/such/song.wav", "--dancers", "2", "--out", str(tmp_path / out),
                            "--keep-npz", "--checkpoint", str(tmp_path / "none.ckpt")], capsys)
    assert code == 2 and existing in err and "--overwrite" in err
    assert_one_line_error(err)
    assert (tmp_path / existing).read_text() == "mine"


# ----------------------------------------------------------------------------- --from / --duration
@pytest.fixture(scope="module")
def dance(tmp_path_factory):
    """A 3 s two-dancer dance whose every frame differs, with two clicks as its music."""
    folder = tmp_path_factory.mktemp("window")
    rng = np.random.default_rng(0)
    poses = (0.2 * rng.standard_normal((2, 3 * FPS, 72))).astype(np.float32)
    trans = np.tile(np.array([[[-0.8, 0.95, 0.0]], [[0.8, 0.95, 0.0]]], np.float32), (1, 3 * FPS, 1))
    trans[..., 0] += np.linspace(0, 1, 3 * FPS, dtype=np.float32)
    sr = 22050
    wave = np.zeros(3 * sr, np.float32)
    for t in CLICKS_S:
        wave[int(t * sr):int(t * sr) + 200] = 0.8 * np.hanning(200)
    sf.write(folder / "clicks.wav", wave, sr)
    path = Choreography.from_smpl(poses, trans, fps=FPS, music=str(folder / "clicks.wav")).save(folder / "dance.npz")
    return path, folder / "clicks.wav"


def test_export_from_picks_the_window(dance, tmp_path, capsys):
    path, _ = dance
    whole = Choreography.load(path)
    code, out, _ = run_cli(["export", str(path), "--format", "gdance", "--out", str(tmp_path / "w.pkl"),
                            "--from", "1", "--duration", "1"], capsys)
    assert code == 0 and "30 frames" in out
    poses, trans, _ = gdance.read_motion(tmp_path / "w.pkl")
    np.testing.assert_array_equal(poses, whole.smpl_poses[:, 30:60])
    np.testing.assert_array_equal(trans, whole.root_trans[:, 30:60])
    # without --duration: to the end
    assert main(["export", str(path), "--format", "gdance", "--out", str(tmp_path / "e.pkl"), "--from", "2"]) == 0
    np.testing.assert_array_equal(gdance.read_motion(tmp_path / "e.pkl")[0], whole.smpl_poses[:, 60:])


def test_render_from_cuts_the_music_to_the_same_window(dance, tmp_path, capsys):
    path, _ = dance
    video = tmp_path / "w.mp4"
    code, out, _ = run_cli(["render", str(path), "--out", str(video), "--from", "1", "--duration", "1",
                            "--width", "64", "--height", "48", "--quiet"], capsys)
    assert code == 0 and "1.0 s" in out
    wave = _decode_audio(video, tmp_path)
    assert abs(len(wave) / 22050 - 1.0) < 0.05
    assert abs(_first_click_s(wave) - (CLICKS_S[1] - 1.0)) < 0.02  # the click at 1.6 s plays at 0.6 s


def test_view_from_cuts_the_music_to_the_same_window(dance, tmp_path, capsys):
    path, _ = dance
    page = tmp_path / "w.html"
    code, _, _ = run_cli(["view", str(path), "--out", str(page), "--from", "1", "--duration", "1"], capsys)
    assert code == 0
    text = page.read_text()
    assert '"frames":30' in text
    mp3 = tmp_path / "w.mp3"
    mp3.write_bytes(base64.b64decode(re.search(r"data:audio/mpeg;base64,([A-Za-z0-9+/=]+)", text).group(1)))
    assert abs(_first_click_s(_decode_audio(mp3, tmp_path)) - (CLICKS_S[1] - 1.0)) < 0.02


def test_plot_beats_from_plots_the_window_at_its_own_times(dance, tmp_path, capsys, monkeypatch):
    path, music = dance
    seen = {}
    figure = plots.beat_alignment_figure

    def spy(joints, fps, beats, title=None, start_s=0.0, **rest):
        seen.update(joints=np.array(joints), beats=np.array(beats), start_s=start_s)
        return figure(joints, fps, beats, title, start_s=start_s, **rest)

    monkeypatch.setattr(plots, "beat_alignment_figure", spy)
    code, _, _ = run_cli(["plot", "beats", str(path), "--out", str(tmp_path / "b.png"), "--from", "1",
                          "--duration", "1.5"], capsys)
    assert code == 0 and (tmp_path / "b.png").is_file()
    np.testing.assert_array_equal(seen["joints"], Choreography.load(path).joints[:, 30:75])
    assert seen["start_s"] == 1.0
    np.testing.assert_array_equal(seen["beats"], cached_music_features(music, fps=FPS).beat_frames - 30)


@pytest.mark.parametrize("command, extra, name", [(["render"], [], "x.mp4"), (["view"], [], "x.html"),
                                                  (["export"], ["--format", "gdance"], "x.pkl"),
                                                  (["plot", "beats"], [], "x.png")])
def test_from_past_the_end_is_one_line(dance, tmp_path, capsys, command, extra, name):
    path, _ = dance
    out = tmp_path / name
    code, _, err = run_cli([*command, str(path), *extra, "--out", str(out), "--from", "3"], capsys)
    assert code == 2 and "--from 3 s is after the dance's last frame (2.967 s; --from picks the nearest of its 90 frames at 30 fps); " \
        "give at most 2.96" in err
    assert_one_line_error(err)
    assert not out.exists()
