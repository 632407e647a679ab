"""The music beat tracker: beat times in seconds, to a fraction of a motion frame.

Beats are tracked on fine onset envelopes (:data:`ENVELOPE_RATE_HZ` values per second, a
quarter of a 30-fps frame per step), never on the 30-fps feature frames, and are kept as float
seconds; the tempo is not tied to any frame grid. The method is dynamic-programming beat tracking
(Ellis, "Beat tracking by dynamic programming", JNMR 2007) with a global tempo from the
autocorrelation, written here so that the period stays a real number:

1. Onset envelopes: librosa's spectral flux of the log-mel spectrogram at a hop of ``sr /
   ENVELOPE_RATE_HZ`` samples, with a short window (:data:`SHORT_WINDOW_HOPS`, 33 ms: sharp in
   time) and a long one (:data:`LONG_WINDOW_HOPS`, 133 ms: fine in frequency, so a kick drum
   stands out from the hi-hats between the beats). Entry ``i`` is the rise from frame ``i - 1``
   to frame ``i``, so it belongs to time ``(i - 1/2) * hop / sr``. Their sum, each over its
   standard deviation, guides steps 2 and 3.
2. Tempo: the autocorrelation over the lags of 30-300 BPM, weighted by a log-normal prior around
   :data:`PRIOR_BPM` (one octave wide); the best lag is refined by the parabola through it and
   its neighbours, so the period is a fraction of an envelope step.
3. Beats: the beat sequence that maximises the onset strength on its beats minus
   ``TIGHTNESS * log(interval / period)^2`` per interval, found by dynamic programming; weak
   beats at the two ends (silence, fades) are dropped.
4. Timing: each beat moves to the strongest onset of the short-window envelope from
   :data:`REFINE_BEFORE_S` before it to :data:`REFINE_AFTER_S` after it (the long window's peaks
   come late), refined by the parabola through that peak and its neighbours. On synthetic
   tracks of known beats this puts beats within about 10 ms of the true onsets
   (``benchmarks/beats.py``).
5. Reported tempo: 60 over the mean interval between consecutive beats within 20 % of the
   median interval, so that it follows the beats (and is exact on a steady track).

:mod:`troupe.music.audio` runs it on the feature-rate wave: the features keep the float times (beat
snapping's music beats) and mark each beat's nearest frame in the beats column (the model's input,
and the music beats of ``troupe evaluate``'s BAS and MMC, which are defined on whole frames).
"""

from __future__ import annotations

from dataclasses import dataclass

import librosa
import numpy as np
from scipy.ndimage import gaussian_filter1d

#: Onset envelope values per second (hop = sr / this, rounded).
ENVELOPE_RATE_HZ = 120.0
#: The onset envelopes' analysis windows, in hops (33 ms and 133 ms).
SHORT_WINDOW_HOPS = 4
LONG_WINDOW_HOPS = 16
#: Where a beat's onset is looked for on the short-window envelope, around the tracked beat (s).
REFINE_BEFORE_S = 0.06
REFINE_AFTER_S = 0.02
#: Centre (BPM) of the log-normal tempo prior, and its width in octaves.
PRIOR_BPM = 120.0
PRIOR_OCTAVES = 1.0
#: Tempi considered (BPM).
MIN_BPM, MAX_BPM = 30.0, 300.0
#: Cost of an interval that is not the period: TIGHTNESS * log(interval / period)^2 (onset units
#: are the envelope's standard deviation, as in librosa's beat_track, whose default is the same).
TIGHTNESS = 100.0
#: Beats at either end whose onset strength is below this fraction of the RMS strength on the beats
#: are dropped.
TRIM_FRACTION = 0.5
#: Beat intervals within this fraction of the median count towards the reported tempo.
TEMPO_TOLERANCE = 0.2


@dataclass(frozen=True)
class Beats:
    """Tracked beats: ``times_s`` float64 (B,) increasing seconds; ``tempo_bpm`` 0.0 without beats."""

    times_s: np.ndarray
    tempo_bpm: float


def onset_envelope(wave: np.ndarray, sr: int, window_hops: int = SHORT_WINDOW_HOPS) -> tuple[np.ndarray, float, float]:
    """A fine onset envelope of a mono wave with a window of ``window_hops`` hops: (values (E,)
    float64 over their standard deviation, values per second, the time in seconds of value 0)."""
    hop = max(1, int(round(sr / ENVELOPE_RATE_HZ)))
    env = librosa.onset.onset_strength(y=np.asarray(wave, dtype=np.float32), sr=sr, hop_length=hop,
                                       n_fft=window_hops * hop).astype(np.float64)
    return env / (env.std() or 1.0), sr / hop, -0.5 * hop / sr


