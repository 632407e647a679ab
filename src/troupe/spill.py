"""Arrays too large for memory: memory-mapped scratch files whose pages are handed back.

A dance of 10 000 dancers over a minute is several GB of poses and joints. Above
:data:`SPILL_DANCER_FRAMES` the generator keeps them in :func:`scratch` arrays instead: a
``numpy.memmap`` on a file that is unlinked as soon as it is mapped (the space is freed when the
last view goes away, and nothing is left behind after a crash). Pages written or read through
a mapping stay counted as the process's resident memory until :func:`release` flushes them
and tells the kernel they are not needed (``MADV_DONTNEED``); callers release after each
chunk, so memory stays bounded by the chunk, not the dance.
"""

from __future__ import annotations

import mmap
import os
import tempfile
import zipfile

import numpy as np

#: Dances with more dancer-frames than this are generated into scratch files (about 1 GB of
#: float32 poses + joints at this size).
SPILL_DANCER_FRAMES = 2_000_000


def scratch(shape: tuple[int, ...], dtype=np.float32, folder: str | None = None, major_axis: int = 0) -> np.memmap:
    """A zero-filled memory-mapped array on an unlinked file in ``folder`` (default: the temp folder,
    ``$TROUPE_TMP`` if set).

    ``major_axis`` is the axis laid out outermost in the file (a view with ``shape`` is returned
    either way). Choose the axis the array is read along: reading a file-backed mapping maps the
    pages *around* each page read too (the kernel's fault-around, 64 KB), so reading one frame of
    every dancer from a dancer-major (n, t, ...) file puts almost the whole file in the resident
    set, while from a frame-major file it reads one contiguous block.
    """
    if not 0 <= major_axis < len(shape):
        raise ValueError(f"major_axis {major_axis} out of range for shape {shape}")
    folder = folder or os.environ.get("TROUPE_TMP") or tempfile.gettempdir()
    fd, name = tempfile.mkstemp(prefix="troupe-scratch-", suffix=".bin", dir=folder)
    try:
        size = int(np.prod(shape)) * np.dtype(dtype).itemsize
        os.ftruncate(fd, max(size, 1))
        stored = (shape[major_axis],) + tuple(shape[:major_axis]) + tuple(shape[major_axis + 1:])
        with open(fd, "r+b", closefd=False) as fh:
            arr = np.memmap(fh, dtype=dtype, mode="r+", shape=stored)
    finally:
        os.close(fd)
        os.unlink(name)
    return np.moveaxis(arr, 0, major_axis) if major_axis else arr


def allocate(shape: tuple[int, ...], spill: bool, dtype=np.float32, major_axis: int = 0) -> np.ndarray:
    """Zeros of ``shape``: in memory, or a :func:`scratch` array (laid out ``major_axis`` first) when ``spill``."""
    return scratch(shape, dtype, major_axis=major_axis) if spill else np.zeros(shape, dtype)


def release(*arrays: np.ndarray) -> None:
    """Flush memory-mapped ``arrays`` and drop their pages from this process's resident set (no-op for
    ordinary arrays)."""
    for arr in arrays:
        mm = getattr(arr, "_mmap", None)
        base = arr
        while mm is None and getattr(base, "base", None) is not None:  # a view of a memmap
            base = base.base
            mm = getattr(base, "_mmap", None) if not isinstance(base, mmap.mmap) else base
        if mm is None:
            continue
        mm.flush()
        if hasattr(mm, "madvise") and hasattr(mmap, "MADV_DONTNEED"):
            mm.madvise(mmap.MADV_DONTNEED)


def is_spilled(arr: np.ndarray) -> bool:
    """Whether ``arr`` lives in a memory-mapped file."""
    base = arr
    while base is not None:
        if isinstance(base, (np.memmap, mmap.mmap)):
            return True
        base = getattr(base, "base", None)
    return False


def write_npz(fh, arrays: dict[str, np.ndarray], rows_per_write: int = 256) -> None:
    """Write ``arrays`` to the open binary file ``fh`` as an uncompressed .npz (what ``np.savez``
    writes), streaming large arrays ``rows_per_write`` leading rows at a time and releasing their
    pages, so a scratch array is never read into memory whole."""
    with zipfile.ZipFile(fh, "w", compression=zipfile.ZIP_STORED, allowZip64=True) as zf:
        for name, value in arrays.items():
            arr = np.asanyarray(value)
            with zf.open(f"{name}.npy", "w", force_zip64=True) as out:
                header = {"descr": np.lib.format.dtype_to_descr(arr.dtype), "fortran_order": False,
                          "shape": arr.shape}
                np.lib.format.write_array_header_2_0(out, header)
                if arr.ndim == 0:
                    out.write(arr.tobytes())
                    continue
                for start in range(0, arr.shape[0], rows_per_write):
                    out.write(np.ascontiguousarray(arr[start:start + rows_per_write]).tobytes())
                    release(arr)
