"""``troupe data build``: a group-dance training set from unpaired mocap (BVH) and music.

Method:

1. every BVH clip is retargeted onto SMPL (:mod:`troupe.data.retargeting`), resampled to the
   model's frame rate and put on the floor;
2. its kinematic beats are the local minima of the mean joint speed (smoothed over
   :data:`troupe.motion.KINEMATIC_SMOOTH_S`), the music's beats come from :func:`troupe.music.audio.music_features`;
3. each clip is time-warped so its beats fall on the music's beats: a dynamic programme
   pairs kinematic beats with music beats (in order; a pair may skip music beats, so a
   clip can move at half time; skipping a kinematic beat costs SKIP_COST) such that the
   playback rate between consecutive pairs stays within 1 +- ``max_tempo_change``; the
   time map through the pairs is piecewise linear, its rate smoothed with a Gaussian of
   WARP_SMOOTH_S, so it stays monotone and within the bound; rotations are sampled by
   slerp, translation linearly;
4. a group takes one clip for all its dancers (unison, half the groups) or one clip
   each, chosen with preference for clips that align well with the track; each dancer's
   root path is centred on its slot of a formation
   (:func:`troupe.synth.choreo_synth.formation_slots`), the formation widened until no
   two dancers come closer than MIN_SEPARATION; some dancers are mirrored;
5. the group's music is the track from a beat onwards, cut to the group's length.

Output is the AIOZ-GDance layout (:mod:`troupe.data.gdance` reads it), built in a
temporary folder and renamed. With three clips or more, splits are by clip (val and
test groups use clips train groups never see). Limits: a clip whose tempo is further
than ``max_tempo_change`` from the music's (or from half or double it) keeps few beats
aligned; motion between beats is only stretched, never re-choreographed; dancers do not
interact.

Steps 2-4 (beats, alignment, warp, mirroring, formation placement and their constants) are
:mod:`troupe.synth.beat_warp`.
"""

from __future__ import annotations

import json
import logging
import pickle
import re
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import soundfile as sf
from tqdm import tqdm

from troupe import __version__
from troupe.constants import FPS, MAX_GROUPS
from troupe.data import gdance, retargeting
from troupe.errors import TroupeError
from troupe.fileio import atomic_folder, check_output_folder
from troupe.generate.options import check_between
from troupe.music import audio, feature_cache
from troupe.synth import beat_warp, choreo_synth

log = logging.getLogger(__name__)

MIRROR_PROB = 0.3


@dataclass(frozen=True)
class BuildConfig:
    """Parameters of ``troupe data build``."""

    groups: int = 50
    seed: int = 0
    min_dancers: int = 2
    max_dancers: int = 5
    max_tempo_change: float = 0.15
    rig: str = "auto"
    up: str = "auto"
    fps: int = FPS
    min_seconds: float = 4.0
    val_fraction: float = 0.1
    test_fraction: float = 0.1

    def validate(self) -> None:
        """Raise TroupeError for settings that cannot make a dataset."""
        check_between("--groups", self.groups, 1, MAX_GROUPS, whole=True)
        if not 1 <= self.min_dancers <= self.max_dancers <= 64:
            raise TroupeError(f"need 1 <= min dancers <= max dancers <= 64, got {self.min_dancers}-{self.max_dancers}")
        if not 0.0 <= self.max_tempo_change < 1.0:
            raise TroupeError(f"--max-tempo-change must be in [0, 1), got {self.max_tempo_change}")
        if not self.min_seconds > 0:
            raise TroupeError(f"the shortest group must last a positive time, got {self.min_seconds}")


# ----------------------------------------------------------------------------- inputs
@dataclass(frozen=True, eq=False)
class Clip:
    """One imported mocap clip at the build's frame rate: (t, 72) / (t, 3) and its kinematic beats."""

    name: str
    smpl_poses: np.ndarray
    root_trans: np.ndarray
    beats: np.ndarray
    rig: str


@dataclass(frozen=True, eq=False)
class Track:
    """One music file and its beats in frames (floats, at the build's frame rate)."""

    path: Path
    beats: np.ndarray
    frames: int


def import_clips(folder: Path, cfg: BuildConfig, progress: bool) -> list[Clip]:
    """Every skeleton of every ``*.bvh`` under ``folder``, retargeted, resampled and grounded."""
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() == ".bvh" and p.is_file())
    if not files:
        raise TroupeError(f"no .bvh files in {folder}")
    clips = []
    for path in tqdm(files, desc="importing mocap", unit="clip", disable=not progress):
        motions = retargeting.import_bvh_all(path, rig=cfg.rig, fps=cfg.fps, up=cfg.up, ground=True)
        for k, motion in enumerate(motions):
            name = str(path.relative_to(folder)) + (f"#{k}" if len(motions) > 1 else "")
            if len(motion.smpl_poses) < 3:
                log.warning("skipping %s: fewer than three frames", name)
                continue
            beats = beat_warp.kinematic_beats(motion.smpl_poses, motion.root_trans, cfg.fps)
            clips.append(Clip(name, motion.smpl_poses, motion.root_trans, beats, motion.rig))
    return clips


