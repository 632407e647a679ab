"""Reading a dataset in the AIOZ-GDance layout (the real one or ``troupe data synth``'s).

Layout::

    DATASET/motions_smpl/<seq>.pkl   smpl_poses (n, t, 72) axis-angle, or (n, t, 69) plus
                                     smpl_orients (n, t, 3); root_trans (n, t, 3) m; meta
    DATASET/music/<seq>.wav          (or .mp3 / .ogg / .flac)
    DATASET/{train,val,test}_split_sequence_names.txt

Music features are computed once per audio file and cached by content hash (see
:func:`cached_music_features`), so a second run or a second split costs nothing.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from troupe import audio, skeleton
from troupe.constants import FPS
from troupe.data import safe_pickle
from troupe.errors import TroupeError
from troupe.fileio import atomic_path

log = logging.getLogger(__name__)

MUSIC_SUFFIXES: tuple[str, ...] = (".wav", ".mp3", ".ogg", ".flac")
#: Bump when the feature extraction changes, so stale cache entries are not reused.
FEATURE_CACHE_VERSION = 1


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


def read_split(root: str | Path, split: str) -> list[str]:
    """Sequence names listed in ``root``'s split file for ``split`` (train / val / test)."""
    path = Path(root) / f"{split}_split_sequence_names.txt"
    if not path.is_file():
        raise TroupeError(f"{path} not found; is {root} a dataset in the AIOZ-GDance layout?")
    names = [line.strip() for line in path.read_text().splitlines() if line.strip()]
    return [n[:-4] if n.endswith(".pkl") else n for n in names]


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


def find_music(root: str | Path, name: str) -> Path:
    """The audio file of sequence ``name`` in ``root/music``."""
    for suffix in MUSIC_SUFFIXES:
        path = Path(root) / "music" / f"{name}{suffix}"
        if path.is_file():
            return path
    raise TroupeError(f"no music for {name} in {Path(root) / 'music'} (looked for {', '.join(MUSIC_SUFFIXES)})")


def cache_dir() -> Path:
    """Folder of the feature cache: $TROUPE_CACHE, else ~/.cache/troupe."""
    return Path(os.environ.get("TROUPE_CACHE", Path.home() / ".cache" / "troupe"))


def cached_music_features(path: str | Path, fps: int = FPS, cache: Path | None = None) -> audio.MusicFeatures:
    """Music features of ``path``, computed once and cached under the file's content hash."""
    path = Path(path)
    digest = hashlib.sha256(path.read_bytes()).hexdigest()[:24]
    folder = (cache or cache_dir()) / "features"
    entry = folder / f"{digest}_fps{fps}_v{FEATURE_CACHE_VERSION}.npz"
    if entry.is_file():
        try:
            with np.load(entry) as z:
                return audio.MusicFeatures(
                    features=z["features"], beat_frames=z["beat_frames"], fps=int(z["fps"]),
                    tempo_bpm=float(z["tempo_bpm"]), duration_s=float(z["duration_s"]),
                )
        except (OSError, KeyError, ValueError):
            log.warning("ignoring unreadable cache entry %s", entry)
    feats = audio.music_features(path, fps=fps)
    folder.mkdir(parents=True, exist_ok=True)
    with atomic_path(entry) as tmp:
        np.savez(tmp, features=feats.features, beat_frames=feats.beat_frames, fps=feats.fps,
                 tempo_bpm=feats.tempo_bpm, duration_s=feats.duration_s)
    return feats


def _crop_music(feats: audio.MusicFeatures, frames: int) -> audio.MusicFeatures:
    return audio.MusicFeatures(
        features=feats.features[:frames], beat_frames=feats.beat_frames[feats.beat_frames < frames],
        fps=feats.fps, tempo_bpm=feats.tempo_bpm, duration_s=min(feats.duration_s, frames / feats.fps),
    )


def load_sequence(root: str | Path, name: str, fps: int = FPS, cache: Path | None = None) -> GroupSequence:
    """Load one sequence with its (cached) music features, both cropped to the shorter length."""
    root = Path(root)
    poses, trans, meta = read_motion(root / "motions_smpl" / f"{name}.pkl")
    src_fps = int(meta.get("fps", fps))
    if src_fps != fps:
        raise TroupeError(f"{name}: motion is at {src_fps} fps but {fps} fps was asked for")
    music_path = find_music(root, name)
    feats = cached_music_features(music_path, fps=fps, cache=cache)
    frames = min(poses.shape[1], feats.num_frames)
    if abs(poses.shape[1] - feats.num_frames) > fps:
        log.warning("%s: motion has %d frames but music %d; using the first %d", name, poses.shape[1],
                    feats.num_frames, frames)
    return GroupSequence(name=name, smpl_poses=poses[:, :frames], root_trans=trans[:, :frames],
                         music=_crop_music(feats, frames), music_path=music_path, fps=fps)


def load_split(root: str | Path, split: str, fps: int = FPS, min_frames: int = 1, skip_broken: bool = False,
               progress: bool = True, cache: Path | None = None) -> list[GroupSequence]:
    """Load every sequence of a split.

    Sequences shorter than ``min_frames`` are skipped and counted in the log. A broken
    file (bad shapes, NaN, missing music) raises TroupeError naming it, unless
    ``skip_broken`` is True, which skips it with a warning.
    """
    root = Path(root)
    if not (root / "motions_smpl").is_dir():
        raise TroupeError(f"{root} has no motions_smpl folder; is it a dataset in the AIOZ-GDance layout?")
    names = read_split(root, split)
    out, short, broken = [], 0, 0
    for name in tqdm(names, desc=f"loading {split}", unit="seq", disable=not progress):
        try:
            seq = load_sequence(root, name, fps=fps, cache=cache)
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
        log.info("%s split: kept %d sequences, skipped %d shorter than %d frames and %d broken",
                 split, len(out), short, min_frames, broken)
    if not out:
        raise TroupeError(f"no usable sequences in the {split} split of {root}")
    return out
