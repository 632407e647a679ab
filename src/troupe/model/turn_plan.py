"""Turn plans: where a group turns, drawn phrase by phrase from the turns of the training data.

A dancer's *heading* is the yaw of its root's z axis, atan2(x, z), unwrapped over time (a full spin is 2 pi, not
0). Its *slow heading* is that heading's running median over :data:`TURN_MEDIAN_S` seconds: the pivots, spins and
facing changes, as sharp as they are (a median keeps a step where a mean would spread it over the whole window),
without the twists of the hips that swing back within the window (those stay with the body they belong to).

Why: a decoder that draws each window from the phase prior cannot place a turn at an uncertain time; it regresses
it into a slow spin and wobbles (the shipped model turned faster than 10 degrees/s on 74 % of frames, the data on
19 %, and never faced away from the front). So generation replaces each dancer's slow heading by one drawn from a
plan, and keeps the decoder's faster twists (:meth:`troupe.generate.generator.DanceGenerator.generate`, ``turns``).

Fitting (:func:`fit_turn_plan`, at the end of ``troupe train``, like the start-position mixture): every training
group's music is cut into phrases of :data:`PHRASE_COUNTS` beats from its first beat; over each phrase, each
dancer's slow heading is sampled :data:`SAMPLES_PER_COUNT` times a count, relative to its value on the phrase's
first beat. A phrase where any dancer turns more than :data:`STILL_DEG` is kept whole (every dancer's track:
unison, mirror, canon and a soloist who does not turn stay as the group danced them); the others are counted.
Each phrase is filed under two conditions: whether the group faced away from the front when it began (its mean
heading more than 90 degrees from +z), and the phrase's music energy (its mean onset strength over the track's)
in :data:`LEVELS` levels cut at the training phrases' terciles.

Drawing (:func:`draw_turns`): the new music's beats are cut into phrases the same way; for each phrase, the group
is still or takes one kept phrase of its condition, each as often as in the data (so a group facing away turns
back as the data's groups do, and loud sections turn as often as the data's did). Dancer i takes the kept
phrase's dancer i mod m, its track warped onto the new phrase's beats, so turns land on the counts the data
turned on, at the new tempo. Headings carry from phrase to phrase.

A plan is plain tensors and numbers, so it travels in a checkpoint (``troupe`` info, key ``turn_plan``) that
``torch.load(weights_only=True)`` reads.
Legend: ``n`` dancers, ``t`` frames, ``m`` dancers of a kept phrase, ``k`` samples per phrase; angles in radians.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
import torch
from scipy.ndimage import median_filter

from troupe import skeleton
from troupe.metrics import motion
from troupe.music.audio import FEATURE_SLICES

#: The running median's window (seconds) that separates a turn from a twist: a 180-degree pivot within a count
#: is kept whole, a hip twist that swings back within the window is not. On the train split of ``troupe data
#: synth --groups 100 --seed 0``, the heading left after it is under 0.01 degrees for most dancers (the 90th
#: percentile of its range per clip: 3 degrees): the data turn and hold, they hardly twist.
TURN_MEDIAN_S = 0.5

#: Beats per phrase: the 8-count phrases dances are taught and built in.
PHRASE_COUNTS = 8
#: Samples of a phrase's track per count (k = PHRASE_COUNTS * SAMPLES_PER_COUNT + 1 samples, both ends).
SAMPLES_PER_COUNT = 4
#: A phrase in which no dancer's slow heading moves further than this (degrees) from where it began is still.
STILL_DEG = 10.0
#: Energy levels of a phrase (quiet, middle, loud).
LEVELS = 3
#: The plan format's version, stored with it.
VERSION = 1
#: The music feature column a phrase's energy is read from.
ONSET = FEATURE_SLICES["onset_envelope"].start
#: Generation draws a plan from ``numpy.random.default_rng([seed, SEED_STREAM])``: a stream of its own, so a
#: dance's turns do not change its latent draws.
SEED_STREAM = 7


def heading(smpl_poses: np.ndarray) -> np.ndarray:
    """SMPL poses (n, t, 72) (or root orientations (n, t, 3)) axis-angle -> unwrapped heading (n, t), float64
    (:func:`troupe.metrics.motion.heading`)."""
    return motion.heading(motion.root_rotations(np.asarray(smpl_poses)))


def slow_heading(yaw: np.ndarray, fps: int) -> np.ndarray:
    """Unwrapped heading (..., t) -> its slow part (..., t): the running median over :data:`TURN_MEDIAN_S` (an odd
    number of frames, at least 3; the ends repeat the first and last frames)."""
    yaw = np.asarray(yaw, np.float64)
    size = max(3, int(round(TURN_MEDIAN_S * fps)) | 1)
    return median_filter(yaw, size=(1,) * (yaw.ndim - 1) + (size,), mode="nearest")


def turn(smpl_poses: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Poses (n, t, 72) with every frame's root turned about the vertical by ``yaw`` (n, t) (positive: +z toward
    +x, as :func:`heading` counts). A new float32 array; the root's translation and every other joint's rotation
    are untouched, so the body turns about its pelvis."""
    poses = np.array(smpl_poses, np.float32)
    spin = np.zeros(poses.shape[:-1] + (3,), np.float32)
    spin[..., 1] = yaw
    mat = skeleton.axis_angle_to_matrix(torch.from_numpy(spin)) @ skeleton.axis_angle_to_matrix(
        torch.from_numpy(np.ascontiguousarray(poses[..., :3])))
    poses[..., :3] = skeleton.matrix_to_axis_angle(mat).numpy()
    return poses


