"""The ``match`` engine: each dancer's motion taken from a database of real motion (motion matching).

On every beat of the music (and between beats further apart than :attr:`MatchSettings.step` frames), one
batched search for all dancers at once finds, for each dancer, the
database entry (:mod:`troupe.generate.motion_db`) that best continues it. The query is

- the dancer's current pose and velocity (pelvis-relative, heading-free) and heading,
- the PDVAE prior's sample for that dancer: its phase trajectory over the coming frames, drawn as the neural
  engine draws it (each dancer's noise once, the phase kept continuous from window to window), and
- the new music's keys over the coming frames (beat phase, tempo, onset strength, energy).

The cost is a weighted squared distance over those blocks, exact, by matrix products in chunks of dancers
(the blocks have ~300 dimensions, where a k-d tree is no faster than brute force). A dancer keeps playing its
clip while the clip's own continuation costs less than the best jump plus :attr:`MatchSettings.switch_cost`,
and for at most :attr:`MatchSettings.max_run_s`, so dances recombine the database rather than replay it.

A jump is hidden by inertialization: the difference between where the dancer was going and where the new
clip starts (joint rotations in 6D and pelvis height, and their velocities) decays to zero as a critically
damped spring of half-life :attr:`MatchSettings.halflife_s`. The new clip is turned about the vertical so its
heading continues the dancer's; its root travel is turned the same way and followed exactly (no leash: a
dancer is steered back toward its place by the travel it asks of the clips it picks). Planted feet are then
held through the jumps by the generator's foot locking, on the clips' planted-foot labels.
Legend: ``n`` dancers, ``T`` frames, ``E`` database entries, ``d`` phase channels.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from troupe import skeleton, spill
from troupe.generate import motion_db
from troupe.generate.motion_db import MUSIC_AHEAD, MotionDatabase
from troupe.generate.windows import window_starts
from troupe.model.phase import PhaseParams, dancer_noise, window_latents

log = logging.getLogger(__name__)

#: The share of the search features' variance the search keeps, and the most axes it keeps (:class:`Search`).
SEARCH_VARIANCE = 0.99
SEARCH_DIMS = 64
#: Rotation (6D) and pelvis height: the channels a transition blends.
CHANNELS = skeleton.NUM_JOINTS * 6 + 1


@dataclass(frozen=True)
class MatchSettings:
    """How the search and its transitions run.

    Attributes:
        step: the most frames between two searches (:func:`search_frames`: on the beats, and between beats
            further apart).
        max_run_s: the longest a dancer plays one clip before it must jump (seconds).
        halflife_s: half-life of a transition's decaying offset (seconds).
        switch_cost: a jump must beat the clip's own continuation by this much (cost units: each block's
            weighted mean squared standardised difference).
        weights: (block, weight) of the cost: ``pose``, ``heading``, ``phase``, ``music``.
        home_tau_s: the travel a dancer asks of its next clip: back toward its place over about this many
            seconds (the ``travel`` block of the query), so the group keeps its formation without a leash
            that would drag planted feet.
        free_m: within this distance (m) of its place a dancer travels as its clips do; the travel term's
            weight grows from 0 there to full at twice the distance.
        query_batch: dancers whose costs are computed at once (bounds memory: query_batch x E floats).
    """

    step: int = 18
    max_run_s: float = 1.0
    halflife_s: float = 0.1
    switch_cost: float = 0.05
    weights: tuple[tuple[str, float], ...] = (("pose", 1.0), ("heading", 0.3), ("phase", 0.3), ("music", 1.0),
                                              ("travel", 0.5))
    home_tau_s: float = 4.0
    free_m: float = 0.5
    query_batch: int = 256

    def __post_init__(self):
        if not 3 <= self.step <= motion_db.MIN_PLAY - motion_db.STRIDE:
            raise ValueError(f"step must be between 3 and {motion_db.MIN_PLAY - motion_db.STRIDE} frames")


# ----------------------------------------------------------------------------- pieces
def yaw_matrix(yaw: torch.Tensor) -> torch.Tensor:
    """Rotations (..., 3, 3) about +y by ``yaw`` (...,) radians (+z toward +x: a heading grows by ``yaw``)."""
    c, s = torch.cos(yaw), torch.sin(yaw)
    o, z = torch.ones_like(yaw), torch.zeros_like(yaw)
    return torch.stack((torch.stack((c, z, s), -1), torch.stack((z, o, z), -1), torch.stack((-s, z, c), -1)), -2)


def clip_frames(db: MotionDatabase, frames: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """The blended channels (..., CHANNELS) of database frames (...,) (6D rotations with the root turned by
    ``yaw`` (...) radians, then the pelvis height)."""
    rot = torch.from_numpy(motion_db.sixd_of(db.poses[frames]))  # (..., 144)
    root = skeleton.sixd_to_matrix(rot[..., :6])
    turned = skeleton.matrix_to_6d(yaw_matrix(torch.from_numpy(np.asarray(yaw, np.float32))) @ root)
    height = torch.from_numpy(db.root[frames, 1])[..., None]
    return torch.cat((turned, rot[..., 6:], height), dim=-1).numpy()


def decay(x0: np.ndarray, v0: np.ndarray, t: np.ndarray, halflife: float) -> np.ndarray:
    """Critically damped offsets (n, k, c) at frames ``t`` (n, k) after a jump that left offset ``x0`` (n, c)
    and offset velocity ``v0`` (n, c) (per frame); ``halflife`` in frames."""
    lam = 2.0 * math.log(2.0) / max(halflife, 1e-6)
    t = np.asarray(t, np.float32)[..., None]
    return (np.exp(-lam * t) * (x0[:, None] + (v0[:, None] + lam * x0[:, None]) * t)).astype(np.float32)


def wanted_travel(offset: np.ndarray, heading: np.ndarray, tau_frames: float) -> np.ndarray:
    """The travel blocks (n, 2 len(TRAVEL_AHEAD)) that bring dancers ``offset`` (n, 2) m from their place back
    toward it with time constant ``tau_frames``, in each dancer's heading frame (``heading`` (n,) radians)."""
    ahead = np.asarray(motion_db.TRAVEL_AHEAD, np.float32)
    back = -offset[:, None, :] * (1.0 - np.exp(-ahead / tau_frames))[None, :, None]
    return motion_db.turn_floor(back, -heading).reshape(len(offset), -1).astype(np.float32)


