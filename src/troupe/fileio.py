"""Crash-safe file writing: write to a temporary name beside the target, then rename.

A kill at any moment leaves either the old file or the complete new one, never a
half-written file at the output path.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import tempfile
from pathlib import Path
from typing import Iterator

from troupe.errors import TroupeError


def check_output_path(path: str | os.PathLike, overwrite: bool = True) -> Path:
    """Return ``path`` as a Path after checking it can be written.

    Raises TroupeError if the parent folder does not exist, or if the file exists
    and ``overwrite`` is False.
    """
    out = Path(path)
    if out.exists() and not overwrite:
        raise TroupeError(f"{out} already exists; pass --overwrite to replace it")
    if out.is_dir():
        raise TroupeError(f"{out} is a folder; give a file name")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise TroupeError(f"folder {parent} does not exist; create it first")
    return out


@contextlib.contextmanager
def atomic_path(path: str | os.PathLike, overwrite: bool = True) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; on success rename it onto ``path``.

    The temporary file keeps the target's suffix (so tools that look at the
    extension, such as ffmpeg or numpy.savez, behave). On any exception the
    temporary file is removed and the target is left untouched.
    """
    out = check_output_path(path, overwrite)
    fd, tmp_name = tempfile.mkstemp(prefix=f".{out.name}.", suffix=f".tmp{out.suffix}", dir=out.parent)
    os.close(fd)
    tmp = Path(tmp_name)
    umask = os.umask(0)
    os.umask(umask)
    try:
        yield tmp
        if tmp.exists():
            os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; give the file the usual mode
        os.replace(tmp, out)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


def check_output_folder(path: str | os.PathLike, overwrite: bool = False) -> Path:
    """Return ``path`` as a Path after checking a folder can be written there.

    Raises TroupeError if it exists and is not a folder, if it is a non-empty folder and
    ``overwrite`` is False, or if its parent does not exist.
    """
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise TroupeError(f"{out} exists and is not a folder")
    if out.is_dir() and any(out.iterdir()) and not overwrite:
        raise TroupeError(f"{out} already exists and is not empty; pass --overwrite to replace it")
    if not out.parent.is_dir():
        raise TroupeError(f"folder {out.parent} does not exist; create it first")
    return out


@contextlib.contextmanager
def atomic_folder(path: str | os.PathLike, overwrite: bool = False) -> Iterator[Path]:
    """Yield a temporary folder beside ``path``; on success it replaces ``path``.

    On any exception the temporary folder is removed and ``path`` is left as it was.
    """
    out = check_output_folder(path, overwrite)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o777 & ~umask)  # mkdtemp makes 0700; give the folder the usual mode
    try:
        yield tmp
        if out.exists():
            shutil.rmtree(out)
        tmp.rename(out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def cache_dir() -> Path:
    """troupe's cache folder: ``$TROUPE_CACHE``, else ``~/.cache/troupe`` (music features, data statistics,
    the precision timing)."""
    return Path(os.environ.get("TROUPE_CACHE", Path.home() / ".cache" / "troupe"))
