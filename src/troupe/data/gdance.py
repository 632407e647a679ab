"""Reading a dataset in the AIOZ-GDance layout (the real one, ``troupe data synth``'s or
``troupe data build``'s), and what every dataset reader shares.

Layout::

    DATASET/motions_smpl/<seq>.pkl   smpl_poses (n, t, 72) axis-angle, or (n, t, 69) plus
                                     smpl_orients (n, t, 3); root_trans (n, t, 3) m; meta
    DATASET/music/<seq>.wav          (or .mp3 / .ogg / .flac)
    DATASET/{train,val,test}_split_sequence_names.txt

Shared by all readers (:mod:`troupe.data.aistpp` too): :class:`GroupSequence`, the music
feature cache (:mod:`troupe.music.feature_cache`), resampling with slerp (:func:`sample_motion`), the
loading loop with its skip rules (:func:`collect_sequences`), normalisation statistics
(:func:`dataset_statistics`); :mod:`troupe.data.datasets` reads any supported layout. Dimension legend: ``n`` dancers, ``t`` frames, ``d`` frame size.
"""

from __future__ import annotations

import hashlib
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Callable

import numpy as np
import torch
from tqdm import tqdm

from troupe import skeleton
from troupe.constants import FPS
from troupe.data import safe_pickle
from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.music import audio
from troupe.music.feature_cache import cache_dir, cached_music_features, precompute_music_features

log = logging.getLogger(__name__)

MUSIC_SUFFIXES: tuple[str, ...] = (".wav", ".mp3", ".ogg", ".flac")
#: Bump when the normalisation statistics change meaning.
STATS_CACHE_VERSION = 1


@dataclass(frozen=True)
class GroupSequence:
    """One group's dance with its music, cropped to a common length t.

    ``smpl_poses`` (n, t, 72) axis-angle, ``root_trans`` (n, t, 3) metres,
    ``music`` features (t, F) at ``fps``.
    """

    name: str
    smpl_poses: np.ndarray
    root_trans: np.ndarray
    music: audio.MusicFeatures
    music_path: Path
    fps: int

    @property
    def num_dancers(self) -> int:
        return int(self.smpl_poses.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.smpl_poses.shape[1])

    def joints(self) -> np.ndarray:
        """World joint positions (n, t, 24, 3), metres."""
        return skeleton.smpl_to_joints(self.smpl_poses, self.root_trans)


# ----------------------------------------------------------------------------- reading files
def read_split(root: str | Path, split: str) -> list[str]:
    """Sequence names listed in ``root``'s split file for ``split`` (train / val / test)."""
    path = Path(root) / f"{split}_split_sequence_names.txt"
    if not path.is_file():
        raise TroupeError(f"{path} not found; is {root} a dataset in the AIOZ-GDance layout?")
    return read_name_list(path)


def read_name_list(path: Path) -> list[str]:
    """Names in a list file, one a line; blank lines and ``#`` comments skipped, ``.pkl`` dropped."""
    names = [line.split("#", 1)[0].strip() for line in path.read_text().splitlines()]
    return [n[:-4] if n.endswith(".pkl") else n for n in names if n]


