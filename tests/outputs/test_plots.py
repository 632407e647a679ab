"""Tests for troupe.outputs.plots and `troupe plot`: FFT phase features on known signals,
metrics files in the CSVLogger layout, motion beats, and the PNGs written."""

from __future__ import annotations

import numpy as np
import pytest
from matplotlib.image import imread

from troupe import skeleton
from troupe.cli.main import main
from troupe.errors import TroupeError
from troupe.outputs import plots
from troupe.outputs.choreography import Choreography

FPS = 30


def looks_like_a_plot(path) -> None:
    image = imread(path)
    assert image.ndim == 3 and image.shape[0] > 200 and image.shape[1] > 200
    assert image[..., :3].std() > 0.05  # not blank


def test_fft_phase_features_of_a_sinusoid():
    window, k = 61, 4
    freq = k / window  # on an FFT bin: the amplitude is exact
    t = np.arange(300)
    amp, phase0 = 0.8, 0.3
    x = amp * np.sin(2 * np.pi * freq * t + phase0)
    signal = np.stack((x, 0.5 * x), axis=1)  # one direction of variation
    (feat,) = plots.fft_phase_features([signal], channels=1, window=window)
    assert feat.shape == (300, 2)
    a = np.hypot(feat[:, 0], feat[:, 1])
    scale = np.hypot(1.0, 0.5)  # the principal component's length
    np.testing.assert_allclose(a[40:-40], amp * scale, rtol=1e-3)  # Hann leakage of the negative frequency
    phi = np.unwrap(np.arctan2(feat[:, 0], feat[:, 1]))  # features are (a sin phi, a cos phi)
    np.testing.assert_allclose(np.diff(phi[40:-40]), 2 * np.pi * freq, atol=1e-3)


def test_phase_manifold_from_arrays_and_lists(tmp_path):
    rng = np.random.default_rng(0)
    phase = rng.normal(size=(3, 2, 40, 6))
    phase[1] += 3.0
    fig = plots.phase_manifold_figure(phase)
    out = plots.save_png(fig, tmp_path / "m.png")
    looks_like_a_plot(out)
    fig = plots.phase_manifold_figure([phase[0, 0], phase[1, 0][:20]], groups=["a", "b"])
    legend = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert legend == ["a", "b"]
    with pytest.raises(TroupeError, match="one group label"):
        plots.phase_manifold_figure([phase[0, 0]], groups=None)
    with pytest.raises(TroupeError, match="same channel count"):
        plots.phase_manifold_figure([phase[0, 0], phase[0, 0][:, :3]], groups=[0, 1])
    with pytest.raises(TroupeError, match=".png"):
        plots.save_png(fig, tmp_path / "m.jpg")


def test_cli_plot_phase_from_npz_and_from_a_dataset(tmp_path, small_dataset, capsys):
    rng = np.random.default_rng(1)
    np.savez(tmp_path / "p.npz", phase=rng.normal(size=(2, 3, 30, 4)), groups=np.array(["x", "y"]))
    np.savez(tmp_path / "q.npz", phase_0=rng.normal(size=(30, 4)), phase_1=rng.normal(size=(12, 4)),
             groups=np.array([0, 1]))
    for name in ("p", "q"):
        assert main(["plot", "phase", str(tmp_path / f"{name}.npz"), "--out", str(tmp_path / f"{name}.png")]) == 0
        looks_like_a_plot(tmp_path / f"{name}.png")
    assert main(["plot", "phase", str(small_dataset), "--out", str(tmp_path / "ds.png")]) == 0
    looks_like_a_plot(tmp_path / "ds.png")
    assert main(["plot", "phase", str(small_dataset), "--out", str(tmp_path / "ds.png")]) == 2  # exists
    np.savez(tmp_path / "bad.npz", other=np.zeros(3))
    assert main(["plot", "phase", str(tmp_path / "bad.npz"), "--out", str(tmp_path / "bad.png")]) == 2
    assert capsys.readouterr().err.count("troupe: error:") == 2


def _write_csv(path, header, rows):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(",".join(header) + "\n" + "".join(",".join(map(str, r)) + "\n" for r in rows))


def test_training_curves_from_a_run_folder(tmp_path, capsys):
    run = tmp_path / "run"
    header = ["epoch", "step", "train/loss", "val/loss", "lr-AdamW"]
    _write_csv(run / "logs" / "version_0" / "metrics.csv", header,
               [[0, 9, 2.0, "", 1e-3], [0, 19, 1.5, "", 1e-3], [0, 19, "", 1.7, ""]])
    _write_csv(run / "logs" / "version_1" / "metrics.csv", header,  # resumed run
               [[1, 29, 1.2, "", 5e-4], [1, 39, 1.0, "", 5e-4], [1, 39, "", 1.1, ""]])
    metrics = plots.read_metrics(run)
    assert sorted(metrics) == ["lr-AdamW", "train/loss", "val/loss"]
    steps, values = metrics["train/loss"]
    assert steps.tolist() == [9, 19, 29, 39] and values.tolist() == [2.0, 1.5, 1.2, 1.0]
    assert metrics["val/loss"][1].tolist() == [1.7, 1.1]
    fig = plots.training_curves_figure(metrics, log_y=True)
    assert sorted(ax.get_title() for ax in fig.axes) == ["loss", "lr-AdamW"]
    assert main(["plot", "curves", str(run), "--out", str(tmp_path / "c.png"), "--log-y"]) == 0
    looks_like_a_plot(tmp_path / "c.png")
    assert main(["plot", "curves", str(run), "--metrics", "val/loss", "--out", str(tmp_path / "v.png")]) == 0
    capsys.readouterr()
    assert main(["plot", "curves", str(run), "--metrics", "nope", "--out", str(tmp_path / "n.png")]) == 2
    assert main(["plot", "curves", str(tmp_path / "empty"), "--out", str(tmp_path / "e.png")]) == 2
    err = capsys.readouterr().err
    assert "no metric nope" in err and "not found" in err


