"""Tests for troupe.synth.music_synth: determinism, ground truth, and what librosa hears."""

from __future__ import annotations

import itertools

import librosa
import numpy as np
import pytest
import soundfile as sf

from troupe.synth import music_synth as ms

SR = 22050


@pytest.fixture(scope="module")
def tracks() -> dict[str, ms.Track]:
    """One 20 s track of every style."""
    return {style: ms.synthesize(style, 20.0, seed=3) for style in ms.STYLES}


def test_styles_listed():
    assert len(ms.STYLES) >= 4
    assert len(set(ms.STYLES)) == len(ms.STYLES)


def test_deterministic_per_seed():
    a = ms.synthesize("house", 5.0, seed=7)
    b = ms.synthesize("house", 5.0, seed=7)
    c = ms.synthesize("house", 5.0, seed=8)
    np.testing.assert_array_equal(a.wave, b.wave)
    assert a.sections == b.sections and a.tempo_bpm == b.tempo_bpm
    assert not np.array_equal(a.wave, c.wave)


def test_random_track_deterministic_and_varied():
    a, b = ms.random_track(4.0, seed=11), ms.random_track(4.0, seed=11)
    np.testing.assert_array_equal(a.wave, b.wave)
    assert a.style in ms.STYLES
    assert len({ms.random_track(1.0, seed=s).style for s in range(30)}) >= 3


@pytest.mark.parametrize("style", ms.STYLES)
def test_every_style_valid_wave(tracks, style):
    track = tracks[style]
    assert track.style == style and track.sr == SR
    assert track.wave.dtype == np.float32 and track.wave.shape == (round(20.0 * SR),)
    assert np.isfinite(track.wave).all()
    assert 0.5 < np.abs(track.wave).max() <= 1.0
    lo, hi = ms._STYLES[style].tempo
    assert lo <= track.tempo_bpm <= hi and 80 <= lo and hi <= 150


@pytest.mark.parametrize("duration_s, sr", [(3.3, 22050), (0.7, 16000), (1.0 / 3, 44100)])
def test_length_is_rounded_duration(duration_s, sr):
    track = ms.synthesize("rock", duration_s, seed=0, sr=sr)
    assert track.wave.shape == (round(duration_s * sr),)
    assert track.sections[-1].end_s == track.duration_s
    assert np.isfinite(track.wave).all() and np.abs(track.wave).max() <= 1.0


def test_bad_arguments():
    with pytest.raises(ValueError, match="house"):
        ms.synthesize("polka", 5.0, seed=0)
    with pytest.raises(ValueError):
        ms.synthesize("house", 0.0, seed=0)
    with pytest.raises(ValueError):
        ms.synthesize("house", 5.0, seed=0, tempo_bpm=-10)


def test_beat_grid_follows_tempo():
    track = ms.synthesize("latin", 20.0, seed=1, tempo_bpm=100.0)
    assert track.tempo_bpm == 100.0
    np.testing.assert_allclose(np.diff(track.beat_times), 0.6)
    np.testing.assert_allclose(track.downbeat_times, track.beat_times[::4])
    assert track.beat_times[0] == 0.0 and track.beat_times[-1] < 20.0 <= track.beat_times[-1] + 0.6


@pytest.mark.parametrize("style", ["house", "rock"])
def test_librosa_tracks_the_true_beat(style):
    track = ms.synthesize(style, 12.0, seed=5)
    tempo, frames = librosa.beat.beat_track(y=track.wave, sr=SR)
    ratio = float(np.atleast_1d(tempo)[0]) / track.tempo_bpm
    assert min(abs(ratio - r) for r in (0.5, 1.0, 2.0)) < 0.05 * max(ratio, 1)
    detected = librosa.frames_to_time(frames, sr=SR)
    miss = np.abs(detected[:, None] - track.beat_times[None, :]).min(1)
    assert detected.size >= 8 and (miss < 0.07).mean() > 0.7


@pytest.mark.parametrize("style", ms.STYLES)
def test_sections_tile_the_track_on_downbeats(tracks, style):
    track = tracks[style]
    sections = track.sections
    assert sections[0].start_s == 0.0 and sections[-1].end_s == track.duration_s
    for prev, nxt in itertools.pairwise(sections):
        assert prev.end_s == nxt.start_s
    assert all(s.end_s > s.start_s and 0.0 <= s.energy <= 1.0 for s in sections)
    starts = np.array([s.start_s for s in sections])
    assert np.abs(starts[:, None] - track.downbeat_times[None, :]).min(1).max() < 1e-9
    assert len({s.energy for s in sections}) >= 2


@pytest.mark.parametrize("style", ms.STYLES)
def test_loud_sections_are_louder(tracks, style):
    track = tracks[style]
    bar_s = 240.0 / track.tempo_bpm
    full = [s for s in track.sections if s.end_s - s.start_s >= bar_s - 1e-6]
    loud, quiet = max(full, key=lambda s: s.energy), min(full, key=lambda s: s.energy)
    assert loud.energy > quiet.energy

    def rms(section: ms.Section) -> float:
        seg = track.wave[round(section.start_s * SR):round(section.end_s * SR)]
        return float(np.sqrt(np.mean(seg.astype(np.float64) ** 2)))

    assert rms(loud) > 1.5 * rms(quiet)


def test_energy_at_matches_sections_and_ramps(tracks):
    track = tracks["house"]
    for s in track.sections:
        mid = 0.5 * (s.start_s + min(s.end_s, s.start_s + 1.0))
        assert track.energy_at(mid) == pytest.approx(s.energy)
    a, b = track.sections[0], track.sections[1]
    t = np.linspace(b.start_s - 0.25, b.start_s + 0.25, 11)
    e = track.energy_at(t)
    assert e.shape == t.shape and np.all(np.diff(e) * np.sign(b.energy - a.energy) >= 0)
    assert e[5] == pytest.approx(0.5 * (a.energy + b.energy))
    assert track.energy_at(np.zeros((2, 3))).shape == (2, 3)


@pytest.mark.parametrize("style", ["house", "ballad"])
def test_chroma_follows_key_and_chords(tracks, style):
    track = tracks[style]
    chroma = librosa.feature.chroma_cqt(y=track.wave, sr=SR)
    major = np.zeros(12)
    major[[0, 2, 4, 5, 7, 9, 11]] = 1.0
    scores = [chroma.mean(1) @ np.roll(major, k) for k in range(12)]
    assert ms._PITCH_NAMES[int(np.argmax(scores))] == track.key.split()[0]
    times = librosa.frames_to_time(np.arange(chroma.shape[1]), sr=SR)
    bar_of = np.searchsorted(track.downbeat_times, times, side="right") - 1
    bars = np.stack([chroma[:, bar_of == b].mean(1) for b in range(4)])
    bars /= np.linalg.norm(bars, axis=1, keepdims=True)
    assert (bars @ bars.T).min() < 0.9


def test_styles_differ_in_timbre(tracks):
    centroid = {s: librosa.feature.spectral_centroid(y=t.wave, sr=SR).mean() for s, t in tracks.items()}
    ratios = [max(a, b) / min(a, b) for a, b in itertools.combinations(centroid.values(), 2)]
    assert max(ratios) > 1.2


def test_write_wav_roundtrip(tmp_path):
    track = ms.synthesize("hiphop", 2.0, seed=2)
    path = ms.write_wav(track, tmp_path / "t.wav")
    data, sr = sf.read(path, dtype="float32")
    info = sf.info(path)
    assert sr == track.sr and info.subtype == "PCM_16" and data.shape == track.wave.shape
    np.testing.assert_allclose(data, track.wave, atol=1.0 / 2**14)
