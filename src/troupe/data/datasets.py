"""Any dataset folder troupe reads: its layout detected, its split loaded as GroupSequences.

AIOZ-GDance (:mod:`troupe.data.gdance`), AIST++ and AIST-M (:mod:`troupe.data.aistpp`) each have
their reader; this module picks one, so that neither reader needs to know the other.
"""

from __future__ import annotations

from pathlib import Path

from troupe.constants import FPS
from troupe.data import aistpp, gdance
from troupe.data.gdance import GroupSequence
from troupe.errors import TroupeError

#: Layouts :func:`load_dataset_split` reads.
DATASET_KINDS: tuple[str, ...] = ("auto", "gdance", "aistpp", "aistm")


def detect_layout(root: str | Path, split: str | None = None) -> str:
    """The layout of dataset folder ``root``: "gdance", "aistm" or "aistpp".

    ``motions_smpl/`` means AIOZ-GDance; ``motions/`` means AIST++, or AIST-M when a
    pair list ``aistm_<split>_pairs.txt`` (any split when ``split`` is None) is there.
    """
    root = Path(root)
    if (root / "motions_smpl").is_dir():
        return "gdance"
    if (root / "motions").is_dir():
        pairs = [root / f"aistm_{split}_pairs.txt"] if split else list(root.glob("aistm_*_pairs.txt"))
        return "aistm" if any(p.is_file() for p in pairs) else "aistpp"
    raise TroupeError(f"{root} is not a dataset folder: expected motions_smpl/ (AIOZ-GDance) or motions/ "
                      "(AIST++ / AIST-M)")


def load_dataset_split(root: str | Path, split: str, kind: str = "auto", fps: int = FPS, min_frames: int = 1,
                       skip_broken: bool = False, progress: bool = True, cache: Path | None = None,
                       workers: int | None = None) -> list[GroupSequence]:
    """Load ``split`` of the dataset at ``root`` in any supported layout as GroupSequences.

    ``kind`` is "gdance", "aistpp", "aistm" or "auto" (see :func:`detect_layout`). The
    other arguments mean what they mean in :func:`troupe.data.gdance.load_split`; every reader returns
    motion at ``fps`` with music features, so training treats all datasets alike.
    """
    if kind not in DATASET_KINDS:
        raise TroupeError(f"unknown dataset kind {kind!r}; choose from {', '.join(DATASET_KINDS)}")
    if kind == "auto":
        kind = detect_layout(root, split)
    common = dict(fps=fps, min_frames=min_frames, skip_broken=skip_broken, progress=progress, cache=cache,
                  workers=workers)
    if kind == "gdance":
        return gdance.load_split(root, split, **common)
    if kind == "aistpp":
        return aistpp.load_aistpp_split(root, split, **common)
    return aistpp.load_aistm_split(root, split, **common)