def search_frames(beats: np.ndarray, total: int, most: int) -> list[int]:
    """The frames (ascending, from 0) where the match engine searches: the music's beats (``beats`` (B,) frame
    positions, rounded), and between beats further apart than ``most`` frames, evenly; gaps under 3 frames are
    merged."""
    marks = [0]
    for b in sorted(int(round(b)) for b in np.asarray(beats)):
        if b - marks[-1] >= 3 and b <= total - 3:
            marks.append(b)
    out = []
    for a, b in zip(marks, marks[1:] + [total]):
        parts = max(1, math.ceil((b - a) / most))
        out += [a + (i * (b - a)) // parts for i in range(parts)]
    return out


def continuation(db: MotionDatabase, cur: np.ndarray) -> np.ndarray:
    """The entry (n,) each dancer continues through from database frame ``cur`` (n,): its clip's entry nearest
    the play head (searches fall on beats, not on the entries' grid); -1 where the clip ends too soon."""
    clip = db.clip_of[cur]
    first = db.clip_start[clip]
    grid = first + np.rint((cur - first) / motion_db.STRIDE).astype(np.int64) * motion_db.STRIDE
    return db.entry_of[np.minimum(grid, db.clip_start[clip + 1] - 1)]


class Search:
    """The weighted database matrix of one generation and its batched nearest-entry search.

    The weighted features (~300 dimensions) are searched in their principal subspace (:data:`SEARCH_VARIANCE`
    of their variance, at most :data:`SEARCH_DIMS` axes), exactly, by matrix products in chunks of queries:
    in this many dimensions a k-d tree visits nearly every leaf, so a scan is as fast and simpler. Costs
    that decide a jump (:meth:`cost_of`) are computed on the full features.
    """

    def __init__(self, db: MotionDatabase, settings: MatchSettings):
        self.db, self.settings = db, settings
        self.names = [name for name, w in settings.weights if w > 0 and name != "travel"]
        self.travel_gain = math.sqrt(dict(settings.weights).get("travel", 0.0) / db.blocks["travel"].shape[1])
        self.travel = torch.from_numpy(db.blocks["travel"] * self.travel_gain)
        self.gain = {name: math.sqrt(w / db.blocks[name].shape[1]) for name, w in settings.weights if w > 0}
        self.matrix = torch.from_numpy(np.concatenate([db.blocks[k] * self.gain[k] for k in self.names], axis=1))
        self.mean = self.matrix.mean(0)
        centred = self.matrix - self.mean
        var, axes = torch.linalg.eigh(centred.T @ centred)  # ascending
        keep = int(torch.searchsorted(torch.cumsum(var.flip(0), 0) / var.sum(), SEARCH_VARIANCE)) + 1
        self.axes = axes.flip(1)[:, :min(keep, SEARCH_DIMS)].contiguous()
        self.projected = (centred @ self.axes).contiguous()
        self.norms = self.projected.square().sum(1)
        self.clip_range = np.stack((np.searchsorted(db.clip_of[db.entries], np.arange(db.num_clips)),
                                    np.searchsorted(db.clip_of[db.entries], np.arange(db.num_clips), "right")), 1)

    def weighted(self, blocks: dict[str, np.ndarray]) -> torch.Tensor:
        """Query blocks name -> (m, k) raw features -> the weighted, standardised query (m, K)."""
        return torch.from_numpy(np.concatenate([self.db.standardise(k, blocks[k]) * self.gain[k]
                                                for k in self.names], axis=1))

    def nearest(self, query: torch.Tensor, exclude_clip: np.ndarray | None = None,
                travel: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Best entry (m,) for each query (m, K); ``exclude_clip`` (m,) bars one clip per query; ``travel``:
        (wanted travel blocks (m, 6), their weight (m,) in [0, 1]) adds each query's travel cost."""
        q_all = (query - self.mean) @ self.axes
        if travel is not None:
            want = torch.from_numpy(self.db.standardise("travel", travel[0]) * self.travel_gain)
            alpha = torch.from_numpy(np.asarray(travel[1], np.float32))
        best = np.zeros(len(query), np.int64)
        b = self.settings.query_batch
        for i in range(0, len(query), b):
            q = q_all[i:i + b]
            dist = torch.addmm(self.norms[None], q, self.projected.T, alpha=-2.0)
            if travel is not None:
                t = want[i:i + b]
                far = torch.addmm(self.travel.square().sum(1)[None], t, self.travel.T, alpha=-2.0)
                dist += alpha[i:i + b, None] * (far + t.square().sum(1, keepdim=True))
            if exclude_clip is not None:
                for row, c in enumerate(exclude_clip[i:i + b]):
                    lo, hi = self.clip_range[c]
                    dist[row, lo:hi] = math.inf
            best[i:i + b] = dist.argmin(dim=1).numpy()
        return best

    def travel_cost(self, wanted: np.ndarray, entries: np.ndarray) -> np.ndarray:
        """Travel cost (m,) of entries (m,) for wanted travel blocks (m, 6), at full weight."""
        want = torch.from_numpy(self.db.standardise("travel", wanted) * self.travel_gain)
        return (want - self.travel[torch.from_numpy(entries)]).square().sum(1).numpy()

    def cost_of(self, query: torch.Tensor, entries: np.ndarray, skip: tuple[str, ...] = ()) -> np.ndarray:
        """Exact cost (m,) of given entries (m,) for queries (m, K), without the blocks in ``skip``."""
        diff = (query - self.matrix[torch.from_numpy(entries)]).square()
        at = 0
        for k in self.names:
            width = self.db.blocks[k].shape[1]
            if k in skip:
                diff[:, at:at + width] = 0
            at += width
        return diff.sum(1).numpy()


class PriorPhases:
    """The prior's phase parameters for every dancer, window by window, drawn as the neural engine draws
    them (:meth:`troupe.generate.generator.DanceGenerator._dance`): one noise per dancer, phase continued."""

    def __init__(self, model, music: torch.Tensor, n: int, seed: int, temperature: float, unison: float):
        self.model, self.w = model, model.cfg.window
        frames = max(len(music), self.w)
        self.music = music[torch.arange(frames) % len(music)]
        self.starts = window_starts(frames, self.w)
        self.eps_a, self.eps_s = dancer_noise(n, model.cfg.phase_channels, seed, temperature, unison)
        self.done: list[PhaseParams] = []
        self.prev: tuple[PhaseParams, int] | None = None

    @torch.no_grad()
    def window(self, j: int) -> PhaseParams:
        """The dancers' phase parameters (n, d) of window ``j`` (windows are drawn in order, once each)."""
        while len(self.done) <= j:
            s = self.starts[len(self.done)]
            prior = self.model.prior_for(self.music[None, s:s + self.w])[0].index(0)
            z = window_latents(prior, self.eps_a, self.eps_s, self.prev, s, self.w)
            self.prev = (z, s)
            self.done.append(z)
            if len(self.done) > 2:  # only the newest windows are ever asked for again
                self.done[-3] = None
        return self.done[j]

    def vectors(self, frame: int) -> np.ndarray:
        """Every dancer's phase features (n, 2 d len(LOOKAHEAD)) for the frames from ``frame`` on."""
        j = int(motion_db.window_index(np.asarray(self.starts), self.w, np.array([frame]))[0])
        z = self.window(j)
        local = np.full(len(self.eps_a), frame - self.starts[j])
        return motion_db.phase_vectors(z.amp.double().numpy(), z.freq.double().numpy(), z.shift.double().numpy(),
                                       local)


# ----------------------------------------------------------------------------- the engine
@torch.no_grad()
def match(model, db: MotionDatabase, features: np.ndarray, beats: np.ndarray, pos0: np.ndarray, seed: int, *,
          temperature: float = 1.0, unison: float = 0.0, settings: MatchSettings = MatchSettings(),
          progress: bool = False, on_progress: Callable[[float], None] | None = None):
    """Dance ``features`` (T, FEATURE_DIM) music with beats at frames ``beats`` (B,) for dancers starting at
    ``pos0`` (n, 2) m, from database ``db``.

    Returns (rot6d (n, T, 144) float32 local rotations in 6D, contacts (n, T, 4) foot-contact labels,
    height (n, T) pelvis height m, root_xz (n, T, 2) floor positions m), the arrays the generator places,
    foot-locks and separates as it does the neural engine's.
    """
    n, total, fps = len(pos0), len(features), db.fps
    search = Search(db, settings)
    phases = PriorPhases(model, torch.from_numpy(np.ascontiguousarray(features, np.float32)), n, seed,
                         temperature, unison)
    keys = motion_db.music_keys(features, beats, fps)
    spilled = n * total > spill.SPILL_DANCER_FRAMES
    rot6d = spill.allocate((n, total, CHANNELS - 1), spilled)
    contacts = spill.allocate((n, total, len(skeleton.FOOT_JOINTS)), spilled)
    height = np.zeros((n, total), np.float32)
    root_xz = np.zeros((n, total, 2), np.float32)
    pos = np.asarray(pos0, np.float32)
    xz = pos.copy()  # where each dancer is at the next frame to write
    halflife = settings.halflife_s * fps
    max_run = max(settings.step, int(round(settings.max_run_s * fps)))
    cur = np.zeros(n, np.int64)  # database frame each dancer shows next
    yaw = np.zeros(n, np.float32)  # the turn applied to its clip
    run = np.zeros(n, np.int64)  # frames played of the current clip
    x0 = np.zeros((n, CHANNELS), np.float32)
    v0 = np.zeros((n, CHANNELS), np.float32)
    since = np.zeros(n, np.int64)  # frames since the last jump
    last = np.zeros((n, CHANNELS), np.float32)  # the last frame written
    switches = 0
    steps = search_frames(beats, total, settings.step)
    bar = tqdm(total=len(steps), desc="matching", unit="step", disable=not progress)
    for si, f0 in enumerate(steps):
        k = (steps[si + 1] if si + 1 < len(steps) else total) - f0
        music = motion_db.music_vectors(keys[motion_db.ahead(np.array([f0]), total - 1, MUSIC_AHEAD)])
        blocks = {"phase": phases.vectors(f0), "music": np.repeat(music, n, axis=0)}
        if f0 == 0:  # no pose yet: the clips' own mean pose stands in, facing the front
            blocks["pose"] = np.repeat(db.blocks["pose"].mean(0, keepdims=True) * db.scales["pose"], n, axis=0)
            blocks["heading"] = np.tile(np.array([[0.0, 1.0]], np.float32), (n, 1))
            best = search.nearest(search.weighted(blocks))
            jump = np.ones(n, bool)
        else:
            pair = np.stack((cur - 1, cur), 1)
            pose, _ = motion_db.pose_vectors(motion_db.sixd_of(db.poses[pair]), db.root[pair], fps)
            head = db.heading[cur] + yaw
            blocks["pose"], blocks["heading"] = pose, np.stack((np.sin(head), np.cos(head)), -1)
            away = xz - pos
            pull = np.clip((np.linalg.norm(away, axis=1) - settings.free_m) / settings.free_m, 0.0, 1.0) ** 2
            travel = (wanted_travel(away, head, settings.home_tau_s * fps), pull)
            query = search.weighted(blocks)
            clip = db.clip_of[cur]
            best = search.nearest(query, exclude_clip=clip, travel=travel)
            cost = search.cost_of(query, best) + pull * search.travel_cost(travel[0], best)
            cont = continuation(db, cur)
            can_stay = (cont >= 0) & (run + k <= max_run)
            stay_cost = np.full(n, np.inf, np.float32)
            if can_stay.any():
                ok = np.flatnonzero(can_stay)
                stay_cost[ok] = (search.cost_of(query[torch.from_numpy(ok)], cont[ok])
                                 + pull[ok] * search.travel_cost(travel[0][ok], cont[ok]))
            jump = ~can_stay | (cost + settings.switch_cost < stay_cost)
        new = db.entries[best]
        if jump.any():
            j = np.flatnonzero(jump)
            switches += len(j) if f0 else 0
            head_now = db.heading[cur[j]] + yaw[j] if f0 else np.zeros(len(j), np.float32)
            new_yaw = (head_now - db.heading[new[j]]).astype(np.float32) if f0 else np.zeros(len(j), np.float32)
            if f0:  # the offset from where the dancer was going to where the new clip starts, and its velocity
                going = clip_frames(db, cur[j], yaw[j]) + decay(x0[j], v0[j], since[j, None], halflife)[:, 0]
                start = clip_frames(db, new[j], new_yaw)
                before = clip_frames(db, new[j] - 1, new_yaw)
                x0[j] = going - start
                v0[j] = (going - last[j]) - (start - before)
            since[j], run[j], cur[j], yaw[j] = 0, 0, new[j], new_yaw
        frames = cur[:, None] + np.arange(k)[None]  # (n, k) database frames to show
        shown = clip_frames(db, frames, yaw[:, None].repeat(k, 1)) + decay(x0, v0, since[:, None] + np.arange(k),
                                                                          halflife)
        rot6d[:, f0:f0 + k] = shown[..., :-1]
        height[:, f0:f0 + k] = shown[..., -1]
        contacts[:, f0:f0 + k] = db.contacts[frames]
        move = motion_db.turn_floor(db.root[frames + 1][..., [0, 2]] - db.root[frames][..., [0, 2]], yaw)
        root_xz[:, f0:f0 + k] = xz[:, None] + np.cumsum(move, axis=1) - move
        xz = xz + move.sum(1)
        last = shown[:, -1]
        cur, run, since = cur + k, run + k, since + k
        if spilled:
            spill.release(rot6d, contacts)
        bar.update(1)
        if on_progress is not None:
            on_progress((si + 1) / len(steps))
    bar.close()
    log.info("match: %.1f jumps per dancer a second", switches / max(n * total / fps, 1e-9))
    return rot6d, contacts, height, root_xz


def match_motion(gen, feats, pos0: np.ndarray, opts, on_progress: Callable[[float], None] | None = None):
    """The generator's entry (:meth:`troupe.generate.generator.DanceGenerator._match_motion`): the database of
    ``opts.database`` (default the shipped one) for ``gen``'s model, then :func:`match` on music features
    ``feats`` (troupe.music.audio.MusicFeatures, already cut to the dance) for dancers at ``pos0``."""
    path = Path(opts.database) if opts.database else motion_db.shipped_database()
    log.info("loading the motion database %s", path.name)
    db = motion_db.load_database(path, gen.model)
    return match(gen.model, db, feats.features, feats.beat_positions, pos0, opts.seed,
                 temperature=opts.temperature, unison=opts.unison, progress=opts.progress, on_progress=on_progress)