def phrase_bounds(beats: np.ndarray) -> list[np.ndarray]:
    """Beat positions (b,) frames, increasing -> one array per phrase: its PHRASE_COUNTS + 1 beat positions
    (the next phrase's first beat closes it). A last phrase that the beats do not close is extended at the
    median beat period, so it may reach past the music's end."""
    beats = np.asarray(beats, np.float64)
    if len(beats) < 2:
        return []
    period = float(np.median(np.diff(beats)))
    out = []
    for first in range(0, len(beats) - 1, PHRASE_COUNTS):
        counts = beats[first:first + PHRASE_COUNTS + 1]
        if len(counts) < PHRASE_COUNTS + 1:
            counts = np.concatenate((counts, counts[-1] + period * np.arange(1, PHRASE_COUNTS + 2 - len(counts))))
        out.append(counts)
    return out


def sample_times(counts: np.ndarray) -> np.ndarray:
    """A phrase's PHRASE_COUNTS + 1 beat positions -> the k frame positions of its samples (linear between beats)."""
    u = np.arange(PHRASE_COUNTS * SAMPLES_PER_COUNT + 1) / SAMPLES_PER_COUNT
    return np.interp(u, np.arange(PHRASE_COUNTS + 1), counts)


def _energy(onset: np.ndarray, lo: float, hi: float, mean: float) -> float:
    a, b = int(max(0, np.floor(lo))), int(min(len(onset), np.ceil(hi)))
    return float(onset[a:b].mean() / mean) if b > a and mean > 0 else 1.0


def _facing_back(yaw: np.ndarray) -> bool:
    """Whether a group whose dancers face ``yaw`` (m,) radians faces away from the front (their mean heading
    more than 90 degrees from +z)."""
    return bool(np.cos(np.arctan2(np.sin(yaw).mean(), np.cos(yaw).mean())) < 0)


def fit_turn_plan(sequences: Iterable, fps: int) -> dict:
    """The turn plan of training group sequences (:class:`troupe.data.gdance.GroupSequence`, with their turns).

    Returns a dict of tensors and numbers (see the module docstring): ``tracks`` (rows, k) float16 radians,
    the kept phrases' first rows ``starts`` (phrases + 1,) int64, their ``back`` and ``level`` (phrases,)
    int64, ``still`` (2, LEVELS) int64 counts of still phrases, ``level_edges`` (2,) float64."""
    kept, stills = [], []
    for seq in sequences:
        beats = seq.music.beat_positions
        onset = seq.music.features[:, ONSET].astype(np.float64)
        slow = slow_heading(heading(seq.smpl_poses), fps)  # (m, t)
        t = slow.shape[1]
        for counts in phrase_bounds(beats):
            if counts[-1] > t - 1:
                break  # only phrases the dance covers whole
            times = sample_times(counts)
            track = np.stack([np.interp(times, np.arange(t), s) for s in slow])
            track -= track[:, :1]
            back = _facing_back(slow[:, int(round(counts[0]))])
            energy = _energy(onset, counts[0], counts[-1], onset.mean())
            moved = np.degrees(np.abs(track).max()) > STILL_DEG
            (kept if moved else stills).append((track if moved else None, back, energy))
    energies = np.array([e for _, _, e in kept + stills]) if kept or stills else np.ones(1)
    edges = np.quantile(energies, [1 / 3, 2 / 3])

    def level(e: float) -> int:
        return int(np.searchsorted(edges, e))

    still = np.zeros((2, LEVELS), np.int64)
    for _, back, e in stills:
        still[int(back), level(e)] += 1
    rows = [tr for tr, _, _ in kept]
    starts = np.concatenate(([0], np.cumsum([len(r) for r in rows]))).astype(np.int64)
    k = PHRASE_COUNTS * SAMPLES_PER_COUNT + 1
    return {"version": VERSION, "phrase_counts": PHRASE_COUNTS, "samples_per_count": SAMPLES_PER_COUNT,
            "tracks": torch.from_numpy(np.concatenate(rows) if rows else np.zeros((0, k))).half(),
            "starts": torch.from_numpy(starts),
            "back": torch.tensor([int(b) for _, b, _ in kept], dtype=torch.int64),
            "level": torch.tensor([level(e) for _, _, e in kept], dtype=torch.int64),
            "still": torch.from_numpy(still), "level_edges": torch.from_numpy(edges.astype(np.float64))}


