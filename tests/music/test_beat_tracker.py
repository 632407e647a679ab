"""The music beat tracker (troupe.music.beat_tracker) and how the features, the cache and beat snapping
carry its float beat times; also the shortest music troupe takes."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from test_audio import click_track, write

from troupe.constants import MIN_MUSIC_SECONDS
from troupe.errors import TroupeError
from troupe.generate import beat_snap
from troupe.music import audio, beat_tracker, feature_cache

SR = audio.feature_sample_rate(30)  # the rate extract_features tracks beats at


def matched_errors(found: np.ndarray, true: np.ndarray) -> np.ndarray:
    """For each true time, the distance (s) to the nearest found one."""
    return np.abs(true[:, None] - found[None, :]).min(axis=1)


@pytest.mark.parametrize("bpm", [123.0, 97.0])
def test_clicks_at_a_tempo_off_the_frame_grid_are_found_without_drift(bpm):
    # 123 BPM is 14.63 frames a beat at 30 fps, 97 BPM 18.56: a frame-quantised period drifts
    wave, clicks = click_track(60.0, SR, bpm=bpm, offset_s=0.3)
    beats = beat_tracker.track_beats(wave, SR)
    errors = matched_errors(beats.times_s, clicks)
    assert errors.max() < 0.010, f"worst click missed by {1000 * errors.max():.1f} ms"
    assert len(beats.times_s) == len(clicks)  # one beat per click, nothing in between
    assert np.all(matched_errors(clicks, beats.times_s) < 0.010)
    # no drift: the last ten seconds are as close as the first ten
    late = clicks > 50.0
    assert errors[late].max() < 0.010 and abs(np.mean(errors[late]) - np.mean(errors[clicks < 10.0])) < 0.004
    assert beats.tempo_bpm == pytest.approx(bpm, abs=0.5)
    assert beats.times_s.dtype == np.float64 and np.all(np.diff(beats.times_s) > 0)


def accented(seconds: float, bpm: float, first_beat_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Loud clicks on the beats from ``first_beat_s`` and quiet ones half a beat after each:
    float32 (N,) at SR and the loud clicks' times."""
    loud, times = click_track(seconds, SR, bpm=bpm, offset_s=first_beat_s)
    quiet, _ = click_track(seconds, SR, bpm=bpm, offset_s=first_beat_s + 30.0 / bpm)
    return (loud + 0.35 * quiet).astype(np.float32), times


@pytest.mark.parametrize("first_beat_s", [0.1, 0.1 + 30.0 / 117.0])
def test_beats_stay_on_the_accents_not_half_a_beat_off(first_beat_s):
    # the same pattern, once starting on a loud click and once half a beat later: the tracker
    # follows the loud clicks both times, never the quiet off-beats between them
    wave, loud = accented(30.0, 117.0, first_beat_s)
    beats = beat_tracker.track_beats(wave, SR).times_s
    assert np.all(matched_errors(beats, loud[1:-1]) < 0.010)  # every loud click but the ends has its beat
    assert np.all(matched_errors(loud, beats) < 0.010)  # and every beat is on a loud click
    assert matched_errors(loud + 30.0 / 117.0, beats).min() > 0.2  # none on a quiet one


def test_features_keep_float_beat_times_and_mark_their_nearest_frames():
    wave, clicks = click_track(12.0, 44100, bpm=123.0, offset_s=0.3)
    feats = audio.extract_features(wave, 44100)
    assert feats.beat_times.dtype == np.float64 and len(feats.beat_times) == len(feats.beat_frames)
    np.testing.assert_array_equal(feats.beat_frames, np.floor(feats.beat_times * 30 + 0.5).astype(np.int64))
    assert np.any(np.abs(feats.beat_positions - feats.beat_frames) > 0.1)  # fractions of a frame are kept
    np.testing.assert_allclose(feats.beat_positions, feats.beat_times * 30)
    beat_col = feats.features[:, audio.FEATURE_SLICES["beats"]][:, 0]
    np.testing.assert_array_equal(np.flatnonzero(beat_col), feats.beat_frames)
    assert feats.features.shape == (360, audio.FEATURE_DIM)  # the model's layout is unchanged
    assert np.all(matched_errors(feats.beat_times, clicks[1:-1]) < 0.010)
    # features built without float times (older callers) fall back to the frames
    plain = audio.MusicFeatures(feats.features, feats.beat_frames, 30, feats.tempo_bpm, feats.duration_s)
    np.testing.assert_allclose(plain.beat_times, feats.beat_frames / 30)