def tempo_period(envelope: np.ndarray, rate: float) -> float:
    """The beat period in envelope steps (a real number) from the autocorrelation of ``envelope``
    (E,) at ``rate`` steps per second; 0.0 when the envelope is too short or flat."""
    x = envelope - envelope.mean()
    n = len(x)
    lo, hi = int(np.floor(60.0 * rate / MAX_BPM)), int(np.ceil(60.0 * rate / MIN_BPM))
    hi = min(hi, n - 2)
    if n < 4 or hi <= max(lo, 1) or not np.any(x):
        return 0.0
    size = 1 << int(np.ceil(np.log2(2 * n)))
    spectrum = np.fft.rfft(x, size)
    ac = np.fft.irfft(spectrum * np.conj(spectrum), size)[:n] / np.arange(n, 0, -1)
    lags = np.arange(max(lo, 1), hi + 1)
    prior = np.exp(-0.5 * (np.log2(60.0 * rate / lags / PRIOR_BPM) / PRIOR_OCTAVES) ** 2)
    best = int(lags[np.argmax(ac[lags] * prior)])
    return best + _parabola_offset(ac[best - 1], ac[best], ac[best + 1])


def _parabola_offset(before, at, after):
    """Where the parabola through (-1, before), (0, at), (1, after) peaks, in [-1/2, 1/2] (0 where
    it has no maximum); works on scalars and arrays alike."""
    curve = before - 2.0 * at + after
    safe = np.where(curve < 0, curve, -1.0)
    return np.clip(np.where(curve < 0, 0.5 * (before - after) / safe, 0.0), -0.5, 0.5)


def best_beats(strength: np.ndarray, period: float, tightness: float = TIGHTNESS) -> np.ndarray:
    """Envelope steps (B,) int64 of the beat sequence maximising the sum of ``strength`` (E,) on its
    beats minus ``tightness * log(interval / period)^2`` per interval (intervals from period / 2
    to 2 * period steps).

    The score of a sequence ending at step ``i`` only looks back at least period / 2 steps, so a
    block of that many steps is scored at once from the steps before it.
    """
    n = len(strength)
    shortest = max(1, int(round(period / 2)))
    lags = np.arange(shortest, max(shortest, int(round(2 * period))) + 1)
    cost = tightness * np.log(lags / period) ** 2
    score = strength.astype(np.float64, copy=True)
    back = np.full(n, -1, dtype=np.int64)
    for start in range(shortest, n, shortest):
        steps = np.arange(start, min(n, start + shortest))
        prev = steps[:, None] - lags[None, :]
        gain = np.where(prev >= 0, score[np.maximum(prev, 0)] - cost[None, :], -np.inf)
        pick = np.argmax(gain, axis=1)
        best = gain[np.arange(len(steps)), pick]
        linked = best > 0  # a sequence starts afresh where no earlier one adds anything
        score[steps] += np.where(linked, best, 0.0)
        back[steps] = np.where(linked, prev[np.arange(len(steps)), pick], -1)
    tail = max(0, n - int(round(period)))
    beats = [tail + int(np.argmax(score[tail:]))]
    while back[beats[-1]] >= 0:
        beats.append(int(back[beats[-1]]))
    return np.array(beats[::-1], dtype=np.int64)


def track_beats(wave: np.ndarray, sr: int) -> Beats:
    """Beats of a mono wave (N,) at ``sr`` Hz: times in seconds (floats) and the tempo."""
    short, rate, t0 = onset_envelope(wave, sr, SHORT_WINDOW_HOPS)
    long = onset_envelope(wave, sr, LONG_WINDOW_HOPS)[0]
    n = min(len(short), len(long))
    guide = short[:n] + long[:n]
    period = tempo_period(guide, rate)
    if period <= 0:
        return Beats(np.zeros(0), 0.0)
    strength = gaussian_filter1d(guide, period / 32.0, mode="constant")
    steps = best_beats(strength, period)
    on_beat = strength[steps]
    strong = np.flatnonzero(on_beat >= TRIM_FRACTION * np.sqrt(np.mean(on_beat ** 2)))
    steps = steps[strong[0]:strong[-1] + 1] if strong.size else steps[:0]
    times = t0 + onset_steps(gaussian_filter1d(short[:n], 1.0, mode="constant"), steps, rate) / rate
    times = times[times >= 0.0]
    times = times[np.concatenate(([True], np.diff(times) > 0))] if times.size else times
    return Beats(times, beat_tempo(times))


def onset_steps(onsets: np.ndarray, steps: np.ndarray, rate: float) -> np.ndarray:
    """Each of ``steps`` (B,) moved to the peak of ``onsets`` (E,) from REFINE_BEFORE_S before it to
    REFINE_AFTER_S after it, to a fraction of a step: (B,) float64."""
    if steps.size == 0:
        return np.zeros(0)
    offsets = np.arange(-int(round(REFINE_BEFORE_S * rate)), int(round(REFINE_AFTER_S * rate)) + 1)
    window = np.clip(steps[:, None] + offsets[None, :], 1, len(onsets) - 2)
    peak = window[np.arange(len(steps)), np.argmax(onsets[window], axis=1)]
    return peak + _parabola_offset(onsets[peak - 1], onsets[peak], onsets[peak + 1])


def beat_tempo(times_s: np.ndarray) -> float:
    """Tempo (BPM) of beat times: 60 over the mean of the intervals within TEMPO_TOLERANCE of the
    median interval; 0.0 for fewer than two beats."""
    gaps = np.diff(np.asarray(times_s, dtype=np.float64))
    if gaps.size == 0:
        return 0.0
    regular = gaps[np.abs(gaps - np.median(gaps)) <= TEMPO_TOLERANCE * np.median(gaps)]
    return float(60.0 / regular.mean())