def read_motion(path: str | Path) -> tuple[np.ndarray, np.ndarray, dict]:
    """Read one motion pickle -> (smpl_poses (n, t, 72), root_trans (n, t, 3), meta dict).

    Accepts 72-column poses, or 69 columns with ``smpl_orients`` (n, t, 3) as the root
    orientation, and single-dancer arrays (t, 72) / (t, 3). Raises TroupeError naming
    the file for anything else (missing keys, wrong shapes, NaN or inf).
    """
    path = Path(path)
    data = safe_pickle.load(path)
    if not isinstance(data, dict):
        raise TroupeError(f"{path}: expected a dict with smpl_poses and root_trans, got {type(data).__name__}")
    missing = [k for k in ("smpl_poses", "root_trans") if k not in data]
    if missing:
        raise TroupeError(f"{path}: missing {', '.join(missing)}")
    try:
        with np.errstate(over="ignore"):  # numbers beyond float32 become inf and are refused below
            poses = np.asarray(data["smpl_poses"], dtype=np.float32)
            trans = np.asarray(data["root_trans"], dtype=np.float32)
            orients = data.get("smpl_orients")
            orients = None if orients is None else np.asarray(orients, dtype=np.float32)
    except (TypeError, ValueError):
        raise TroupeError(f"{path}: smpl_poses / root_trans are not numeric arrays") from None
    if poses.ndim == 2:
        poses, trans = poses[None], trans[None]
        orients = None if orients is None else orients[None]
    if poses.ndim != 3 or poses.shape[-1] not in (69, 72):
        raise TroupeError(f"{path}: smpl_poses must be (dancers, frames, 72 or 69), got {poses.shape}")
    if poses.shape[-1] == 69:
        if orients is None or orients.shape != poses.shape[:2] + (3,):
            raise TroupeError(f"{path}: 69-column smpl_poses need smpl_orients of shape {poses.shape[:2] + (3,)}")
        poses = np.concatenate((orients, poses), axis=-1)
    if trans.shape != poses.shape[:2] + (3,):
        raise TroupeError(f"{path}: root_trans must be {poses.shape[:2] + (3,)}, got {trans.shape}")
    if poses.shape[0] < 1 or poses.shape[1] < 1:
        raise TroupeError(f"{path}: no dancers or no frames")
    if not (np.isfinite(poses).all() and np.isfinite(trans).all()):
        raise TroupeError(f"{path}: contains NaN or inf values")
    meta = data.get("meta") if isinstance(data.get("meta"), dict) else {}
    return poses, trans, meta


def find_audio(folder: Path, stem: str) -> Path | None:
    """``folder/stem`` with the first of MUSIC_SUFFIXES that exists, else None."""
    for suffix in MUSIC_SUFFIXES:
        path = folder / f"{stem}{suffix}"
        if path.is_file():
            return path
    return None


def find_music(root: str | Path, name: str) -> Path:
    """The audio file of sequence ``name`` in ``root/music``."""
    path = find_audio(Path(root) / "music", name)
    if path is None:
        raise TroupeError(f"no music for {name} in {Path(root) / 'music'} (looked for {', '.join(MUSIC_SUFFIXES)})")
    return path


