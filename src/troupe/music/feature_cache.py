"""The music feature cache: features of an audio file computed once, kept under its content hash.

Entries live in ``$TROUPE_CACHE`` (else ``~/.cache/troupe``) under ``features/``, keyed by the
file's content hash, the frame rate and :data:`FEATURE_CACHE_VERSION`;
:func:`precompute_music_features` fills them in parallel processes. Every dataset reader and
``troupe evaluate`` / ``troupe render`` read music through :func:`cached_music_features`.
"""

from __future__ import annotations

import concurrent.futures
import hashlib
import logging
import multiprocessing
import os
from pathlib import Path
from typing import Iterable

import numpy as np
from tqdm import tqdm

from troupe.constants import FPS
from troupe.errors import TroupeError
from troupe.fileio import atomic_path, cache_dir
from troupe.music import audio

log = logging.getLogger(__name__)

#: Bump when the feature extraction changes, so stale cache entries are not reused.
FEATURE_CACHE_VERSION = 2


_DIGESTS: dict[tuple[str, int, int], str] = {}


def file_digest(path: Path) -> str:
    """Content hash of a file, remembered per (path, size, mtime) so a file shared by many
    sequences (AIST++ music) is read once per process."""
    st = path.stat()
    key = (str(path.resolve()), st.st_size, st.st_mtime_ns)
    if key not in _DIGESTS:
        _DIGESTS[key] = hashlib.sha256(path.read_bytes()).hexdigest()[:24]
    return _DIGESTS[key]


def feature_cache_entry(path: str | Path, fps: int = FPS, cache: Path | None = None) -> Path:
    """Cache file of ``path``'s features: keyed by content hash, fps and FEATURE_CACHE_VERSION."""
    folder = (cache or cache_dir()) / "features"
    return folder / f"{file_digest(Path(path))}_fps{fps}_v{FEATURE_CACHE_VERSION}.npz"


def cached_music_features(path: str | Path, fps: int = FPS, cache: Path | None = None) -> audio.MusicFeatures:
    """Music features of ``path``, computed once and cached under the file's content hash."""
    path = Path(path)
    if not path.is_file():
        raise TroupeError(f"music file {path} does not exist")
    entry = feature_cache_entry(path, fps, cache)
    if entry.is_file():
        try:
            with np.load(entry) as z:
                return audio.MusicFeatures(
                    features=z["features"], beat_frames=z["beat_frames"], fps=int(z["fps"]),
                    tempo_bpm=float(z["tempo_bpm"]), duration_s=float(z["duration_s"]),
                    beat_times=z["beat_times"],
                )
        except (OSError, KeyError, ValueError):
            log.warning("ignoring unreadable cache entry %s", entry)
    feats = audio.music_features(path, fps=fps)
    entry.parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(entry) as tmp:
        np.savez(tmp, features=feats.features, beat_frames=feats.beat_frames, fps=feats.fps,
                 tempo_bpm=feats.tempo_bpm, duration_s=feats.duration_s, beat_times=feats.beat_times)
    return feats


def default_workers() -> int:
    """Feature worker processes by default: min(4, CPU count)."""
    return max(1, min(4, os.cpu_count() or 1))


def _fill_cache(path: Path, fps: int, cache: Path) -> bool:
    """Worker: compute and cache one file's features; False if the file is broken."""
    try:
        cached_music_features(path, fps=fps, cache=cache)
    except TroupeError:
        return False
    return True


def precompute_music_features(paths: Iterable[str | Path], fps: int = FPS, cache: Path | None = None,
                              workers: int | None = None, progress: bool = True) -> int:
    """Fill the feature cache for ``paths`` in parallel processes; returns how many were computed.

    Files already cached (same content, fps and FEATURE_CACHE_VERSION) cost only a hash;
    files with the same content are computed once. Broken or missing files are skipped
    here and reported by the reader that loads them.
    """
    cache = Path(cache or cache_dir())
    todo: dict[Path, Path] = {}
    for path in dict.fromkeys(Path(p) for p in paths):
        try:
            entry = feature_cache_entry(path, fps, cache)
        except OSError:
            continue
        if not entry.is_file():
            todo.setdefault(entry, path)
    if not todo:
        return 0
    files = list(todo.values())
    workers = default_workers() if workers is None else max(1, int(workers))
    bar = tqdm(total=len(files), desc="music features", unit="file", disable=not progress)
    # The first file is done here: it compiles librosa's numba kernels, which forked
    # workers then inherit instead of each compiling them again (seconds per process).
    _fill_cache(files[0], fps, cache)
    bar.update()
    rest = files[1:]
    if workers == 1 or len(rest) < 2:
        for path in rest:
            _fill_cache(path, fps, cache)
            bar.update()
    else:
        methods = multiprocessing.get_all_start_methods()
        context = multiprocessing.get_context("fork" if "fork" in methods else None)
        with concurrent.futures.ProcessPoolExecutor(min(workers, len(rest)), mp_context=context) as pool:
            for _ in concurrent.futures.as_completed([pool.submit(_fill_cache, p, fps, cache) for p in rest]):
                bar.update()
    bar.close()
    return len(files)