def load_tracks(folder: Path, cfg: BuildConfig, workers: int | None, progress: bool) -> list[Track]:
    """Every audio file under ``folder`` with its (cached) beats."""
    files = sorted(p for p in folder.rglob("*") if p.suffix.lower() in gdance.MUSIC_SUFFIXES and p.is_file())
    if not files:
        raise TroupeError(f"no music files ({', '.join(gdance.MUSIC_SUFFIXES)}) in {folder}")
    feature_cache.precompute_music_features(files, fps=cfg.fps, workers=workers, progress=progress)
    tracks = []
    for path in files:
        feats = feature_cache.cached_music_features(path, fps=cfg.fps)
        tracks.append(Track(path, feats.beat_positions, feats.num_frames))
    return tracks


def assign_clip_splits(n_clips: int, cfg: BuildConfig, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """Clip indices per split: disjoint with three clips or more, else every split uses all clips."""
    everything = np.arange(n_clips)
    if n_clips < 3:
        return {s: everything for s in ("train", "val", "test")}
    order = rng.permutation(n_clips)
    n_val = max(1, int(round(cfg.val_fraction * n_clips)))
    n_test = max(1, int(round(cfg.test_fraction * n_clips)))
    return {"test": np.sort(order[:n_test]), "val": np.sort(order[n_test:n_test + n_val]),
            "train": np.sort(order[n_test + n_val:])}


def group_splits(cfg: BuildConfig) -> list[str]:
    """The split of each group, in group order."""
    n_val = int(round(cfg.val_fraction * cfg.groups))
    n_test = int(round(cfg.test_fraction * cfg.groups))
    if cfg.groups >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    return ["test"] * n_test + ["val"] * n_val + ["train"] * (cfg.groups - n_val - n_test)


# ----------------------------------------------------------------------------- groups
class _Builder:
    """Makes groups from clips and tracks; memoises warps per (clip, track, music start)."""

    def __init__(self, clips: list[Clip], tracks: list[Track], cfg: BuildConfig):
        self.clips, self.tracks, self.cfg = clips, tracks, cfg
        self._warps: dict[tuple[int, int, int], tuple[np.ndarray, int]] = {}

    def warp(self, c: int, t: int, start: int) -> tuple[np.ndarray, int]:
        """(times (u,), matched beats) for clip c on track t from music frame ``start``."""
        key = (c, t, start)
        if key not in self._warps:
            clip, track, cfg = self.clips[c], self.tracks[t], self.cfg
            music = track.beats[track.beats >= start] - start
            frames = track.frames - start
            pairs = beat_warp.align_beats(clip.beats, music, frames, cfg.fps, cfg.max_tempo_change)
            times = beat_warp.warp_times(pairs, len(clip.smpl_poses), frames, cfg.fps, cfg.max_tempo_change)
            self._warps[key] = (times, len(pairs))
        return self._warps[key]

    def fit(self, c: int, t: int) -> float:
        """Share of clip c's kinematic beats that land on track t's beats from its start."""
        return self.warp(c, t, 0)[1] / max(1, len(self.clips[c].beats))

    def group(self, t: int, pool: np.ndarray, rng: np.random.Generator) -> dict | None:
        """One group on track t from clips in ``pool``, or None if it comes out too short."""
        cfg, track = self.cfg, self.tracks[t]
        n = int(rng.integers(cfg.min_dancers, cfg.max_dancers + 1))
        weights = np.array([self.fit(c, t) for c in pool]) ** 2 + 0.05
        weights /= weights.sum()
        if rng.random() < 0.5 or len(pool) == 1:
            chosen = [int(rng.choice(pool, p=weights))] * n
        else:
            chosen = [int(c) for c in rng.choice(pool, n, p=weights, replace=True)]
        longest = max(len(self.clips[c].smpl_poses) for c in chosen)
        starts = [0] + [int(b) for b in track.beats if b <= track.frames - longest]
        start = int(rng.choice(starts))
        warps = [self.warp(c, t, start) for c in chosen]
        frames = min(len(times) for times, _ in warps)
        if frames < cfg.min_seconds * cfg.fps:
            return None
        poses, trans = [], []
        for c, (times, _) in zip(chosen, warps):
            p, r = beat_warp.warp_clip(self.clips[c].smpl_poses, self.clips[c].root_trans, times[:frames])
            if rng.random() < MIRROR_PROB:
                p, r = beat_warp.mirror(p, r)
            poses.append(p)
            trans.append(r)
        formation = str(rng.choice(choreo_synth.FORMATIONS))
        placed, spacing = beat_warp.place_in_formation(np.stack(trans), formation, rng)
        matched = sum(m for _, m in warps) / max(1, sum(len(self.clips[c].beats) for c in chosen))
        return {"smpl_poses": np.stack(poses).astype(np.float32), "root_trans": placed.astype(np.float32),
                "start": start, "frames": frames, "clips": [self.clips[c].name for c in chosen],
                "formation": formation, "spacing_m": float(spacing), "matched_beats": float(matched)}


def _safe_stem(path: Path) -> str:
    return re.sub(r"[^A-Za-z0-9-]+", "-", path.stem).strip("-") or "track"


def write_group(folder: Path, name: str, group: dict, track: Track, wave: np.ndarray, sr: int, fps: int) -> None:
    """Write one group's motion pickle and its music segment into dataset ``folder``."""
    start, frames = group["start"], group["frames"]
    motion = {
        "smpl_poses": group["smpl_poses"], "root_trans": group["root_trans"],
        "meta": {"orig_start": start, "orig_end": start + frames, "fps": fps, "music": track.path.name,
                 "clips": group["clips"], "formation": group["formation"], "spacing_m": group["spacing_m"],
                 "matched_beats": group["matched_beats"], "built": True},
    }
    with open(folder / "motions_smpl" / f"{name}.pkl", "wb") as fh:
        pickle.dump(motion, fh, protocol=4)
    first = int(round(start / fps * sr))
    segment = wave[first:first + int(round(frames / fps * sr))]
    sf.write(folder / "music" / f"{name}.wav", segment, sr, subtype="PCM_16", format="WAV")


def build_dataset(motion_dir: str | Path, music_dir: str | Path, out: str | Path, cfg: BuildConfig = BuildConfig(),
                  overwrite: bool = False, progress: bool = True, workers: int | None = None) -> Path:
    """Build a dataset in the AIOZ-GDance layout at ``out`` from BVH clips and music (see the module docstring).

    Returns the dataset folder. Built in a temporary folder beside ``out`` and renamed;
    an existing non-empty ``out`` is replaced only with ``overwrite``.
    """
    cfg.validate()
    motion_dir, music_dir, out = Path(motion_dir), Path(music_dir), Path(out)
    for folder, what in ((motion_dir, "--motion"), (music_dir, "--music")):
        if not folder.is_dir():
            raise TroupeError(f"{what} {folder} is not a folder")
    check_output_folder(out, overwrite)  # fail before the long work
    clips = import_clips(motion_dir, cfg, progress)
    if not clips:
        raise TroupeError(f"no usable clips in {motion_dir}")
    tracks = load_tracks(music_dir, cfg, workers, progress)
    rng = np.random.default_rng(cfg.seed)
    clip_splits = assign_clip_splits(len(clips), cfg, rng)
    plan = [(g, split, int(rng.integers(len(tracks)))) for g, split in enumerate(group_splits(cfg))]
    builder = _Builder(clips, tracks, cfg)

    with atomic_folder(out, overwrite) as tmp:
        (tmp / "motions_smpl").mkdir()
        (tmp / "music").mkdir()
        members: dict[str, list[str]] = {"train": [], "val": [], "test": []}
        records = []
        bar = tqdm(total=cfg.groups, desc="building groups", unit="group", disable=not progress)
        for t, track in enumerate(tracks):  # one track's audio in memory at a time
            todo = [(g, split) for g, split, tt in plan if tt == t]
            if not todo:
                continue
            wave, sr = audio.load_audio(track.path)
            for g, split in todo:
                group_rng = np.random.default_rng((cfg.seed, g))
                group = None
                for _ in range(10):
                    group = builder.group(t, clip_splits[split], group_rng)
                    if group is not None:
                        break
                bar.update()
                if group is None:
                    log.warning("group %d: no clip combination lasts %.1f s on %s; skipped", g, cfg.min_seconds,
                                track.path.name)
                    continue
                name = f"build_{_safe_stem(track.path)}_g{g:05d}_{group['start']}_{group['start'] + group['frames']}"
                write_group(tmp, name, group, track, wave, sr, cfg.fps)
                members[split].append(name)
                records.append({"name": name, "split": split, **{k: group[k] for k in
                                ("clips", "formation", "spacing_m", "matched_beats", "start", "frames")}})
        bar.close()
        if not records:
            raise TroupeError(f"no group lasts {cfg.min_seconds} s: the clips or the music are too short")
        for split, names in members.items():
            (tmp / f"{split}_split_sequence_names.txt").write_text("".join(f"{n}\n" for n in sorted(names)))
        info = {"generator": "troupe data build", "troupe_version": __version__, **asdict(cfg),
                "clips": [{"name": c.name, "frames": len(c.smpl_poses), "kinematic_beats": len(c.beats), "rig": c.rig}
                          for c in clips],
                "tracks": [{"name": tr.path.name, "frames": tr.frames, "beats": len(tr.beats)} for tr in tracks],
                "groups": records}
        (tmp / "build_info.json").write_text(json.dumps(info, indent=2) + "\n")
    return out
