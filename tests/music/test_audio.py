"""Tests for troupe.music.audio: loading, error messages and EDGE-baseline music features.

All audio is synthesised here and written to pytest's tmp_path with soundfile
(whose libsndfile writes wav, flac, ogg and mp3).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from troupe.errors import TroupeError
from troupe.music.audio import (
    FEATURE_DIM,
    FEATURE_LAYOUT,
    FEATURE_SLICES,
    HOP_LENGTH,
    MusicFeatures,
    beat_frames_from_times,
    extract_features,
    feature_sample_rate,
    frame_count,
    load_audio,
    music_features,
)

FPS = 30


def click_track(seconds: float, sr: int, bpm: float = 120.0, offset_s: float = 0.25) -> tuple[np.ndarray, np.ndarray]:
    """Decaying 10 ms noise bursts every beat: float32 (N,) wave and (B,) click times in s."""
    rng = np.random.default_rng(0)
    wave = np.zeros(int(round(seconds * sr)), dtype=np.float32)
    burst = int(0.01 * sr)
    envelope = np.exp(-np.arange(burst) / (0.002 * sr))
    times = np.arange(offset_s, seconds - 0.01, 60.0 / bpm)
    for t in times:
        start = int(round(t * sr))
        wave[start : start + burst] += 0.8 * envelope * rng.uniform(-1.0, 1.0, burst)
    return wave, times


def music(seconds: float, sr: int) -> np.ndarray:
    """A click track over a quiet two-note chord: float32 (N,) in [-1, 1]."""
    wave, _ = click_track(seconds, sr)
    t = np.arange(wave.shape[0]) / sr
    return (0.5 * wave + 0.1 * np.sin(2 * np.pi * 220.0 * t) + 0.1 * np.sin(2 * np.pi * 330.0 * t)).astype(np.float32)


def write(path: Path, wave: np.ndarray, sr: int, channels: int = 1, **kwargs) -> Path:
    """Write mono ``wave`` (N,) to ``path`` with ``channels`` channels (the format follows the suffix)."""
    data = wave if channels == 1 else np.stack([wave * (1.0 - 0.2 * c) for c in range(channels)], axis=1)
    sf.write(path, data, sr, **kwargs)
    return path


def test_layout_is_contiguous_and_35_wide():
    assert FEATURE_DIM == 35
    assert [name for name, _ in FEATURE_LAYOUT] == ["onset_envelope", "mfcc", "chroma_cens", "onset_peaks", "beats"]
    edges = [(s.start, s.stop) for s in FEATURE_SLICES.values()]
    assert edges[0][0] == 0 and edges[-1][1] == FEATURE_DIM
    assert all(a[1] == b[0] for a, b in zip(edges, edges[1:]))
    assert feature_sample_rate(30) == 15360 == 30 * HOP_LENGTH


def test_click_track_beats_and_tempo(tmp_path):
    wave, times = click_track(10.0, 44100)
    feats = music_features(write(tmp_path / "clicks.wav", wave, 44100))
    true = beat_frames_from_times(times, FPS)
    found = feats.beat_frames
    distance_to_true = np.abs(found[:, None] - true[None, :]).min(axis=1)
    assert np.all(distance_to_true <= 1), f"spurious beats {found[distance_to_true > 1]}"
    matched = np.abs(true[:, None] - found[None, :]).min(axis=1) <= 1
    assert matched.sum() >= len(true) - 2  # the first or last click may go unmarked
    assert feats.tempo_bpm == pytest.approx(120.0, rel=0.03)
    assert found.dtype == np.int64
    beat_col = feats.features[:, FEATURE_SLICES["beats"]][:, 0]
    np.testing.assert_array_equal(np.flatnonzero(beat_col), found)
    assert set(np.unique(feats.features[:, FEATURE_SLICES["onset_peaks"]])) <= {0.0, 1.0}


@pytest.mark.parametrize("seconds, sr", [(3.0, 15360), (7.5, 22050), (1.0, 44100), (2.0 + 1.0 / 60, 48000)])
def test_feature_shape_matches_duration(seconds, sr):
    feats = extract_features(music(seconds, sr), sr, fps=FPS)
    assert isinstance(feats, MusicFeatures)
    expected = frame_count(int(round(seconds * sr)), sr, FPS)
    assert feats.num_frames == expected == int(np.floor(seconds * FPS + 0.5))
    assert feats.features.shape == (expected, FEATURE_DIM)
    assert feats.features.dtype == np.float32
    assert np.all(np.isfinite(feats.features))
    assert feats.fps == FPS and feats.duration_s == pytest.approx(seconds, abs=1 / sr)
    assert np.all((feats.beat_frames >= 0) & (feats.beat_frames < expected))


def test_other_fps_uses_hop_per_frame():
    feats = extract_features(music(2.0, 22050), 22050, fps=20)
    assert feats.features.shape == (40, FEATURE_DIM) and feats.fps == 20


@pytest.mark.parametrize("channels", [1, 2])
@pytest.mark.parametrize("sr", [8000, 22050, 44100, 48000])
@pytest.mark.parametrize("fmt", ["wav", "flac", "ogg", "mp3"])
def test_formats_rates_and_channels_give_same_frames(tmp_path, fmt, sr, channels):
    path = write(tmp_path / f"song.{fmt}", music(3.0, sr), sr, channels)
    wave, got_sr = load_audio(path)
    assert got_sr == sr and wave.ndim == 1 and wave.dtype == np.float32
    assert wave.shape[0] == 3 * sr
    assert music_features(path).num_frames == 90


def test_stereo_is_averaged_and_resampled(tmp_path):
    left, right = music(1.0, 22050), np.linspace(-0.5, 0.5, 22050, dtype=np.float32)
    path = tmp_path / "stereo.wav"
    sf.write(path, np.stack([left, right], axis=1), 22050, subtype="FLOAT")
    wave, sr = load_audio(path)
    np.testing.assert_allclose(wave, (left + right) / 2, atol=1e-6)
    resampled, new_sr = load_audio(path, sr=15360)
    assert new_sr == 15360 and resampled.dtype == np.float32 and abs(resampled.shape[0] - 15360) <= 1


def test_duration_truncates(tmp_path):
    path = write(tmp_path / "long.flac", music(5.0, 22050), 22050)
    wave, sr = load_audio(path, duration=2.0)
    assert wave.shape[0] == 2 * sr
    feats = music_features(path, duration=2.0)
    assert feats.num_frames == 60 and feats.duration_s == pytest.approx(2.0)
    assert music_features(path, duration=60.0).num_frames == 150  # longer than the file: all of it


def test_beat_frames_from_times():
    frames = beat_frames_from_times(np.array([0.0, 0.5, 0.51, 1.0, -0.2]), fps=30)
    np.testing.assert_array_equal(frames, [0, 15, 30])
    assert frames.dtype == np.int64


def _missing(d: Path) -> Path:
    return d / "nothing.wav"


def _folder(d: Path) -> Path:
    (d / "songs.wav").mkdir()
    return d / "songs.wav"


def _random_bytes(d: Path) -> Path:
    (d / "noise.wav").write_bytes(np.random.default_rng(0).bytes(4000))
    return d / "noise.wav"


def _text(d: Path) -> Path:
    (d / "notes.mp3").write_text("not music\n")
    return d / "notes.mp3"


def _truncated_data(d: Path) -> Path:
    whole = write(d / "whole.wav", music(1.0, 22050), 22050).read_bytes()
    (d / "cut.wav").write_bytes(whole[: len(whole) // 2])
    return d / "cut.wav"


def _truncated_header(d: Path) -> Path:
    whole = write(d / "whole.wav", music(1.0, 22050), 22050).read_bytes()
    (d / "cut.wav").write_bytes(whole[:30])
    return d / "cut.wav"


def _empty(d: Path) -> Path:
    return write(d / "empty.wav", np.zeros(0, dtype=np.float32), 22050)


def _zeros(d: Path) -> Path:
    return write(d / "zeros.wav", np.zeros(22050, dtype=np.float32), 22050)


def _near_silent(d: Path) -> Path:
    return write(d / "hiss.flac", 3e-5 * np.sin(np.arange(22050, dtype=np.float32)), 22050)


def _nan(d: Path) -> Path:
    wave = music(1.0, 22050)
    wave[100] = np.nan
    return write(d / "nan.wav", wave, 22050, subtype="FLOAT")


def _too_short(d: Path) -> Path:
    return write(d / "blip.wav", music(1.0, 22050)[:100], 22050)


@pytest.mark.parametrize(
    "make",
    [_missing, _folder, _random_bytes, _text, _truncated_data, _truncated_header, _empty, _zeros, _near_silent, _nan],
)
def test_bad_files_raise_one_line_naming_the_file(tmp_path, make):
    path = make(tmp_path)
    with pytest.raises(TroupeError) as info:
        load_audio(path)
    message = str(info.value)
    assert path.name in message and "\n" not in message


def test_too_short_file_names_the_file(tmp_path):
    path = _too_short(tmp_path)
    with pytest.raises(TroupeError, match="blip.wav") as info:
        music_features(path)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("kwargs", [{"duration": 0.0}, {"duration": -1.0}, {"sr": 0}])
def test_bad_arguments_raise(tmp_path, kwargs):
    path = write(tmp_path / "ok.wav", music(1.0, 22050), 22050)
    with pytest.raises(TroupeError, match="ok.wav"):
        load_audio(path, **kwargs)


@pytest.mark.parametrize(
    "wave, sr, fps",
    [(np.zeros((2, 100), np.float32), 22050, 30), (np.full(22050, np.nan, np.float32), 22050, 30),
     (np.zeros(22050, np.float32), 0, 30), (np.zeros(22050, np.float32), 22050, 0)],
)
def test_extract_features_rejects_bad_input(wave, sr, fps):
    with pytest.raises(TroupeError):
        extract_features(wave, sr, fps)