def check_plan(plan: dict) -> None:
    """Raise ValueError unless ``plan`` is a turn plan this troupe can draw from."""
    if not isinstance(plan, dict) or plan.get("version") != VERSION or plan.get("phrase_counts") != PHRASE_COUNTS \
            or plan.get("samples_per_count") != SAMPLES_PER_COUNT:
        raise ValueError("the checkpoint's turn plan is of another format; refit it (troupe.model.turn_plan)")


class DrawnTurns:
    """A plan's draw for one dance: which kept phrase (or none) each phrase of the music took. Holds only a number
    per dancer and phrase, so a dance of any size draws once; :meth:`headings` makes any dancers' per-frame
    headings, a chunk at a time."""

    def __init__(self, phrases: list[tuple[np.ndarray, np.ndarray | None]], starts: np.ndarray, dancers: int,
                 frames: int):
        self._phrases, self._starts = phrases, starts
        self.dancers, self.frames = dancers, frames

    def headings(self, part: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Dancers ``part`` (an index or slice into 0 .. dancers - 1) -> their headings (k, frames), radians."""
        ids = np.arange(self.dancers)[part]
        out = np.empty((len(ids), self.frames))
        done = 0  # frames of ``out`` written
        for (counts, rows), start in zip(self._phrases, self._starts):
            now = start[ids]
            lo, hi = int(np.ceil(counts[0])), int(min(self.frames, np.floor(counts[-1]) + 1))
            out[:, done:lo] = now[:, None]  # hold until the phrase begins
            if rows is None:  # a still phrase
                out[:, lo:hi] = now[:, None]
            else:
                times, f = sample_times(counts), np.arange(lo, hi)
                for k, i in enumerate(ids):
                    out[k, lo:hi] = now[k] + np.interp(f, times, rows[i % len(rows)])
            done = max(done, hi)
        end = self._starts[-1][ids] if len(self._starts) else np.zeros(len(ids))
        out[:, done:] = end[:, None]
        return out


def draw_turns(plan: dict, beats: np.ndarray, onset: np.ndarray, dancers: int, frames: int,
               rng: np.random.Generator) -> DrawnTurns:
    """Draw from ``plan`` a slow heading for each of ``dancers`` over ``frames`` frames, starting at 0 (facing +z),
    for music with beat positions ``beats`` (b,) frames and onset strength ``onset`` (>= frames,) per frame.
    :meth:`DrawnTurns.headings` gives the headings (dancers, frames) radians."""
    check_plan(plan)
    tracks = plan["tracks"].float().numpy().astype(np.float64)
    starts, backs, levels = plan["starts"].numpy(), plan["back"].numpy(), plan["level"].numpy()
    still, edges = plan["still"].numpy(), plan["level_edges"].numpy()
    onset = np.asarray(onset, np.float64)[:frames]
    mean_onset = onset.mean()
    now = np.zeros(dancers)  # each dancer's heading at the current phrase's start
    phrases, begins = [], []
    for counts in phrase_bounds(beats):
        if counts[0] >= frames:
            break
        back = _facing_back(now)
        lev = int(np.searchsorted(edges, _energy(onset, counts[0], counts[-1], mean_onset)))
        pool = np.flatnonzero((backs == int(back)) & (levels == lev))
        n_still = still[int(back), lev]
        if len(pool) + n_still == 0:  # a condition the data never met: any phrase of the same facing
            pool, n_still = np.flatnonzero(backs == int(back)), still[int(back)].sum()
        rows = None
        if len(pool) and rng.random() >= n_still / (len(pool) + n_still):
            e = int(pool[rng.integers(len(pool))])
            rows = tracks[starts[e]:starts[e + 1]]
        phrases.append((counts, rows))
        begins.append(now)
        if rows is not None:
            now = now + rows[np.arange(dancers) % len(rows), -1]
    # the heading each dancer ends at comes last, for the frames after the last phrase
    return DrawnTurns(phrases, np.array(begins + [now]) if phrases else np.zeros((0, dancers)), dancers, frames)
