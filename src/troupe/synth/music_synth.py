"""Synthetic music with drums, bass and chords, and its true beats, bars and sections.

Real group-dance datasets cannot be downloaded, so troupe's synthetic dataset needs
music that a feature extractor (librosa onsets, MFCC, chroma, beat tracking) sees
as real, while its beat grid and section energies are known exactly.

A track is 4/4 at a fixed tempo, counted in sixteenth-note steps (16 a bar); its
first downbeat is at t = 0. It is split into sections (intro / verse / chorus /
break) of whole bars, the last one cut at the end of the track. A section's
energy in [0, 1] scales every instrument's level (by 0.25 + 0.75 * energy) and sets
the density: below 0.3 no kick, below 0.45 no snare, bass or percussion, from 0.75
up the hi-hats double and a crash opens the section. Chords follow one of a few
progressions in a random major key, one chord a bar.

Every function is pure in (parameters, seed). Times are seconds; waves are mono
float32 at ``sr`` Hz.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from troupe.fileio import atomic_path

_STEPS = 16  # sixteenth-note steps in a 4/4 bar
_TABLE = 2048  # samples in one wavetable cycle (a power of two)
_RAMP_S = 0.5  # width of the energy ramp across a section boundary, seconds
_KICK_E, _FULL_E, _PEAK_E = 0.3, 0.45, 0.75  # energy thresholds, see the module docstring
_PEAK = 0.9  # peak of the normalised mix
_LEVEL = {"kick": 1.0, "snare": 0.6, "hat": 0.22, "open": 0.18, "perc": 0.3, "crash": 0.25,
          "bass": 0.55, "chord": 0.3}
_PITCH_NAMES = ("C", "C#", "D", "D#", "E", "F", "F#", "G", "G#", "A", "A#", "B")

#: Chord progressions, one chord a bar, as (root, third) semitones above the major key's tonic.
_PROGRESSIONS: tuple[tuple[tuple[int, int], ...], ...] = (
    ((0, 4), (7, 4), (9, 3), (5, 4)),  # I V vi IV
    ((9, 3), (5, 4), (0, 4), (7, 4)),  # vi IV I V
    ((0, 4), (9, 3), (5, 4), (7, 4)),  # I vi IV V
    ((2, 3), (7, 4), (0, 4), (0, 4)),  # ii V I I
    ((9, 3), (7, 4), (5, 4), (7, 4)),  # vi V IV V
    ((0, 4), (5, 4), (0, 4), (7, 4)),  # I IV I V
)

#: Section kinds: name, choices of length in bars, energy range. Tracks open with the
#: intro, then cycle through the rest.
_INTRO = ("intro", (1, 2), (0.3, 0.4))
_CYCLE = (("verse", (2, 4), (0.45, 0.6)), ("chorus", (2, 4), (0.8, 1.0)), ("break", (1, 2), (0.1, 0.25)))


def _partials(shape: str, n: int, cutoff: float) -> tuple[float, ...]:
    """Amplitudes of partials 1..n of a sine/saw/square through a 2-pole lowpass at partial ``cutoff``."""
    k = np.arange(1, n + 1)
    base = {"sine": (k == 1) * 1.0, "saw": 1.0 / k, "square": (k % 2) / k}[shape]
    return tuple(float(a) for a in base / np.sqrt(1 + (k / cutoff) ** 4))


@dataclass(frozen=True)
class _Voice:
    """A pitched instrument: one wavetable cycle under an attack/decay/sustain/gate envelope.

    ``harmonics`` are partial amplitudes; ``attack``, ``decay`` (time constant) and
    ``release`` are seconds, ``sustain`` a level in [0, 1]; a note lasts ``gate`` times
    the gap to the next hit of its pattern; ``low_midi`` is the bottom of its one-octave
    range; ``detune`` (fraction) adds a second detuned oscillator; ``drive`` > 0 saturates.
    """

    harmonics: tuple[float, ...]
    attack: float
    decay: float
    sustain: float
    release: float
    gate: float
    low_midi: int
    detune: float = 0.0
    drive: float = 0.0


@dataclass(frozen=True)
class _Kit:
    """Drum one-shots. ``kick`` = (start Hz, end Hz (retuned to the key), sweep s, decay s);
    ``snare_tone`` Hz (0: a clap, noise only) with noise in ``snare_band`` Hz; decays in
    seconds (the open hat rings 5x the closed one); ``perc`` partials in Hz (a wood block...)."""

    kick: tuple[float, float, float, float]
    snare_tone: float
    snare_band: tuple[float, float]
    snare_decay: float
    hat_decay: float
    perc: tuple[float, ...]
    perc_decay: float


@dataclass(frozen=True)
class _Style:
    """A style: tempo range (BPM), swing (delay of odd sixteenths, in sixteenths), 16-step
    patterns ('X' accent, 'x' hit, 'o' open hat; bass 'r' root, 'f' fifth, 'o' octave),
    the kit and the bass and chord voices; ``power`` plays root-fifth-octave chords."""

    tempo: tuple[float, float]
    swing: float
    kick: str
    snare: str
    hat: str
    perc: str
    bass: str
    chord: str
    kit: _Kit
    bass_voice: _Voice
    chord_voice: _Voice
    power: bool = False


_ORGAN = (1.0, 0.7, 0.5, 0.35, 0.0, 0.25, 0.0, 0.2)
_EPIANO = (1.0, 0.08, 0.3, 0.0, 0.0, 0.0, 0.12)
_STYLES: dict[str, _Style] = {
    "house": _Style(
        (118, 128), 0.0, "X...X...X...X...", "....X.......X...", "..o...o...o...o.", "...x..x....x..x.",
        "..r...r...r...o.", "x.....x.....x...",
        _Kit((160, 48, 0.025, 0.28), 0, (900, 3500), 0.12, 0.035, (3200.0,), 0.015),
        _Voice(_partials("saw", 12, 4), 0.004, 0.15, 0.5, 0.03, 0.8, 33),
        _Voice(_ORGAN, 0.004, 0.18, 0.2, 0.04, 0.6, 60)),
    "hiphop": _Style(
        (84, 98), 0.35, "X......x..X.....", "....X.......X...", "x.x.x.x.x.x.x.x.", "",
        "r.........r.....", "x.......x.......",
        _Kit((110, 42, 0.05, 0.55), 190, (1200, 6000), 0.16, 0.05, (), 0.0),
        _Voice(_partials("sine", 1, 1), 0.006, 0.8, 0.3, 0.1, 0.95, 28),
        _Voice(_EPIANO, 0.005, 0.9, 0.25, 0.15, 0.95, 55)),
    "latin": _Style(
        (94, 110), 0.1, "X...X...X...X...", "...x..x....x..x.", "x.x.x.x.x.x.x.x.", "X..X..X...X.X...",
        "...r..f....r..f.", "x...x...x...x...",
        _Kit((130, 55, 0.02, 0.2), 330, (2000, 8000), 0.08, 0.03, (1750.0, 2900.0), 0.03),
        _Voice(_partials("square", 9, 3), 0.005, 0.3, 0.4, 0.04, 0.9, 33),
        _Voice(_partials("saw", 14, 7), 0.002, 0.12, 0.0, 0.03, 0.7, 60)),
    "ballad": _Style(
        (80, 94), 0.0, "X.......x.X.....", "....x.......x...", "x.x.x.x.x.x.x.x.", "",
        "r.......f.......", "x.......x.......",
        _Kit((90, 45, 0.04, 0.4), 210, (700, 3000), 0.2, 0.06, (), 0.0),
        _Voice(_partials("saw", 6, 1.5), 0.02, 1.0, 0.6, 0.15, 0.95, 33),
        _Voice(_partials("saw", 10, 2.5), 0.25, 1.5, 0.7, 0.35, 1.0, 55, detune=0.004)),
    "rock": _Style(
        (120, 148), 0.0, "X.......X.X.....", "....X.......X...", "x.x.x.x.x.x.x.x.", "",
        "r.r.r.r.r.r.r.r.", "x..x..x.x...x...",
        _Kit((120, 60, 0.015, 0.22), 230, (1500, 9000), 0.14, 0.09, (), 0.0),
        _Voice(_partials("square", 11, 5), 0.003, 0.25, 0.6, 0.03, 0.85, 28),
        _Voice(_partials("saw", 16, 8), 0.003, 0.5, 0.6, 0.03, 0.9, 43, drive=4.0), power=True),
}

#: The styles :func:`synthesize` knows.
STYLES: tuple[str, ...] = tuple(_STYLES)


@dataclass(frozen=True)
class Section:
    """A part of a track: [start_s, end_s) seconds, a name, an energy in [0, 1]."""

    start_s: float
    end_s: float
    name: str
    energy: float


@dataclass(frozen=True, eq=False)
class Track:
    """A synthetic music track and its ground truth.

    ``wave`` (S,) float32 mono in [-1, 1] at ``sr`` Hz; ``beat_times`` (B,) and
    ``downbeat_times`` (bar starts) float64 seconds; ``sections`` cover [0, S / sr)
    without gaps; ``key`` names the major key of the chord progression.
    """

    wave: np.ndarray
    sr: int
    tempo_bpm: float
    style: str
    key: str
    beat_times: np.ndarray
    downbeat_times: np.ndarray
    sections: tuple[Section, ...]

    @property
    def duration_s(self) -> float:
        """Length of the track in seconds."""
        return len(self.wave) / self.sr

    def energy_at(self, times_s: np.ndarray | float) -> np.ndarray:
        """Section energy at ``times_s`` (any shape, seconds), ramped linearly over
        ``_RAMP_S`` seconds centred on each section boundary; float64, same shape."""
        bounds = np.array([s.start_s for s in self.sections[1:]])
        energy = np.array([s.energy for s in self.sections])
        knots_t = np.concatenate(([0.0], np.stack((bounds - _RAMP_S / 2, bounds + _RAMP_S / 2), 1).ravel()))
        knots_e = np.concatenate((energy[:1], np.stack((energy[:-1], energy[1:]), 1).ravel()))
        return np.interp(np.asarray(times_s, dtype=np.float64), knots_t, knots_e)


def _hits(pattern: str, marks: str) -> np.ndarray:
    """(16,) velocities of the steps of ``pattern`` whose character is in ``marks``."""
    return np.array([(c in marks) * (1.0 if c.isupper() else 0.7) for c in pattern.ljust(_STEPS, ".")])


def _noise_shot(rng: np.random.Generator, sr: int, length_s: float, band: tuple[float, float],
                decay_s: float) -> np.ndarray:
    """Band-passed white noise (Hz band) under an exponential decay; (round(length_s * sr),)."""
    from scipy import signal  # here: `troupe --help` reads STYLES without scipy

    n = round(length_s * sr)
    sos = signal.butter(2, (min(band[0], 0.4 * sr), min(band[1], 0.475 * sr)), "bandpass", fs=sr, output="sos")
    return signal.sosfilt(sos, rng.standard_normal(n)) * np.exp(-np.arange(n) / (sr * decay_s))


def _drum_shots(kit: _Kit, tonic: int, rng: np.random.Generator, sr: int) -> dict[str, np.ndarray]:
    """One-shot sounds (peak 1) keyed like ``_LEVEL``'s drum entries; the kick's tail is
    tuned to the nearest note of pitch class ``tonic``, as producers tune 808s to the key."""
    t = np.arange(round(0.6 * sr)) / sr
    f0, f1, sweep, decay = kit.kick
    near = round(69 + 12 * math.log2(f1 / 440))
    f1 = float(_midi_hz(near + (tonic - near + 6) % 12 - 6))
    freq = f1 + (f0 - f1) * np.exp(-t / sweep)
    kick = np.sin(2 * np.pi * np.cumsum(freq) / sr) * np.exp(-t / decay)
    kick += 0.6 * rng.standard_normal(t.size) * np.exp(-t / 0.004)
    ts = t[: round(0.4 * sr)]
    snare = _noise_shot(rng, sr, 0.4, kit.snare_band, kit.snare_decay)
    snare = snare / np.abs(snare).max() + np.sin(2 * np.pi * kit.snare_tone * ts) * np.exp(-ts / 0.05)
    shots = {
        "kick": kick,
        "snare": snare,
        "hat": _noise_shot(rng, sr, 0.15, (7000, 16000), kit.hat_decay),
        "open": _noise_shot(rng, sr, 0.6, (6000, 16000), 5 * kit.hat_decay),
        "crash": _noise_shot(rng, sr, 2.0, (3500, 16000), 0.7),
    }
    if kit.perc:
        tp = t[: round(0.2 * sr)]
        shots["perc"] = np.sin(2 * np.pi * np.outer(tp, kit.perc)).sum(1) * np.exp(-tp / kit.perc_decay)
    return {k: v / np.abs(v).max() for k, v in shots.items()}


def _add_shots(out: np.ndarray, shot: np.ndarray, onsets: np.ndarray, gains: np.ndarray) -> None:
    """Add ``gains[i] * shot`` at sample ``onsets[i]`` into ``out`` (in place), cut at its end."""
    for start, gain in zip(onsets.tolist(), gains.tolist()):
        if gain > 0:
            stop = min(start + shot.size, out.size)
            out[start:stop] += gain * shot[: stop - start]


def _wavetable(harmonics: tuple[float, ...]) -> np.ndarray:
    """One cycle (_TABLE,) of the additive tone with these partial amplitudes, peak 1."""
    x = np.arange(_TABLE) / _TABLE
    k = np.arange(1, len(harmonics) + 1)
    table = np.sin(2 * np.pi * np.outer(x, k)) @ np.asarray(harmonics)
    return table / np.abs(table).max()


def _render_voice(voice: _Voice, onsets: np.ndarray, freqs: np.ndarray, durs: np.ndarray, gains: np.ndarray,
                  n: int, sr: int) -> np.ndarray:
    """Play K notes of a (poly)phonic voice into an (n,) buffer.

    ``onsets`` (K,) increasing samples; ``freqs`` (V, K) Hz, one row per simultaneous
    note; ``durs`` (K,) seconds; ``gains`` (K,). Each sample belongs to the latest onset,
    so the oscillators run with continuous phase and the envelope restarts per note;
    the V notes are averaged.
    """
    out = np.zeros(n)
    if onsets.size == 0:
        return out
    start = int(onsets[0])
    seg = np.diff(np.append(onsets, n))  # samples owned by each note
    t = (np.arange(start, n) - np.repeat(onsets, seg)).astype(np.float32) / np.float32(sr)  # s since onset
    env = (np.repeat(gains.astype(np.float32), seg) * np.minimum(t / voice.attack, 1.0)
           * (voice.sustain + (1 - voice.sustain) * np.exp(-t / voice.decay))
           * np.clip((np.repeat(durs.astype(np.float32), seg) - t) / voice.release, 0.0, 1.0))
    table = _wavetable(voice.harmonics)
    tone = np.zeros(n - start)
    for hz in freqs:  # one oscillator (pair) per simultaneous note
        cycles = np.cumsum(np.repeat(hz * (_TABLE / sr), seg))
        tone += table[cycles.astype(np.int64) & (_TABLE - 1)]
        if voice.detune:
            tone += table[(cycles * (1 + voice.detune)).astype(np.int64) & (_TABLE - 1)]
    tone /= len(freqs) * (2 if voice.detune else 1)
    if voice.drive:
        tone = np.tanh(voice.drive * tone)
    out[start:] = tone * env
    return out


def _midi_hz(midi: np.ndarray) -> np.ndarray:
    """Equal-tempered frequency (Hz) of MIDI note numbers, A4 = 69 = 440 Hz."""
    return 440.0 * 2.0 ** ((np.asarray(midi, dtype=np.float64) - 69) / 12)


def _in_octave(pitch_class: np.ndarray, low_midi: int) -> np.ndarray:
    """The MIDI note of each pitch class in [low_midi, low_midi + 12)."""
    return low_midi + (pitch_class - low_midi) % 12


def _gaps(pattern_on: np.ndarray) -> np.ndarray:
    """(16,) steps from each step to the next hit of the cyclic pattern ``pattern_on`` (bool)."""
    hits = np.flatnonzero(pattern_on)
    if hits.size == 0:
        return np.ones(_STEPS)
    nxt = np.concatenate((hits, hits + _STEPS))
    return nxt[np.searchsorted(nxt, np.arange(_STEPS), side="right")] - np.arange(_STEPS)


def _plan_sections(n_bars: int, bar_s: float, duration_s: float,
                   rng: np.random.Generator) -> tuple[Section, ...]:
    """Sections of whole bars covering ``n_bars`` bars, the last cut at ``duration_s``."""
    sections, bar, i = [], 0, 0
    while bar < n_bars:
        name, lengths, (lo, hi) = _INTRO if i == 0 else _CYCLE[(i - 1) % len(_CYCLE)]
        length = int(rng.choice(lengths))
        energy = round(float(rng.uniform(lo, hi)), 3)
        end = min(bar + length, n_bars)
        sections.append(Section(bar * bar_s, duration_s if end == n_bars else end * bar_s, name, energy))
        bar, i = end, i + 1
    return tuple(sections)


def synthesize(style: str, duration_s: float, seed: int, tempo_bpm: float | None = None,
               sr: int = 22050) -> Track:
    """Synthesise a ``duration_s``-second track of ``style`` (one of :data:`STYLES`).

    ``tempo_bpm`` None draws the tempo from the style's range. The result is a
    deterministic function of the arguments; the wave has round(duration_s * sr)
    samples and peak 0.9.
    """
    if style not in _STYLES:
        raise ValueError(f"unknown style {style!r}; choose from {', '.join(STYLES)}")
    n = round(duration_s * sr) if sr > 0 else 0
    if not (duration_s > 0 and n > 0):
        raise ValueError(f"duration_s and sr must give at least one sample, got {duration_s} s at {sr} Hz")
    duration_s = n / sr  # the wave's exact length
    spec = _STYLES[style]
    rng = np.random.default_rng(seed)
    drawn_tempo = float(rng.uniform(*spec.tempo))  # drawn always, so later draws ignore tempo_bpm
    tempo = drawn_tempo if tempo_bpm is None else float(tempo_bpm)
    if not 30 <= tempo <= 300:
        raise ValueError(f"tempo_bpm must be in [30, 300], got {tempo}")
    beat_s, bar_s, step_s = 60 / tempo, 240 / tempo, 15 / tempo
    n_bars = max(math.ceil(duration_s / bar_s - 1e-9), 1)
    sections = _plan_sections(n_bars, bar_s, duration_s, rng)
    key = int(rng.integers(12))
    chords = np.array(_PROGRESSIONS[rng.integers(len(_PROGRESSIONS))])

    # the step grid: bar, position in the bar, time (s), section energy, chord
    bar = np.repeat(np.arange(n_bars), _STEPS)
    pos = np.tile(np.arange(_STEPS), n_bars)
    t = bar * bar_s + (pos + spec.swing * (pos % 2)) * step_s
    keep = t < duration_s
    bar, pos, t = bar[keep], pos[keep], t[keep]
    starts = np.array([s.start_s for s in sections])
    section = np.searchsorted(starts, bar * bar_s + 1e-9, side="right") - 1
    energy = np.array([s.energy for s in sections])[section]
    level = 0.25 + 0.75 * energy  # instrument gain
    root = key + chords[bar % len(chords), 0]
    third = chords[bar % len(chords), 1]

    # drums, humanised by a few ms of timing and ~8 % velocity jitter
    shots = _drum_shots(spec.kit, key, rng, sr)
    hat_on = _hits(spec.hat, "xXoO") > 0
    vel = {
        "kick": _hits(spec.kick, "xX")[pos] * (energy >= _KICK_E),
        "snare": _hits(spec.snare, "xX")[pos] * (energy >= _FULL_E),
        "hat": _hits(spec.hat, "xX")[pos] + 0.5 * (~hat_on[pos] & (energy >= _PEAK_E)),
        "open": _hits(spec.hat, "oO")[pos],
        "perc": _hits(spec.perc, "xX")[pos] * (energy >= _FULL_E),
        "crash": (pos == 0) & (energy >= _PEAK_E) & (np.diff(section, prepend=-1) != 0),
    }
    jitter = rng.normal(0.0, 0.002, t.size)
    onsets = np.clip(np.round((t + jitter) * sr).astype(np.int64), 0, n - 1)
    mix = np.zeros(n)
    for name, shot in shots.items():
        gains = vel[name] * level * _LEVEL[name] * (1 + 0.08 * rng.standard_normal(t.size))
        _add_shots(mix, shot, onsets, np.maximum(gains, 0.0))

    # bass on the chord roots, chords voiced inside the chord voice's octave
    grid = np.clip(np.round(t * sr).astype(np.int64), 0, n - 1)
    bass_on = np.array([c in "rfo" for c in spec.bass.ljust(_STEPS, ".")])
    play = bass_on[pos] & (energy >= _FULL_E)
    offset = np.array([{"r": 0, "f": 7, "o": 12}.get(c, 0) for c in spec.bass.ljust(_STEPS, ".")])[pos]
    bv = spec.bass_voice
    bass_hz = _midi_hz(_in_octave(root, bv.low_midi) + offset)[None, play]
    bass_dur = (bv.gate * step_s * _gaps(bass_on))[pos]
    mix += _LEVEL["bass"] * _render_voice(bv, grid[play], bass_hz, bass_dur[play], level[play], n, sr)
    chord_on = np.array([c in "xX" for c in spec.chord.ljust(_STEPS, ".")])
    cv = spec.chord_voice
    if spec.power:
        notes = _in_octave(root, cv.low_midi)[None] + np.array([0, 7, 12])[:, None]
    else:
        intervals = np.stack((np.zeros_like(third), third, np.full_like(third, 7)))
        notes = np.sort(_in_octave(root + intervals, cv.low_midi), axis=0)
    on = chord_on[pos]
    chord_dur = (cv.gate * step_s * _gaps(chord_on))[pos]
    mix += _LEVEL["chord"] * _render_voice(cv, grid[on], _midi_hz(notes[:, on]), chord_dur[on], level[on], n, sr)

    wave = (mix * (_PEAK / max(np.abs(mix).max(), 1e-12))).astype(np.float32)
    return Track(
        wave=wave, sr=int(sr), tempo_bpm=tempo, style=style, key=f"{_PITCH_NAMES[key]} major",
        beat_times=np.arange(math.ceil(duration_s / beat_s - 1e-9)) * beat_s,
        downbeat_times=np.arange(n_bars) * bar_s, sections=sections,
    )


def random_track(duration_s: float, seed: int, sr: int = 22050) -> Track:
    """A track whose style and tempo are drawn from ``seed``."""
    style = STYLES[int(np.random.default_rng(seed).integers(len(STYLES)))]
    return synthesize(style, duration_s, seed=seed, sr=sr)


def write_wav(track: Track, path: str | os.PathLike) -> Path:
    """Write ``track.wave`` to ``path`` as 16-bit PCM WAV (crash-safe); returns the path."""
    import soundfile as sf

    out = Path(path)
    with atomic_path(out) as tmp:
        sf.write(tmp, track.wave, track.sr, subtype="PCM_16", format="WAV")
    return out
