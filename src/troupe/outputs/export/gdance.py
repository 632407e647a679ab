"""AIOZ-GDance motion pickle export: the layout :func:`troupe.data.gdance.read_motion` reads.

The pickle is a dict ``{"smpl_poses": float32 (n, t, 72) axis-angle, "root_trans":
float32 (n, t, 3) metres, "meta": dict}``; ``meta`` holds plain values only (``fps``,
``orig_start``, ``orig_end`` as in the dataset's files, plus the choreography's
music name and hash, seed, checkpoint and troupe version), so troupe's restricted
unpickler (:mod:`troupe.data.safe_pickle`) and the AIOZ tools load it.
"""

from __future__ import annotations

import os
import pickle
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs.choreography import Choreography

_PROTOCOL = 4  # what the dataset's own files use; readable from Python 3.4 on


def gdance_dict(chor: Choreography) -> dict:
    """The pickled dict of ``chor``."""
    meta = {k: v.item() if isinstance(v, np.generic) else v for k, v in chor.meta.items()
            if isinstance(v, (str, int, float, np.generic))}
    meta.setdefault("troupe_version", __version__)
    meta.update(fps=chor.fps, orig_start=0, orig_end=chor.num_frames)
    return {"smpl_poses": np.ascontiguousarray(chor.smpl_poses, dtype=np.float32),
            "root_trans": np.ascontiguousarray(chor.root_trans, dtype=np.float32), "meta": meta}


def write_gdance(chor: Choreography, out: str | os.PathLike, *, overwrite: bool = False) -> Path:
    """Write ``chor`` as an AIOZ-GDance motion pickle ``out`` (conventionally ``<seq>.pkl``), atomically."""
    path = check_output_path(out, overwrite, suffixes=(".pkl",))
    with atomic_path(path, overwrite) as tmp:
        with open(tmp, "wb") as fh:
            pickle.dump(gdance_dict(chor), fh, protocol=_PROTOCOL)
    return path
