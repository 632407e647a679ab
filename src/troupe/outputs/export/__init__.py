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