def test_the_feature_cache_keeps_the_float_beat_times(tmp_path):
    wave, _ = click_track(3.0, 22050, bpm=97.0)
    path = write(tmp_path / "clicks.wav", wave, 22050)
    first = feature_cache.cached_music_features(path, cache=tmp_path / "cache")
    again = feature_cache.cached_music_features(path, cache=tmp_path / "cache")
    np.testing.assert_array_equal(first.beat_times, again.beat_times)
    assert len(again.beat_times) == len(again.beat_frames) > 0


def test_beat_snapping_anchors_on_fractional_music_beats():
    # music beats 29.6 and 60.4 frames: the anchors keep the fractions instead of rounding them
    a = beat_snap.snap_anchors(np.array([31.0, 59.0]), np.array([29.6, 60.4]), 120, 30)
    np.testing.assert_allclose(a, [[0, 0], [29.6, 31.0], [60.4, 59.0], [119, 119]])
    times = beat_snap.snap_times(np.array([31.0, 59.0]), np.array([29.6, 60.4]), 120, 30)
    assert np.interp(29.6, np.arange(120), times) == pytest.approx(31.0, abs=0.05)


def test_generation_snaps_to_the_float_beat_times(tiny_checkpoint, tmp_path, monkeypatch):
    from troupe.generate.generator import DanceGenerator
    from troupe.synth import music_synth

    song = music_synth.write_wav(music_synth.synthesize("latin", 4.0, seed=3, tempo_bpm=103.0), tmp_path / "s.wav")
    seen = []
    real = beat_snap.snap_dance
    monkeypatch.setattr(beat_snap, "snap_dance", lambda *a, **k: (seen.append(a[4]), real(*a, **k))[1])
    DanceGenerator.from_checkpoint(tiny_checkpoint).generate(song, dancers=2, seed=0, sway=False)
    feats = audio.music_features(song)
    assert len(seen) == 1
    np.testing.assert_allclose(seen[0], feats.beat_positions)
    assert np.any(np.abs(seen[0] - np.round(seen[0])) > 0.05)


@pytest.mark.parametrize("seconds", [0.1, 0.5, MIN_MUSIC_SECONDS - 0.01])
def test_music_shorter_than_the_minimum_is_refused_in_one_line_without_library_warnings(tmp_path, seconds):
    wave, _ = click_track(seconds, 22050, offset_s=0.02)
    path = write(tmp_path / "blip.wav", wave, 22050)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(TroupeError) as info:
            audio.music_features(path)
    message = str(info.value)
    assert "blip.wav" in message and f"{seconds:.2f} s" in message and "\n" not in message
    assert f"at least {MIN_MUSIC_SECONDS:g} s" in message


def test_the_shortest_music_taken_gives_features_without_library_warnings(tmp_path):
    wave, _ = click_track(MIN_MUSIC_SECONDS, 22050, bpm=120.0, offset_s=0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        feats = audio.music_features(write(tmp_path / "short.wav", wave, 22050))
    assert feats.num_frames == 30 and feats.features.shape == (30, audio.FEATURE_DIM)


def test_silence_and_noise_give_no_beats_or_finite_ones():
    assert beat_tracker.track_beats(np.zeros(SR * 2, np.float32), SR).times_s.size == 0
    noise = np.random.default_rng(0).uniform(-0.5, 0.5, SR * 3).astype(np.float32)
    beats = beat_tracker.track_beats(noise, SR)
    assert np.all(np.isfinite(beats.times_s)) and np.all(np.diff(beats.times_s) > 0)
    assert beat_tracker.beat_tempo(np.array([1.0])) == 0.0