def test_motion_beats_are_the_speed_minima():
    t = np.arange(120)
    rest = skeleton.rest_joints().astype(np.float64)
    x = np.sin(2 * np.pi * t / 30)  # a sway: speed is zero at its turning points, every 15 frames
    joints = rest[None, None] + (0.2 * x)[None, :, None, None] * np.array([1.0, 0, 0])
    speed = plots.joint_speed(joints, FPS, smooth_frames=1.0)
    beats = plots.motion_beats(speed)
    expected = np.arange(7.5, 120, 15)
    assert len(beats) == len(expected[(expected > 2) & (expected < 118)])
    assert np.abs(beats - expected[(expected > 2) & (expected < 118)]).max() <= 1


def test_cli_plot_beats_on_a_dataset_group_and_a_file(tmp_path, small_dataset, capsys):
    out = tmp_path / "beats.png"
    assert main(["plot", "beats", str(small_dataset), "--split", "train", "--out", str(out)]) == 0
    looks_like_a_plot(out)
    assert main(["plot", "beats", str(small_dataset), "--split", "train", "--dancer", "0", "--duration", "3",
                 "--out", str(tmp_path / "one.png")]) == 0  # the music's features come from the cache now
    npz = Choreography.from_smpl(np.zeros((1, 20, 72), np.float32), np.ones((1, 20, 3), np.float32), FPS).save(
        tmp_path / "c.npz")
    capsys.readouterr()
    assert main(["plot", "beats", str(npz), "--out", str(tmp_path / "c.png")]) == 2
    assert "--music" in capsys.readouterr().err
    assert main(["plot", "beats", str(small_dataset), "--split", "train", "--dancer", "99",
                 "--out", str(tmp_path / "d.png")]) == 2


def test_beat_plot_marks_the_section_changes():
    joints = np.repeat(skeleton.rest_joints()[None, None], 4 * FPS, axis=1)
    fig = plots.beat_alignment_figure(joints, FPS, np.array([15, 45]), start_s=1.0, sections=[0.5, 2.0, 4.5, 9.0])
    ax = fig.axes[0]
    solid = [line.get_xdata()[0] for line in ax.get_lines() if line.get_label().startswith("section change")
             or (line.get_color() == "#2ca02c")]
    assert solid == [2.0, 4.5]  # those inside the plot's 1..5 s
    assert ax.get_title().endswith(", 2 section changes") and "4.5 s" in [t.get_text() for t in ax.texts]
    bare = plots.beat_alignment_figure(joints, FPS, np.array([15]))
    assert "section" not in bare.axes[0].get_title()


def test_cli_plot_beats_passes_the_sections_of_generate(tmp_path, monkeypatch):
    """plot beats marks the section changes that generate --every sections finds for the whole dance."""
    from troupe.generate.keyframes import section_times
    from troupe.music.feature_cache import cached_music_features
    from troupe.outputs.choreography import file_sha256
    from troupe.synth import music_synth

    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("latin", 24.0, seed=1), song)
    rest = np.zeros((2, 24 * FPS, 72), np.float32)
    npz = Choreography.from_smpl(rest, np.zeros((2, 24 * FPS, 3), np.float32), FPS, music=str(song),
                                 music_sha256=file_sha256(song)).save(tmp_path / "d.npz")
    expected = section_times(cached_music_features(song, fps=FPS).features, FPS)[1:]
    assert expected
    seen = []
    figure = plots.beat_alignment_figure
    monkeypatch.setattr(plots, "beat_alignment_figure", lambda *a, **k: seen.append(k["sections"]) or figure(*a, **k))
    for window in ([], ["--from", "5", "--duration", "10"]):
        assert main(["plot", "beats", str(npz), *window, "--out", str(tmp_path / f"{len(window)}.png")]) == 0
    assert seen == [expected, expected]  # a window shows the whole dance's sections, not its own


def test_plot_phase_of_a_trained_model(small_dataset, tiny_checkpoint, tmp_path, capsys):
    from troupe.cli.main import main

    out = tmp_path / "manifold.png"
    argv = ["plot", "phase", str(small_dataset), "--checkpoint", str(tiny_checkpoint), "--split", "train",
            "--out", str(out)]
    assert main(argv) == 0 and out.stat().st_size > 10_000
    assert main(["plot", "phase", str(out), "--checkpoint", str(tiny_checkpoint), "--out", str(tmp_path / "x.png")]) == 2
    assert "needs a dataset folder" in capsys.readouterr().err