# ----------------------------------------------------------------------------- resampling
def sample_motion(smpl_poses: np.ndarray, root_trans: np.ndarray, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Motion at fractional frame times: rotations by slerp per joint, translation linearly.

    Args:
        smpl_poses: (..., t, 72) axis-angle.
        root_trans: (..., t, 3) metres.
        times: (u,) frame positions, clipped to [0, t - 1]; whole numbers copy frames exactly.
    Returns:
        (smpl_poses (..., u, 72), root_trans (..., u, 3)) float32.
    """
    poses = np.asarray(smpl_poses, dtype=np.float64)
    trans = np.asarray(root_trans, dtype=np.float64)
    t = poses.shape[-2]
    times = np.clip(np.asarray(times, dtype=np.float64).reshape(-1), 0.0, t - 1)
    i0 = np.floor(times).astype(np.int64)
    i1 = np.minimum(i0 + 1, t - 1)
    w = times - i0
    aa = torch.from_numpy(poses.reshape(*poses.shape[:-1], skeleton.NUM_JOINTS, 3))
    r0 = skeleton.axis_angle_to_matrix(aa[..., i0, :, :])  # (..., u, 24, 3, 3)
    r1 = skeleton.axis_angle_to_matrix(aa[..., i1, :, :])
    rel = skeleton.matrix_to_axis_angle(r0.transpose(-1, -2) @ r1)  # (..., u, 24, 3)
    step = skeleton.axis_angle_to_matrix(rel * torch.from_numpy(w)[:, None, None])
    slerped = skeleton.matrix_to_axis_angle(r0 @ step).numpy().reshape(*poses.shape[:-2], len(times), -1)
    out_poses = np.where((w == 0)[:, None], poses[..., i0, :], slerped)
    out_trans = trans[..., i0, :] * (1 - w)[:, None] + trans[..., i1, :] * w[:, None]
    return out_poses.astype(np.float32), out_trans.astype(np.float32)


def resample_motion(smpl_poses: np.ndarray, root_trans: np.ndarray, src_fps: float,
                    dst_fps: float) -> tuple[np.ndarray, np.ndarray]:
    """Resample (..., t, 72) / (..., t, 3) motion from ``src_fps`` to ``dst_fps`` (see :func:`sample_motion`).

    Output frame k is at source time k / dst_fps; 60 -> 30 fps keeps every other frame exactly.
    """
    if not (src_fps > 0 and dst_fps > 0):
        raise TroupeError(f"frame rates must be positive, got {src_fps} and {dst_fps}")
    if src_fps == dst_fps:
        return np.asarray(smpl_poses, dtype=np.float32), np.asarray(root_trans, dtype=np.float32)
    t = np.asarray(smpl_poses).shape[-2]
    count = int(np.floor((t - 1) * dst_fps / src_fps + 1e-9)) + 1
    return sample_motion(smpl_poses, root_trans, np.arange(count) * (src_fps / dst_fps))


#: Share of frames whose lowest foot joint may be below the floor found by :func:`floor_offset`.
FLOOR_PERCENTILE = 5.0


def floor_offset(smpl_poses: np.ndarray, root_trans: np.ndarray) -> float:
    """Height (m) of the floor under one dancer: the FLOOR_PERCENTILE-th percentile over
    frames of the lowest foot joint, so a few glitched frames below the floor do not lift it.

    ``smpl_poses`` (t, 72), ``root_trans`` (t, 3).
    """
    lowest = skeleton.lowest_foot_height(skeleton.smpl_to_joints(smpl_poses, root_trans))
    return float(np.percentile(lowest, FLOOR_PERCENTILE))


def grounded(smpl_poses: np.ndarray, root_trans: np.ndarray) -> np.ndarray:
    """``root_trans`` (t, 3) float32 shifted in y so the floor (see :func:`floor_offset`) is at y = 0."""
    out = np.array(root_trans, dtype=np.float32)
    out[:, 1] -= floor_offset(smpl_poses, root_trans)
    return out


def crop_music(feats: audio.MusicFeatures, frames: int) -> audio.MusicFeatures:
    """The first ``frames`` frames of ``feats``."""
    kept = feats.beat_frames < frames
    return audio.MusicFeatures(
        features=feats.features[:frames], beat_frames=feats.beat_frames[kept],
        fps=feats.fps, tempo_bpm=feats.tempo_bpm, duration_s=min(feats.duration_s, frames / feats.fps),
        beat_times=feats.beat_times[kept],
    )


# ----------------------------------------------------------------------------- sequences
def make_sequence(name: str, poses: np.ndarray, trans: np.ndarray, music_path: Path, fps: int,
                  cache: Path | None = None) -> GroupSequence:
    """A GroupSequence from (n, t, 72) / (n, t, 3) motion at ``fps`` and its music file,
    both cropped to the shorter length (a warning when they differ by over a second)."""
    feats = cached_music_features(music_path, fps=fps, cache=cache)
    frames = min(poses.shape[1], feats.num_frames)
    if abs(poses.shape[1] - feats.num_frames) > fps:
        log.warning("%s: motion has %d frames but music %d; using the first %d", name, poses.shape[1],
                    feats.num_frames, frames)
    return GroupSequence(name=name, smpl_poses=poses[:, :frames], root_trans=trans[:, :frames],
                         music=crop_music(feats, frames), music_path=music_path, fps=fps)


def load_sequence(root: str | Path, name: str, fps: int = FPS, cache: Path | None = None) -> GroupSequence:
    """Load one sequence with its (cached) music features, both cropped to the shorter length.

    Motion stored at another frame rate (``meta["fps"]``) is resampled to ``fps``.
    """
    root = Path(root)
    poses, trans, meta = read_motion(root / "motions_smpl" / f"{name}.pkl")
    src_fps = float(meta.get("fps", fps))
    poses, trans = resample_motion(poses, trans, src_fps, fps)
    return make_sequence(name, poses, trans, find_music(root, name), fps, cache)


def collect_sequences(names: list[str], load_one: Callable[[str], GroupSequence], where: str,
                      min_frames: int = 1, skip_broken: bool = False, progress: bool = True) -> list[GroupSequence]:
    """Load ``names`` with ``load_one``, the rules every reader shares.

    Sequences shorter than ``min_frames`` are skipped and counted in the log. A broken
    one (TroupeError: bad shapes, NaN, missing music) stops the load with that error,
    which names the file, unless ``skip_broken``, which skips it with a warning.
    ``where`` names the split and dataset in messages.
    """
    out, short, broken = [], 0, 0
    for name in tqdm(names, desc=f"loading {where}", unit="seq", disable=not progress):
        try:
            seq = load_one(name)
        except TroupeError as exc:
            if not skip_broken:
                raise
            log.warning("skipping broken sequence: %s", exc)
            broken += 1
            continue
        if seq.num_frames < min_frames:
            short += 1
            continue
        out.append(seq)
    if short or broken:
        log.info("%s: kept %d sequences, skipped %d shorter than %d frames and %d broken",
                 where, len(out), short, min_frames, broken)
    if not out:
        raise TroupeError(f"no usable sequences in {where}")
    return out


def load_split(root: str | Path, split: str, fps: int = FPS, min_frames: int = 1, skip_broken: bool = False,
               progress: bool = True, cache: Path | None = None, workers: int | None = None) -> list[GroupSequence]:
    """Load every sequence of a split of an AIOZ-GDance-layout dataset.

    Music features are first computed for the whole split in ``workers`` processes
    (see :func:`precompute_music_features`); then see :func:`collect_sequences` for
    the skip rules (``min_frames``, ``skip_broken``).
    """
    root = Path(root)
    if not (root / "motions_smpl").is_dir():
        raise TroupeError(f"{root} has no motions_smpl folder; is it a dataset in the AIOZ-GDance layout?")
    names = read_split(root, split)
    music = [p for p in (find_audio(root / "music", n) for n in names) if p is not None]
    precompute_music_features(music, fps=fps, cache=cache, workers=workers, progress=progress)
    return collect_sequences(names, lambda n: load_sequence(root, n, fps=fps, cache=cache),
                             f"the {split} split of {root}", min_frames, skip_broken, progress)


# ----------------------------------------------------------------------------- statistics
def _statistics_key(sequences: list[GroupSequence], layout) -> str:
    """Hash of the layout and every sequence's name, frame rate and motion arrays."""
    h = hashlib.blake2b(digest_size=16)
    h.update(f"v{STATS_CACHE_VERSION} {layout!r} {layout.dim}".encode())
    for seq in sorted(sequences, key=lambda s: s.name):
        h.update(f"|{seq.name}|{seq.fps}|{seq.smpl_poses.shape}".encode())
        h.update(np.ascontiguousarray(seq.smpl_poses, dtype=np.float32).tobytes())
        h.update(np.ascontiguousarray(seq.root_trans, dtype=np.float32).tobytes())
    return h.hexdigest()


def dataset_statistics(sequences: list[GroupSequence], layout, cache: Path | None = None,
                       progress: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and standard deviation of ``layout``'s frame vectors over every
    frame of every dancer of ``sequences``: two float32 arrays (d,).

    Cached under ``$TROUPE_CACHE/stats`` by a hash of the layout and the sequences'
    names and motion, so a second call on the same data costs one pass of hashing.
    The std is the population one and not floored (``Normalizer`` floors it).
    """
    from troupe.motion import pack_numpy

    if not sequences:
        raise TroupeError("cannot compute statistics of zero sequences")
    entry = (cache or cache_dir()) / "stats" / f"{_statistics_key(sequences, layout)}.npz"
    if entry.is_file():
        try:
            with np.load(entry) as z:
                return z["mean"], z["std"]
        except (OSError, KeyError, ValueError):
            log.warning("ignoring unreadable cache entry %s", entry)
    count, mean, m2 = 0, np.zeros(layout.dim), np.zeros(layout.dim)
    for seq in tqdm(sequences, desc="statistics", unit="seq", disable=not progress):
        frames = pack_numpy(layout, seq.smpl_poses, seq.root_trans).reshape(-1, layout.dim).astype(np.float64)
        k, mu = frames.shape[0], frames.mean(0)
        # Chan et al.'s pairwise update: exact, and stable over millions of frames
        delta = mu - mean
        m2 += ((frames - mu) ** 2).sum(0) + delta**2 * count * k / (count + k)
        mean += delta * k / (count + k)
        count += k
    out_mean, out_std = mean.astype(np.float32), np.sqrt(m2 / count).astype(np.float32)
    entry.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(entry) as tmp:
        np.savez(tmp, mean=out_mean, std=out_std)
    return out_mean, out_std
