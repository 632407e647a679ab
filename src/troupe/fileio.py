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


#: The longest file name (bytes) written: the file system's usual 255 less room for the temporary
#: name :func:`atomic_path` writes first (``.NAME.XXXXXXXX.tmpSUFFIX``).
MAX_NAME_BYTES = 200


def _kind(path: Path) -> str:
    """"folder", "file" or "missing" for ``path``; TroupeError (one line) when it cannot be looked at
    (a name too long, a folder without search permission)."""
    try:
        return "folder" if path.is_dir() else "file" if path.exists() else "missing"
    except OSError as exc:
        raise TroupeError(f"cannot use {path}: {(exc.strerror or str(exc)).lower()}") from None


def _short_name(path: str | os.PathLike) -> Path:
    """``path`` as a Path; TroupeError if its name is over MAX_NAME_BYTES."""
    out = Path(path)
    if len(os.fsencode(out.name)) > MAX_NAME_BYTES:
        raise TroupeError(f"the file name {out.name[:40]}... is too long ({len(os.fsencode(out.name))} bytes, "
                          f"at most {MAX_NAME_BYTES}); give a shorter one")
    return out


def check_can_create(path: str | os.PathLike, parents: bool = False) -> Path:
    """Return ``path`` as a Path after checking that it can be created: its folder exists (or, with
    ``parents``, the nearest existing folder above it, from which the missing ones will be made), is
    a folder and not a file, and takes a new file (tried, since permission bits do not tell for
    /proc, /sys, read-only mounts or root); its name is not too long. TroupeError (one line) if not.

    The one check of where an output goes: :func:`check_output_path`, :func:`check_output_folder`
    and every command's output options (``troupe demo --out-dir``, ``troupe train --out``) use it.
    """
    out = _short_name(path)
    parent = out.parent  # Path("x.npz").parent is Path(".")
    existing = parent
    while _kind(existing) == "missing" and existing != existing.parent:
        existing = existing.parent
    if _kind(existing) == "file":
        raise TroupeError(f"{existing} is a file, not a folder; {out} cannot be written inside it")
    if existing != parent and not parents:
        raise TroupeError(f"folder {parent} does not exist; create it first")
    try:
        fd, probe = tempfile.mkstemp(prefix=".troupe-write-test-", dir=existing)
    except OSError as exc:
        raise TroupeError(f"cannot write in folder {existing} ({(exc.strerror or str(exc)).lower()}); "
                          f"choose another place for {out.name}") from None
    os.close(fd)
    os.unlink(probe)
    return out


def check_output_path(path: str | os.PathLike, overwrite: bool = True,
                      suffixes: tuple[str, ...] | None = None) -> Path:
    """Return ``path`` as a Path after checking it can be written.

    Raises TroupeError (one line) if its suffix is not one of ``suffixes`` (lower case, e.g.
    ``(".mp4",)``; None: any), if it is a folder, if the file exists and ``overwrite`` is False, or
    if its folder cannot take it (:func:`check_can_create`).
    """
    out = _short_name(path)
    if suffixes is not None and out.suffix.lower() not in suffixes:
        choice = suffixes[0] if len(suffixes) == 1 else f"one of {', '.join(suffixes)}"
        raise TroupeError(f"cannot write {out}: {'no suffix' if not out.suffix else f'unknown suffix {out.suffix}'}; "
                          f"give a name ending in {choice}")
    kind = _kind(out)
    if kind == "folder":
        raise TroupeError(f"{out} is a folder; give a file name")
    if kind == "file" and not overwrite:
        raise TroupeError(f"{out} already exists; pass --overwrite to replace it")
    return check_can_create(out)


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
    ``overwrite`` is False, or if its parent cannot take it (:func:`check_can_create`).
    """
    out = _short_name(path)
    kind = _kind(out)
    if kind == "file":
        raise TroupeError(f"{out} is a file, not a folder; give a folder name")
    if kind == "folder" and any(out.iterdir()) and not overwrite:
        raise TroupeError(f"{out} already exists and is not empty; pass --overwrite to replace it")
    return check_can_create(out)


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
