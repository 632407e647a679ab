"""Music -> a :class:`~troupe.outputs.choreography.Choreography` for any number of dancers.

How one track of any length becomes one continuous dance:

1. The music is cut into overlapping windows of the model's length (hop half a window;
   the last window ends at the track's end). For each window the prior and the music
   keys/values run once, shared by every dancer.
2. Each dancer draws its latent noise once, so it keeps its identity across windows (or
   ``latents`` given by :meth:`DanceGenerator.encode` replace the prior's samples).
   Amplitude, frequency and offset follow each window's prior; the phase shift of a
   window is chosen so every phase channel continues the previous window's periodic
   curve at the middle of their overlap (the closed-form curve extended in time).
3. Dancers are decoded in batches of bounded size. Overlapping windows are cross-faded
   (linear weights summing to one); 6D rotations are blended and re-orthonormalised.
4. Global motion, window by window: the k-nearest-neighbour graph of the dancers'
   positions at the window start is coloured so no two neighbours share a colour; one
   batched pass per colour predicts root velocity and height, each dancer conditioned on
   the trajectories of its nearest neighbours among earlier colours. The number of
   sequential passes is the number of colours (at most the graph's degree + 1), whatever N.
   With ``sway`` (the default) the fast part of the decoder's own root path and height is
   added to the predicted velocity and height (``root_sway``, ``root_bounce``).
5. Final collision passes push apart any two pelvises closer than ``min_distance``, then any
   two dancers whose capsule bodies intersect (the TIF test of troupe.metrics), smoothly in
   time; joints come from the skeleton's FK.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from scipy.spatial import cKDTree
from tqdm import tqdm

from troupe import __version__, skeleton, spill
from troupe.errors import TroupeError
from troupe.generate import beat_snap, footlock
from troupe.generate.keyframes import (
    Keyframes,
    check_within,
    follow_facing,
    follow_paths,
    formation_keyframes,
    formation_times,
)
from troupe.generate.options import GenerateOptions, check_dancers, check_database
from troupe.generate.precision import resolve_precision
from troupe.generate.separation import resolve_collisions, separate_bodies
from troupe.generate.windows import blend_weights, colour_graph, window_starts
from troupe.model import turn_plan
from troupe.model.global_motion import integrate_home, root_bounce, root_sway
from troupe.model.pdvae import PDVAE, canonicalize
from troupe.model.phase import PhaseParams, dancer_noise, phase_features, window_latents
from troupe.music import audio
from troupe.outputs.choreography import Choreography, file_sha256
from troupe.start_positions import check_spacing, default_start, formation

#: Each stage of a generation is announced here at INFO (the CLI shows ``troupe: ...`` lines; --quiet hides them).
log = logging.getLogger(__name__)

#: Dancer-frames converted at once after the model (6D -> axis-angle, FK, foot locking): bounds the
#: rotation matrices those steps hold (about 2 kB per dancer-frame) whatever the number of dancers.
CHUNK_DANCER_FRAMES = 16 * 1800


def _dancer_chunks(n: int, frames: int) -> list[slice]:
    step = max(1, CHUNK_DANCER_FRAMES // max(frames, 1))
    return [slice(i, min(n, i + step)) for i in range(0, n, step)]


def _first_frames(feats: audio.MusicFeatures, frames: int) -> audio.MusicFeatures:
    """``feats`` cut to its first ``frames`` frames (the features and the beats within them)."""
    if frames >= feats.num_frames:
        return feats
    keep = np.asarray(feats.beat_frames) < frames
    return dataclasses.replace(feats, features=feats.features[:frames], beat_frames=feats.beat_frames[keep],
                               beat_times=feats.beat_times[keep], duration_s=min(feats.duration_s, frames / feats.fps))


class DanceGenerator:
    """Load a checkpoint once, then generate dances for any music and any number of dancers.

    >>> gen = DanceGenerator.from_checkpoint("checkpoints/troupe-tiny.ckpt")   # doctest: +SKIP
    >>> dance = gen.generate("song.mp3", dancers=8, seed=1)                    # doctest: +SKIP
    >>> dance.save("dance.npz")                                               # doctest: +SKIP
    """

    def __init__(self, model: PDVAE, checkpoint_info: dict | None = None, checkpoint_name: str = ""):
        self.model = model.eval()
        self.info = checkpoint_info or {}
        self.checkpoint_name = checkpoint_name
        self.cfg = model.cfg
        #: Seconds of the last generation spent in the model's forward passes ("model_s") and in the
        #: windowed generation loop as a whole ("dance_s"); what troupe bench reports.
        self.last_timing: dict[str, float] = {}

    @classmethod
    def from_checkpoint(cls, path: str | Path | None = None) -> "DanceGenerator":
        """Load ``path``, or the shipped model when None."""
        from troupe.train.checkpoint import load_checkpoint, shipped_checkpoint

        path = Path(path) if path else shipped_checkpoint()
        model, _, ckpt = load_checkpoint(path)
        return cls(model, ckpt.get("troupe", {}), path.name)

    # ------------------------------------------------------------------ public API
    def generate(self, music, dancers: int, options: GenerateOptions | None = None, *,
                 on_progress: Callable[[float], None] | None = None, **fields) -> Choreography:
        """Generate a dance.

        Args:
            music: an audio file path, or precomputed :class:`troupe.music.audio.MusicFeatures`.
            dancers: how many (1 .. ``max_dancers``).
            options: every other choice (:class:`troupe.generate.options.GenerateOptions`, which says what
                each field does); None: the defaults.
            on_progress: called with the fraction of the work done (0..1), after each window.
            fields: GenerateOptions fields by name (``seed=1, beat_snap=False``), overriding ``options``'s;
                a name that is no field raises TypeError.
        """
        if options is not None and not isinstance(options, GenerateOptions):
            raise TypeError(f"options must be a GenerateOptions, got {type(options).__name__} "
                            "(pass the seed and the other options by name: seed=1)")
        opts = (options if options is not None else GenerateOptions()).replace(**fields)
        check_dancers(dancers, opts.max_dancers)
        duration, max_seconds, neural = opts.duration, opts.max_seconds, opts.engine == "neural"
        meta = {"seed": int(opts.seed), "checkpoint": self.checkpoint_name, "troupe_version": __version__,
                "engine": opts.engine}
        if opts.database is not None:  # engine match (GenerateOptions refuses it otherwise); before the music is read
            meta["database"] = check_database(opts.database).name
        elif not neural:
            from troupe.generate.motion_db import SHIPPED_NAME

            meta["database"] = SHIPPED_NAME
        if isinstance(music, audio.MusicFeatures):
            feats = music
        else:
            path = Path(music)
            first = "" if audio.kernels_compiled() else " (the first run in a new environment also compiles librosa's " \
                                                         "kernels, 25-30 s)"
            log.info("reading the music %s and its features: onsets, beats, chroma%s", path.name, first)
            feats = audio.music_features(path, fps=self.cfg.fps, duration=duration, max_seconds=max_seconds)
            meta.update(music=str(path), music_sha256=file_sha256(path))
        total = feats.num_frames
        if duration is not None:
            want = int(round(duration * self.cfg.fps))
            if want > total:
                raise TroupeError(f"--duration {duration:g} s is longer than the music ({total / self.cfg.fps:.1f} s)")
            total = max(1, want)
        if total / self.cfg.fps > max_seconds:
            raise TroupeError(f"music longer than {max_seconds:g} s; pass --duration to use part of it "
                              f"or raise the limit with --max-seconds")
        keyframes, start, formation_name = opts.keyframes, opts.start, opts.formation_name
        if opts.formations:  # their changes checked and shown before the model runs
            opts.check_changes(total / self.cfg.fps)
            times = formation_times(opts.formations, opts.change_every, feats.features[:total], self.cfg.fps, dancers)
            keyframes = formation_keyframes(list(opts.formations), dancers, times, total / self.cfg.fps)
        if keyframes is not None:
            if keyframes.num_dancers != dancers:
                raise TroupeError(f"the keyframes list {keyframes.num_dancers} dancers but --dancers is {dancers}")
            check_within(keyframes, total / self.cfg.fps)  # before the model runs, not after
            start, formation_name = keyframes.positions[0], None
        pos0 = self._start_positions(dancers, opts.seed, formation_name, start)
        bf16 = (self.resolve_precision(opts.precision) if neural else resolve_precision(opts.precision)) == "bf16"
        steps = opts.steps and opts.foot_lock and neural  # stepping follows the neural engine's travel and turns
        meta["precision"] = "bf16" if bf16 else "fp32"
        snap = opts.beat_snap and neural  # the match engine's clips keep their own timing, chosen for the beat
        meta.update(beat_snap=bool(snap), sway=bool(opts.sway), ground=bool(opts.ground), steps=bool(steps))
        plan = self.info.get("turn_plan") if opts.turns and neural else None
        meta["turns"] = plan is not None
        headings = None
        if plan is not None:  # drawn before the model runs, from its own stream: the same seed, the same turns
            headings = turn_plan.draw_turns(plan, feats.beat_positions, feats.features[:, turn_plan.ONSET], dancers,
                                            total, np.random.default_rng([int(opts.seed), turn_plan.SEED_STREAM]))
        if opts.temperature != 1.0:
            meta["temperature"] = float(opts.temperature)
        meta["unison"] = float(opts.unison)
        if opts.latents is not None:
            want = len(window_starts(max(total, self.cfg.window), self.cfg.window))
            if len(opts.latents) != want or any(z.amp.shape != (dancers, self.cfg.phase_channels)
                                                for z in opts.latents):
                raise TroupeError(f"latents must be {want} windows of ({dancers}, {self.cfg.phase_channels}) phase "
                                  f"parameters for this music and duration, got {len(opts.latents)}")
            meta["latents"] = "given"
        self.last_timing, started = {"model_s": 0.0}, time.perf_counter()
        if neural:
            motion = self._dance(feats.features[:total], pos0, opts, on_progress, bf16)
        else:
            motion = self._match_motion(_first_frames(feats, total), pos0, opts, on_progress)
        poses, root, contacts = self._settle(*motion, feats.beat_positions if snap else None, keyframes,
                                             headings)
        self.last_timing["dance_s"] = time.perf_counter() - started
        log.info("forward kinematics%s", " and foot locking" if opts.foot_lock else "")
        # frame-major on disk: the capsule pass reads it a block of frames (every dancer) at a time
        joints = spill.allocate(poses.shape[:2] + (skeleton.NUM_JOINTS, 3), spill.is_spilled(poses), major_axis=1)
        for part in _dancer_chunks(dancers, total):  # chunks bound the rotation matrices FK and IK hold
            p, r = np.asarray(poses[part]), root[part]

            def found(joints, part=part):  # the model's contacts or the motion's own; the database's as they are
                if not neural:
                    return footlock.leg_contacts(np.asarray(contacts[part]))
                return footlock.detect_contacts(np.asarray(contacts[part]), joints, self.cfg.fps)

            if opts.foot_lock:  # before the capsule pass, so that the solved legs are kept clear of others too
                # one forward kinematics pass: grounding (the pelvis on the planted feet, as the data stand)
                # and the contacts to lock work on the joints foot_lock computes
                p, r, j = footlock.foot_lock(p, r, found, with_joints=True, ground=opts.ground, steps=steps,
                                             fps=self.cfg.fps, beats=feats.beat_positions, floor=opts.ground,
                                             release=footlock.RELEASE_LIFT_M, turn_steps=headings is not None,
                                             **self._lock_feet(contacts, part, neural))
            else:
                j = skeleton.smpl_to_joints(p, r)
                if opts.ground:
                    offset = footlock.ground_offset(j, found(j))
                    r = np.array(r, np.float32)
                    r[..., 1] += offset
                    j[..., 1] += offset[..., None]
            poses[part], root[part] = p, r
            joints[part] = j
            spill.release(poses, joints, contacts)
        log.info("separating bodies that touch")
        placed = root.copy()
        joints, root = separate_bodies(joints, root, in_place=spill.is_spilled(joints))
        if opts.foot_lock and not neural:  # the database's feet stay exactly planted where bodies were pushed apart
            joints, root = self._relock_pushed(poses, root, joints, contacts, placed, opts.ground)
        return Choreography(poses, root, joints, self.cfg.fps, meta)

    def _relock_pushed(self, poses: np.ndarray, root: np.ndarray, joints: np.ndarray, contacts: np.ndarray,
                       placed: np.ndarray, floor: bool) -> tuple[np.ndarray, np.ndarray]:
        """The match engine's feet locked again on the dancers the body separation moved (``root`` (n, T, 3)
        differs from ``placed``), then the bodies separated once more: the solved legs may reach a neighbour,
        and the bodies win over the last of the hold. ``poses`` (n, T, 72) is updated in place; returns
        ``(joints, root)``."""
        pushed = np.flatnonzero(np.abs(root - placed).max(axis=(1, 2)) > 0)
        if not len(pushed):
            return joints, root
        size = max(1, CHUNK_DANCER_FRAMES // max(root.shape[1], 1))
        for part in (pushed[i:i + size] for i in range(0, len(pushed), size)):
            poses[part], root[part], joints[part] = footlock.foot_lock(
                np.asarray(poses[part]), root[part], footlock.leg_contacts(np.asarray(contacts[part])),
                with_joints=True, fps=self.cfg.fps, floor=floor, release=footlock.RELEASE_LIFT_M,
                **self._lock_feet(contacts, part, neural=False))
            spill.release(poses, joints)
        return separate_bodies(joints, root, in_place=spill.is_spilled(joints))

    @staticmethod
    def _lock_feet(contacts: np.ndarray, part, neural: bool) -> dict:
        """Foot locking's per-engine keywords for dancers ``part`` of ``contacts`` (n, T, 4): the neural engine's
        ankles on a leash (:data:`footlock.HOLD_LEASH_M`); the match engine's toes, planted in the database,
        held exactly (no leash: its clips travel as the data did; solved in float64, as the data's are)."""
        if neural:
            return {}
        return {"toe_contact": footlock.toe_contacts(np.asarray(contacts[part])), "leash": None, "exact": True}

    @torch.no_grad()
    def encode(self, smpl_poses: np.ndarray, root_trans: np.ndarray, music: audio.MusicFeatures) -> list[PhaseParams]:
        """The encoder's posterior means of a group dance, one per generation window.

        Passed to :meth:`generate` as ``latents`` with the same music (``duration`` = t / fps when
        the music is longer than the dance), they re-dance it through
        the decoder, the global motion predictor and every generation step, with the prior left
        out: what the model would make of a perfect prior (``benchmarks/quality.py`` scores it).

        Args:
            smpl_poses: (n, t, 72) axis-angle radians; root_trans: (n, t, 3) metres; t >= the
                model's window.
            music: features of at least t frames at the model's frame rate.
        Returns:
            one :class:`PhaseParams` per window of :func:`window_starts` (t, window), fields (n, d),
            spreads -inf (points).
        """
        model, w = self.model, self.cfg.window
        poses = torch.as_tensor(np.asarray(smpl_poses, dtype=np.float32))
        trans = torch.as_tensor(np.asarray(root_trans, dtype=np.float32))
        if poses.ndim != 3 or poses.shape[-1] != 3 * skeleton.NUM_JOINTS or trans.shape != poses.shape[:2] + (3,):
            raise TroupeError(f"encode needs poses (n, t, {3 * skeleton.NUM_JOINTS}) and root (n, t, 3), "
                              f"got {tuple(poses.shape)} and {tuple(trans.shape)}")
        t = poses.shape[1]
        if t < w or music.num_frames < t:
            raise TroupeError(f"encode needs at least {w} frames of motion and as many of music, "
                              f"got {t} frames of motion and {music.num_frames} of music")
        feats = torch.from_numpy(np.ascontiguousarray(music.features, dtype=np.float32))
        out = []
        for s in window_starts(t, w):
            target = model.motion_norm.normalize(canonicalize(model.layout.pack(poses[:, s:s + w], trans[:, s:s + w]),
                                                              model.layout))
            emb = model.embed_music(feats[None, s:s + w])
            out.append(model.encoder(target[None], emb).sample(scale=0.0).index(0))
        return out

    def resolve_precision(self, precision: str) -> str:
        """"fp32" or "bf16" for ``precision`` with this model: ``auto`` times this model's decoding in both
        the first time it is needed on a CPU with AVX512-BF16 but no AMX (:mod:`troupe.generate.precision`)."""
        return resolve_precision(precision, measure=self.time_precisions, model_key=self._size_key())

    def auto_precision(self) -> tuple[str, str]:
        """What ``--precision auto`` takes with this model here, and why
        (:func:`troupe.generate.precision.auto_precision`)."""
        from troupe.generate.precision import auto_precision

        return auto_precision(self.time_precisions, self._size_key())

    def _size_key(self) -> str:
        c = self.cfg
        return f"model width {c.width}, blocks {c.blocks}, ff {c.ff}, window {c.window}"

    def time_precisions(self, pairs: int = 5) -> dict:
        """Time one window of :data:`~troupe.generate.precision.TIMED_DANCERS` dancers decoded (the neural
        engine's decoder and global motion predictor, random music) in fp32 and in bf16, back to back,
        ``pairs`` times after one untimed run each.

        Timed on one torch thread in that thread's CPU time, which other processes on a shared machine
        hardly move (on 2 cores under a load of 5-6, wall times of the same run varied 0.3-4 s, its CPU
        time 0.124-0.128 s); the fastest run of each decides.

        Returns:
            ``{"fp32_s", "bf16_s"}``: the fastest run's CPU seconds of each; ``"ratio"``: bf16 / fp32 of
            those; ``"dancers"``, ``"pairs"``.
        """
        from troupe.generate.precision import TIMED_DANCERS

        music = np.random.default_rng(0).standard_normal((self.cfg.window, self.cfg.music_dim)).astype(np.float32)
        pos0 = formation("grid", TIMED_DANCERS)
        opts = GenerateOptions(progress=False, turns=False)
        times: dict[str, list[float]] = {"fp32": [], "bf16": []}
        saved, threads = dict(self.last_timing), torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            for rep in range(pairs + 1):
                for name, got in times.items():
                    tick = time.thread_time()
                    self._dance(music, pos0, opts, bf16=name == "bf16")
                    if rep:
                        got.append(time.thread_time() - tick)
        finally:
            torch.set_num_threads(threads)
            self.last_timing = saved
        fp32, bf16 = min(times["fp32"]), min(times["bf16"])
        return {"fp32_s": round(fp32, 4), "bf16_s": round(bf16, 4), "ratio": round(bf16 / fp32, 3),
                "dancers": TIMED_DANCERS, "pairs": pairs}

    # ------------------------------------------------------------------ internals
    def _start_positions(self, n, seed, name, start) -> np.ndarray:
        if start is not None:
            pos = np.asarray(start, dtype=np.float32)
            if pos.shape != (n, 2):
                raise TroupeError(f"need {n} start positions of [x, z], got shape {pos.shape}")
            check_spacing(pos)
            return pos
        if name is None:
            return default_start(n, self.info.get("start_mixture"), seed=seed)
        return formation(name, n, seed=seed)

    @staticmethod
    def _precision(bf16: bool):
        """Autocast the model's matmuls to bfloat16 (weights stay fp32; outputs are cast back); the
        decoder's and the global predictor's edge layers opt out (:func:`troupe.model.layers.fp32_layer`)."""
        return torch.autocast("cpu", dtype=torch.bfloat16) if bf16 else contextlib.nullcontext()

    @torch.no_grad()
    def _dance(self, features: np.ndarray, pos0: np.ndarray, opts: GenerateOptions,
               on_progress: Callable[[float], None] | None = None, bf16: bool = False):
        """The neural engine: the windowed decoding of the module docstring's steps 1-4.

        Args:
            features: music features (T, FEATURE_DIM) of the frames to dance.
            pos0: start positions (n, 2) m.
            opts: the options (seed, batch, progress, latents, temperature, unison and sway are read here).
            on_progress: called with the fraction of windows done (0..1) after each window.
            bf16: the model's matrix products in bfloat16 (:meth:`_precision`).
        Returns:
            ``(rot6d, contacts, height, root_xz)``: 6D rotations (n, >= T, 144) float32, foot contacts
            (n, >= T, 4), pelvis height (n, >= T) m and floor path (n, T, 2) m (T frames of music shorter
            than a window give a window's frames but the first T of the path).
        """
        seed, batch, progress, latents, sway = opts.seed, opts.batch, opts.progress, opts.latents, opts.sway
        temperature, unison = float(opts.temperature), float(opts.unison)
        model, w = self.model, self.cfg.window
        n, total = len(pos0), len(features)
        music = torch.from_numpy(np.ascontiguousarray(features, dtype=np.float32))
        if total < w:  # short music: decode one full window over the music played in a loop
            music = music[torch.arange(w) % total]
        frames = max(total, w)
        starts = window_starts(frames, w)
        weights = blend_weights(starts, w)
        model_s = 0.0
        eps_a, eps_s = dancer_noise(n, self.cfg.phase_channels, seed, temperature, unison)

        spilled = n * frames > spill.SPILL_DANCER_FRAMES  # a big dance lives in scratch files (troupe.spill)
        rot6d = spill.allocate((n, frames, skeleton.NUM_JOINTS * 6), spilled)
        contacts = spill.allocate((n, frames, len(skeleton.FOOT_JOINTS)), spilled)
        height = np.zeros((n, frames), np.float32)
        vel = np.zeros((n, frames, 2), np.float32)
        root_xz = np.zeros((n, frames, 2), np.float32)
        root_xz[:, 0] = pos0
        # where each dancer belongs (integrate_home): its place; keyframes are followed after (follow_paths),
        # so that dancers with one latent keep paths of one shape, whatever their keyframes
        home = torch.from_numpy(np.asarray(pos0, np.float32))
        rot_slice, contact_slice = model.layout.slices["rot6d"], model.layout.slices["contacts"]
        root_slice = model.layout.slices["root_trans"]
        prev: tuple[PhaseParams, int] | None = None
        log.info("generating %d dancer%s x %.1f s in %d windows", n, "s" * (n != 1), total / self.cfg.fps, len(starts))
        bar = tqdm(total=len(starts), desc="generating", unit="window", disable=not progress)
        for wi, s in enumerate(starts):
            # the prior runs once per window in fp32: a frequency in bf16 (3 significant digits) would
            # drift the periodic curve by a large fraction of a cycle over a window
            tick = time.perf_counter()
            prior, kv = model.prior_for(music[None, s:s + w])
            model_s += time.perf_counter() - tick
            prior = prior.index(0)  # (d,)
            if latents is not None:  # given phase parameters (encode) instead of prior samples
                z = latents[wi]
            else:
                z = window_latents(prior, eps_a, eps_s, prev, s, w)
            prev = (z, s)
            # positions at the window start are final (all earlier windows are blended in)
            start_xz = root_xz[:, s]
            colours = colour_graph(start_xz, self.cfg.neighbours)
            win_xz = np.zeros((n, w, 2), np.float32)
            t_idx = torch.arange(w)
            for c in range(int(colours.max()) + 1):
                members = np.flatnonzero(colours == c)
                earlier = np.flatnonzero(colours < c)
                for chunk in np.array_split(members, max(1, math.ceil(len(members) / batch))):
                    zc = z.index(torch.from_numpy(chunk)).index((None,))  # (1, c, d)
                    tick = time.perf_counter()
                    with self._precision(bf16):
                        local = model.decoder(model.curve(zc, w), kv).float()  # normalised (1, c, w, D)
                    nb, nb_ok = self._neighbours(start_xz, chunk, earlier, win_xz)
                    with self._precision(bf16):
                        v, h = model.global_motion(local, phase_features(zc, t_idx), nb[None], nb_ok[None])
                    v, h = v.float(), h.float()
                    model_s += time.perf_counter() - tick
                    raw = model.motion_norm.denormalize(local)[0]
                    if sway:  # the predictor's travel and height plus the fast part of the decoder's root
                        decoder_root = raw[..., root_slice]
                        v = v + root_sway(decoder_root[..., [0, 2]], self.cfg.fps)[None]
                        h = h + root_bounce(decoder_root[..., 1], self.cfg.fps)[None]
                    wt = torch.from_numpy(weights[wi])[None, :, None]
                    rot6d[chunk, s:s + w] += (raw[..., rot_slice] * wt).numpy()
                    contacts[chunk, s:s + w] += (raw[..., contact_slice] * wt).numpy()
                    height[chunk, s:s + w] += (h[0] * wt[..., 0]).numpy()
                    vel[chunk, s:s + w] += (v[0] * wt).numpy()
                    win_xz[chunk] = integrate_home(torch.from_numpy(start_xz[chunk]), v[0], home[chunk],
                                                   self.cfg.fps).numpy()
                    if spilled:  # hand back this chunk's pages now, not after the whole window
                        spill.release(rot6d, contacts)
            end = starts[wi + 1] if wi + 1 < len(starts) else frames
            if end < frames:  # one frame more: the next window starts from it
                end += 1
            root_xz[:, s:end] = integrate_home(torch.from_numpy(start_xz), torch.from_numpy(vel[:, s:end]), home,
                                               self.cfg.fps).numpy()
            spill.release(rot6d, contacts)
            bar.update(1)
            if on_progress is not None:
                on_progress((wi + 1) / len(starts))
        bar.close()
        self.last_timing["model_s"] = model_s
        return rot6d, contacts, height, root_xz[:, :total]

    def _match_motion(self, feats: audio.MusicFeatures, pos0: np.ndarray, opts: GenerateOptions,
                      on_progress: Callable[[float], None] | None = None):
        """The match engine (:func:`troupe.generate.matching.match_motion`, imported when used).

        Args:
            feats: the music features of the T frames to dance (cut to ``opts.duration``).
            pos0: start positions (n, 2) m (from ``start``, the keyframes, the formation or the mixture).
            opts: the options (``database``, ``seed``, ``progress``, ...).
            on_progress: called with the fraction done (0..1).
        Returns:
            ``(rot6d, contacts, height, root_xz)``: 6D rotations (n, T, 144) float32, foot-contact labels
            (n, T, 4), pelvis height (n, T) m, floor position (n, T, 2) m; :meth:`_settle` then applies
            beat snap, the keyframes, the collision pass and the joint angles as for the neural engine.
        """
        from troupe.generate import matching

        return matching.match_motion(self, feats, pos0, opts, on_progress)

    def _settle(self, rot6d: np.ndarray, contacts: np.ndarray, height: np.ndarray, root_xz: np.ndarray,
                beats: np.ndarray | None = None, keys: Keyframes | None = None,
                headings: turn_plan.DrawnTurns | None = None):
        """Either engine's motion -> joint angles and root, before forward kinematics.

        Beat snap onto ``beats`` (frames; None: none), the paths to the keyframes ``keys``, the collision
        pass, 6D -> axis-angle with the turn plan's ``headings`` (None: the motion's own) and the keyframes'
        facing. ``rot6d`` (n, >= T, 144), ``contacts`` (n, >= T, 4), ``height`` (n, >= T) m, ``root_xz``
        (n, T, 2) m, T its frames; may be changed in place.

        Returns:
            ``(poses, root, contacts)``: axis-angle (n, T, 72) radians, root (n, T, 3) m float32, (n, T, 4).
        """
        n, total = root_xz.shape[:2]
        if beats is not None:
            log.info("beat snap: re-timing each dancer onto the music's beats")
            beat_snap.snap_dance(rot6d, contacts, height, root_xz, beats, total, self.cfg.fps,
                                 _dancer_chunks(n, total))
        if keys is not None:
            log.info("following the keyframes")
            root_xz = follow_paths(root_xz, keys, self.cfg.fps)
        log.info("separating paths that collide")
        root_xz = resolve_collisions(root_xz)
        log.info("joint angles")
        poses = spill.allocate((n, total, skeleton.NUM_JOINTS * 3), spill.is_spilled(rot6d))
        for part in _dancer_chunks(n, total):
            d6 = torch.from_numpy(np.ascontiguousarray(rot6d[part, :total])).reshape(-1, total, skeleton.NUM_JOINTS, 6)
            poses[part] = skeleton.sixd_to_axis_angle(d6).reshape(-1, total, skeleton.NUM_JOINTS * 3).numpy()
            if headings is not None:  # the plan's slow heading in place of the decoder's (its twists stay)
                own = turn_plan.slow_heading(turn_plan.heading(poses[part]), self.cfg.fps)
                poses[part] = turn_plan.turn(poses[part], headings.headings(part) - own)
            if keys is not None:
                poses[part] = follow_facing(poses[part], keys.subset(part), self.cfg.fps)
            spill.release(rot6d, poses)
        del rot6d
        root = np.stack((root_xz[..., 0], height[:, :total], root_xz[..., 1]), axis=-1)
        return poses, root.astype(np.float32), contacts[:, :total]

    def _neighbours(self, start_xz, chunk, earlier, win_xz):
        """Trajectories (c, k, w, 2) of each dancer's k nearest earlier-coloured neighbours, relative
        to its own window start, and their mask (c, k)."""
        k, w = self.cfg.neighbours, self.cfg.window
        nb = torch.zeros(len(chunk), k, w, 2)
        ok = torch.zeros(len(chunk), k, dtype=torch.bool)
        if len(earlier):
            kk = min(k, len(earlier))
            _, idx = cKDTree(start_xz[earlier]).query(start_xz[chunk], kk)
            idx = earlier[np.asarray(idx).reshape(len(chunk), kk)]
            rel = win_xz[idx] - start_xz[chunk][:, None, None, :]
            nb[:, :kk] = torch.from_numpy(rel)
            ok[:, :kk] = True
        return nb, ok

