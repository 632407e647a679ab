"""Benchmark: are troupe's music beats on the beat? Real songs and synthetic tracks of known beats.

For each track, three beat trackers:

* ``troupe before``: what ``troupe.music.audio`` did before its own tracker (``troupe.music.beat_tracker``):
  librosa's ``beat_track`` on the 30-fps onset envelope of the features, beats on whole frames
  (recomputed here from those three librosa calls);
* ``troupe``: the beats ``troupe.music.audio.extract_features`` returns now (``beat_times``, float s);
* ``librosa``: ``librosa.beat.beat_track`` on the raw audio at 22050 Hz (its defaults).

Scores per tracker and track, on the percussive part of the audio (``librosa.effects.hpss``) and
its onset strength (``librosa.onset.onset_strength``, n_fft 2048, hop 128 at 22050 Hz: 5.8 ms):

* ``ratio``: mean onset strength on the beats over the mean half a beat later (each beat's
  midpoint to the next beat; the last beat uses the interval before it), read off the envelope by
  linear interpolation. Above 1: the beats sit on the percussion, not between it.
* ``ratio_window``: the same with each value the envelope's maximum within +-1/60 s (half a frame
  at 30 fps) of the instant. The strict ratio moves by a factor of two when all beats move by 10
  ms (the envelope's peaks are a few hops wide), far less than a motion frame.
* ``ratio_short``: the strict ratio on the onset strength with a 23-ms window (n_fft 512, hop 64):
  where the peaks fall depends on the window (librosa's 93-ms default puts them 10-15 ms after
  the true onsets of the synthetic tracks, 512 within 6 ms), and so does which tracker wins.
* ``onset_ms``: a measure with no envelope: where the percussive part's energy, averaged over
  the beats in 2-ms bins from -80 to +100 ms, first reaches half its peak, relative to the
  beats. Near 0: the beats are at the percussive onsets; positive: the beats come early.
* ``tempo_bpm``, ``beats``, ``seconds`` (the tracker's time; for ``troupe``, ``track_beats`` alone
  on the feature-rate wave, after one warm-up call).
* Synthetic tracks (``troupe.synth.music_synth``, true beats known): ``error_ms``, the median
  absolute distance from each tracked beat to the nearest true beat, ``bias_ms`` the median signed
  one, and ``hits``, the fraction of true beats with a tracked beat within 50 ms.

Usage (songs default to the MP3s of Debian's ``asc-music``, ``apt-get install asc-music``, when
present; they are not part of the repository):

    python benchmarks/beats.py [SONG ...] [--synth-seconds 60] --out benchmarks/results/beats.json
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import librosa
import numpy as np

from troupe import __version__
from troupe.music import audio, beat_tracker
from troupe.synth import music_synth

ASC_MUSIC = Path("/usr/share/games/asc/music")
SR = 22050
ENV_HOP = 128
WINDOW_S = 1.0 / 60.0
HIT_S = 0.05
#: Synthetic tracks: (style, tempo), tempi mostly not a whole number of frames at 30 fps.
SYNTH = (("house", 123.0), ("hiphop", 91.0), ("rock", 137.0), ("ballad", 87.0), ("latin", 103.0), ("house", 128.0))
METHODS = ("troupe before", "troupe", "librosa")


def old_troupe_beats(wave: np.ndarray, sr: int, fps: int = 30) -> tuple[float, np.ndarray]:
    """The tracker of troupe before ``troupe.music.beat_tracker``: beat_track on the feature envelope."""
    feat_sr = audio.feature_sample_rate(fps)
    y = librosa.resample(wave, orig_sr=sr, target_sr=feat_sr) if sr != feat_sr else wave
    log_mel = librosa.power_to_db(librosa.feature.melspectrogram(y=y, sr=feat_sr, hop_length=audio.HOP_LENGTH))
    env = librosa.onset.onset_strength(S=log_mel, sr=feat_sr, hop_length=audio.HOP_LENGTH)
    tempo, frames = librosa.beat.beat_track(onset_envelope=env, sr=feat_sr, hop_length=audio.HOP_LENGTH)
    return float(np.asarray(tempo).reshape(-1)[0]), np.asarray(frames, dtype=np.float64) / fps


def librosa_beats(y22: np.ndarray) -> tuple[float, np.ndarray]:
    tempo, times = librosa.beat.beat_track(y=y22, sr=SR, units="time")
    return float(np.asarray(tempo).reshape(-1)[0]), np.asarray(times, dtype=np.float64)


def troupe_beats(wave: np.ndarray, sr: int) -> tuple[float, np.ndarray]:
    feats = audio.extract_features(wave, sr)
    return feats.tempo_bpm, feats.beat_times


def percussive_envelopes(y22: np.ndarray) -> dict:
    """Of the percussive part: onset strength with librosa's default window (``default``: values,
    times in s) and with a 23-ms one (``short``), and the power per sample (``power``)."""
    percussive = librosa.effects.percussive(y22)
    out = {"power": percussive.astype(np.float64) ** 2}
    for name, n_fft, hop in (("default", 2048, ENV_HOP), ("short", 512, 64)):
        env = librosa.onset.onset_strength(y=percussive, sr=SR, hop_length=hop, n_fft=n_fft)
        out[name] = (env, librosa.frames_to_time(np.arange(len(env)), sr=SR, hop_length=hop))
    return out


def half_beat_later(beats: np.ndarray) -> np.ndarray:
    gaps = np.diff(beats)
    return beats + 0.5 * np.append(gaps, gaps[-1])


def window_max(env: np.ndarray, times: np.ndarray, at: np.ndarray, half_width: float) -> np.ndarray:
    lo = np.searchsorted(times, at - half_width)
    hi = np.searchsorted(times, at + half_width, side="right")
    return np.array([env[a:max(b, a + 1)].max() if a < len(env) else 0.0 for a, b in zip(lo, hi)])


def strict_ratio(beats: np.ndarray, env: np.ndarray, times: np.ndarray) -> float:
    return float(np.interp(beats, times, env).mean() / np.interp(half_beat_later(beats), times, env).mean())


def ratios(beats: np.ndarray, envelopes: dict) -> dict[str, float]:
    if len(beats) < 2:
        return {"ratio": float("nan"), "ratio_window": float("nan"), "ratio_short": float("nan"),
                "onset_ms": float("nan")}
    env, times = envelopes["default"]
    later = half_beat_later(beats)
    window = window_max(env, times, beats, WINDOW_S).mean() / window_max(env, times, later, WINDOW_S).mean()
    return {"ratio": strict_ratio(beats, env, times), "ratio_window": float(window),
            "ratio_short": strict_ratio(beats, *envelopes["short"]), "onset_ms": onset_ms(beats, envelopes["power"])}


def onset_ms(beats: np.ndarray, power: np.ndarray, lo: float = -0.08, hi: float = 0.1, step: float = 0.002) -> float:
    """Where the beat-averaged percussive power (2-ms bins from ``lo`` to ``hi`` s) first reaches half
    its peak, in ms from the beats."""
    bins = np.arange(lo, hi, step)
    starts = np.round((beats[:, None] + bins[None, :]) * SR).astype(np.int64)
    ok = (starts[:, 0] >= 0) & (starts[:, -1] + int(step * SR) < len(power))
    cumulative = np.concatenate(([0.0], np.cumsum(power)))
    n = int(step * SR)
    profile = (cumulative[starts[ok] + n] - cumulative[starts[ok]]).mean(axis=0)
    return float(1000 * bins[np.argmax(profile >= 0.5 * profile.max())])


def against_truth(beats: np.ndarray, true: np.ndarray) -> dict[str, float]:
    nearest = true[np.argmin(np.abs(beats[:, None] - true[None, :]), axis=1)]
    hits = np.abs(true[:, None] - beats[None, :]).min(axis=1) <= HIT_S
    return {"error_ms": float(1000 * np.median(np.abs(beats - nearest))),
            "bias_ms": float(1000 * np.median(beats - nearest)), "hits": float(hits.mean())}


def score_track(name: str, wave: np.ndarray, sr: int, true: np.ndarray | None) -> dict:
    y22 = librosa.resample(wave, orig_sr=sr, target_sr=SR) if sr != SR else wave
    envelopes = percussive_envelopes(y22)
    feat_wave = librosa.resample(wave, orig_sr=sr, target_sr=audio.feature_sample_rate())
    row = {"track": name, "seconds": round(len(wave) / sr, 2)}
    runs = {"troupe before": lambda: old_troupe_beats(wave, sr), "troupe": lambda: troupe_beats(wave, sr),
            "librosa": lambda: librosa_beats(y22)}
    for method, run in runs.items():
        tempo, beats = run()
        start = time.perf_counter()
        if method == "troupe":
            beat_tracker.track_beats(feat_wave, audio.feature_sample_rate())
        else:
            run()
        result = {**ratios(beats, envelopes), "tempo_bpm": round(tempo, 2), "beats": int(len(beats)),
                  "seconds": round(time.perf_counter() - start, 3)}
        if true is not None and len(beats):
            result.update(against_truth(beats, true))
        row[method] = result
    return row


def default_songs() -> list[Path]:
    return sorted(ASC_MUSIC.glob("*.mp3")) if ASC_MUSIC.is_dir() else []


def markdown(rows: list[dict]) -> str:
    lines = ["| track | " + " | ".join(f"{m}: ratio / window / short / onset ms / BPM" for m in METHODS) + " |",
             "|---" * (len(METHODS) + 1) + "|"]
    for row in rows:
        cells = []
        for m in METHODS:
            r = row[m]
            cell = (f"{r['ratio']:.2f} / {r['ratio_window']:.2f} / {r['ratio_short']:.2f} / {r['onset_ms']:+.0f} / "
                    f"{r['tempo_bpm']:.1f}")
            if "error_ms" in r:
                cell += f" ({r['error_ms']:.0f} ms)"
            cells.append(cell)
        lines.append(f"| {row['track']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


SCORES = ("ratio", "ratio_window", "ratio_short", "onset_ms")


def summary(rows: list[dict], songs: int) -> dict:
    """Per tracker: median and minimum of each score over the songs, median error over the synthetic tracks."""
    out = {}
    for m in METHODS:
        real, synth = rows[:songs], rows[songs:]
        out[m] = {f"{stat}_{k}_songs": round(float(fn([r[m][k] for r in real])), 3) if real else None
                  for k in SCORES for stat, fn in (("median", np.median), ("min", np.min))}
        errors = [r[m]["error_ms"] for r in synth]
        out[m]["median_error_ms_synth"] = round(float(np.median(errors)), 1) if errors else None
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("songs", nargs="*", type=Path, help="audio files (default: asc-music's MP3s if installed)")
    parser.add_argument("--synth-seconds", type=float, default=60.0)
    parser.add_argument("--out", type=Path, default=Path("benchmarks/results/beats.json"))
    args = parser.parse_args()
    warnings.filterwarnings("ignore", category=UserWarning)  # audioread / PySoundFile notes on MP3s
    songs = args.songs or default_songs()
    troupe_beats(np.random.default_rng(0).uniform(-0.5, 0.5, 3 * SR).astype(np.float32), SR)  # numba warm-up
    rows = []
    for path in songs:
        wave, sr = audio.load_audio(path)
        rows.append(score_track(path.name, wave, sr, None))
        print(markdown(rows[-1:]).splitlines()[-1], flush=True)
    for k, (style, bpm) in enumerate(SYNTH):
        track = music_synth.synthesize(style, args.synth_seconds, seed=10 + k, tempo_bpm=bpm)
        rows.append(score_track(f"synth {style} {bpm:g} BPM", track.wave, track.sr, track.beat_times))
        print(markdown(rows[-1:]).splitlines()[-1], flush=True)
    result = {"troupe_version": __version__, "librosa_version": librosa.__version__,
              "envelope": f"percussive onset strength, n_fft 2048, hop {ENV_HOP} at {SR} Hz (short: n_fft 512, hop 64)",
              "window_s": WINDOW_S, "synth_seconds": args.synth_seconds,
              "summary": summary(rows, len(songs)), "tracks": rows}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1) + "\n")
    print()
    print(markdown(rows))
    print()
    for m, s in result["summary"].items():
        print(f"{m}: " + ", ".join(f"{k} {v}" for k, v in s.items()))


if __name__ == "__main__":
    main()
