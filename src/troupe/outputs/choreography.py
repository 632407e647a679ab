"""The output of troupe: a group dance, and its ``.npz`` file format (a contract).

File fields::

    smpl_poses     float32 (n, t, 72)     axis-angle, as in AIOZ-GDance
    root_trans     float32 (n, t, 3)      pelvis world position, metres, y up
    joints         float32 (n, t, 24, 3)  world joint positions, metres
    fps            int64 ()               frames per second
    music          str ()                 music file name ("" if none)
    music_sha256   str ()                 its content hash ("" if none)
    seed           int64 ()               -1 if not generated from a seed
    checkpoint     str ()                 the checkpoint used ("" if none)
    troupe_version str ()                 version of troupe that wrote the file
    precision      str ()                 the model arithmetic of the generation (fp32, bf16; "" if unknown)

Files are written atomically and read with ``allow_pickle=False``.
"""

from __future__ import annotations

import hashlib
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from troupe import __version__, skeleton
from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.spill import write_npz

ARRAY_FIELDS: tuple[str, ...] = ("smpl_poses", "root_trans", "joints")
META_FIELDS: tuple[str, ...] = ("music", "music_sha256", "seed", "checkpoint", "troupe_version", "precision",
                               "engine", "database")


def file_sha256(path: str | Path) -> str:
    """Hex sha256 of a file's bytes."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


@dataclass
class Choreography:
    """A dance of ``n`` dancers over ``t`` frames (shapes in the module docstring)."""

    smpl_poses: np.ndarray
    root_trans: np.ndarray
    joints: np.ndarray
    fps: int
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        n, t = self.smpl_poses.shape[:2] if self.smpl_poses.ndim == 3 else (0, 0)
        expected = {"smpl_poses": (n, t, 72), "root_trans": (n, t, 3), "joints": (n, t, skeleton.NUM_JOINTS, 3)}
        for name, shape in expected.items():
            value = np.asarray(getattr(self, name), dtype=np.float32)
            if value.shape != shape or n < 1 or t < 1:
                raise TroupeError(f"choreography field {name} must have shape (dancers, frames, ...) = {shape}, "
                                  f"got {value.shape}")
            setattr(self, name, value)
        if not int(self.fps) > 0:
            raise TroupeError(f"fps must be positive, got {self.fps}")
        self.fps = int(self.fps)

    @classmethod
    def from_smpl(cls, smpl_poses: np.ndarray, root_trans: np.ndarray, fps: int, **meta) -> "Choreography":
        """Build from SMPL parameters; joint positions come from the skeleton module's FK."""
        return cls(smpl_poses, root_trans, skeleton.smpl_to_joints(smpl_poses, root_trans), fps, dict(meta))

    @property
    def num_dancers(self) -> int:
        return int(self.smpl_poses.shape[0])

    @property
    def num_frames(self) -> int:
        return int(self.smpl_poses.shape[1])

    @property
    def duration_s(self) -> float:
        return self.num_frames / self.fps

    def save(self, path: str | Path, overwrite: bool = True) -> Path:
        """Write the ``.npz`` file atomically; returns its path."""
        meta = {"music": "", "music_sha256": "", "seed": -1, "checkpoint": "", "troupe_version": __version__,
                "precision": "", "engine": "", "database": ""}
        meta.update({k: v for k, v in self.meta.items() if k in META_FIELDS})
        out = Path(path)
        with atomic_path(out, overwrite=overwrite) as tmp:
            with open(tmp, "wb") as fh:  # streamed, so a dance in scratch files is never read in whole
                write_npz(fh, {"smpl_poses": self.smpl_poses, "root_trans": self.root_trans, "joints": self.joints,
                               "fps": np.int64(self.fps), "music": np.str_(meta["music"]),
                               "music_sha256": np.str_(meta["music_sha256"]), "seed": np.int64(meta["seed"]),
                               "checkpoint": np.str_(meta["checkpoint"]),
                               "troupe_version": np.str_(meta["troupe_version"]),
                               "precision": np.str_(meta["precision"]), "engine": np.str_(meta["engine"]),
                               "database": np.str_(meta["database"])})
        return out

    @classmethod
    def load(cls, path: str | Path) -> "Choreography":
        """Read a ``.npz`` written by :meth:`save` (TroupeError if it is not one)."""
        path = Path(path)
        if not path.is_file():
            raise TroupeError(f"{path} not found")
        try:
            with np.load(path, allow_pickle=False) as z:
                missing = [k for k in ARRAY_FIELDS + ("fps",) if k not in z.files]
                if missing:
                    raise TroupeError(f"{path} is not a troupe choreography (missing {', '.join(missing)})")
                arrays = {k: z[k] for k in ARRAY_FIELDS}
                meta = {k: z[k].item() for k in META_FIELDS if k in z.files and z[k].size == 1}
                fps = z["fps"]
        except (OSError, ValueError, zipfile.BadZipFile, EOFError, MemoryError) as exc:
            raise TroupeError(f"{path} is not a readable .npz file ({type(exc).__name__})") from None
        if fps.size != 1 or fps.dtype.kind not in "iuf" or not np.isfinite(fps).all() or not 1 <= fps.item() <= 1000:
            raise TroupeError(f"{path}: fps must be one number between 1 and 1000")
        fps = int(fps.item())
        for k, v in arrays.items():
            if v.dtype.kind not in "iuf":
                raise TroupeError(f"{path}: {k} must hold numbers, not {v.dtype}")
        for k, v in arrays.items():
            if not np.isfinite(v).all():
                raise TroupeError(f"{path}: {k} contains NaN or inf")
        return cls(arrays["smpl_poses"], arrays["root_trans"], arrays["joints"], fps, meta)
