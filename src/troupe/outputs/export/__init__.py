"""Exports of a :class:`~troupe.outputs.choreography.Choreography` that other tools open.

* ``bvh``: Biovision hierarchy on the SMPL skeleton, one file per dancer or one per
  group (:mod:`troupe.outputs.export.bvh`);
* ``gltf``: one binary glTF 2.0 (.glb) scene with a skinned, coloured skeleton per
  dancer and one animation (:mod:`troupe.outputs.export.gltf`);
* ``gdance``: the AIOZ-GDance motion pickle (:mod:`troupe.outputs.export.gdance`).

Every file is written atomically (:func:`troupe.fileio.atomic_path`); existing files
are replaced only with ``overwrite=True``; mistakes raise TroupeError.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from troupe.errors import TroupeError

if TYPE_CHECKING:  # keeps `troupe --help` from importing torch
    from troupe.outputs.choreography import Choreography

FORMATS: tuple[str, ...] = ("bvh", "gltf", "gdance")
#: The suffix of each format's file (bvh without ``one_file``: also a folder, or a pattern with ``{i}``).
SUFFIXES: dict[str, str] = {"bvh": ".bvh", "gltf": ".glb", "gdance": ".pkl"}


def check_export_path(fmt: str, out: str | os.PathLike, *, one_file: bool = False, overwrite: bool = False) -> None:
    """Refuse (TroupeError, one line), before the dance is read, an ``out`` that :func:`export` cannot
    write in format ``fmt``: a suffix that is not the format's (:data:`SUFFIXES`), a folder that is a
    file or cannot be written (:func:`troupe.fileio.check_output_path`). BVH's per-dancer files are
    checked again by the writer once the number of dancers is known."""
    from troupe.fileio import check_can_create, check_output_path

    if fmt not in FORMATS:
        raise TroupeError(f"unknown export format {fmt!r}; choose one of: {', '.join(FORMATS)}")
    text = os.fspath(out)
    path = Path(text)
    if fmt == "bvh" and not one_file and "{" not in text and (path.is_dir() or not path.suffix):
        check_can_create(path / "dancer_00.bvh" if path.exists() else path)  # a folder, made if missing
    else:  # one file, NAME.bvh (NAME_00.bvh, ...) or a pattern: the name's own suffix and folder
        check_output_path(path, overwrite=overwrite or fmt == "bvh" and not one_file, suffixes=(SUFFIXES[fmt],))


def export(chor: "Choreography", fmt: str, out: str | os.PathLike, *, overwrite: bool = False,
           one_file: bool = False, units: str = "cm") -> list[Path]:
    """Write ``chor`` in format ``fmt`` (one of :data:`FORMATS`) to ``out``; returns the files written.

    ``one_file`` and ``units`` apply to BVH only (see :func:`troupe.outputs.export.bvh.write_bvh`).
    """
    if fmt == "bvh":
        from troupe.outputs.export.bvh import write_bvh

        return write_bvh(chor, out, one_file=one_file, units=units, overwrite=overwrite)
    if one_file or units != "cm":
        raise TroupeError("--one-file and --units apply only to --format bvh")
    if fmt == "gltf":
        from troupe.outputs.export.gltf import write_glb

        return [write_glb(chor, out, overwrite=overwrite)]
    if fmt == "gdance":
        from troupe.outputs.export.gdance import write_gdance

        return [write_gdance(chor, out, overwrite=overwrite)]
    raise TroupeError(f"unknown export format {fmt!r}; choose one of: {', '.join(FORMATS)}")
