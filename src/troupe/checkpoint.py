"""Checkpoint files: the shipped model's path, slim export for generation, and loading.

Apart from :mod:`troupe.train` so that generation reads a checkpoint without importing
Lightning (about 3 s of a ``troupe generate`` run here).
"""

from __future__ import annotations

import os
import warnings
from pathlib import Path

import torch

from troupe import __version__
from troupe.config import TrainConfig
from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.model.pdvae import PDVAE


def _first_and_more(names: list[str]) -> str:
    """``"a"``, or ``"a and 3 more"``: the first of a list of names for an error message."""
    return names[0] + (f" and {len(names) - 1} more" if len(names) > 1 else "")


#: The model that ships with troupe (see checkpoints/README.md); $TROUPE_CHECKPOINT overrides it.
SHIPPED_NAME = "troupe-synth-tiny.ckpt"


def shipped_checkpoint() -> Path:
    """Path of the default checkpoint: $TROUPE_CHECKPOINT, else checkpoints/ of the source tree."""
    env = os.environ.get("TROUPE_CHECKPOINT")
    path = Path(env) if env else Path(__file__).resolve().parents[2] / "checkpoints" / SHIPPED_NAME
    if not path.is_file():
        raise TroupeError(f"no shipped model at {path}; pass --checkpoint CKPT (train one with troupe train)")
    return path


def export_checkpoint(src: str | Path, dst: str | Path, half: bool = True, start_mixture: dict | None = None,
                      overwrite: bool = False) -> Path:
    """Write a slim checkpoint for generation: weights (fp16 if ``half``), config, mixture, version.

    Drops optimizer and loop state; :func:`load_checkpoint` reads it like any checkpoint.
    """
    ckpt = torch.load(src, map_location="cpu", weights_only=True)
    if "troupe" not in ckpt:
        raise TroupeError(f"{src} is not a troupe checkpoint")
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in ckpt["state_dict"].items()}
    info = dict(ckpt["troupe"])
    if start_mixture is not None:
        info["start_mixture"] = start_mixture
    slim = {"state_dict": state, "troupe": info, "global_step": ckpt.get("global_step", 0)}
    with atomic_path(dst, overwrite=overwrite) as tmp:
        torch.save(slim, tmp)
    return Path(dst)


def load_checkpoint(path: str | Path, map_location: str = "cpu") -> tuple[PDVAE, TrainConfig, dict]:
    """Rebuild the exact model of a checkpoint -> (model in eval mode, its config, the raw checkpoint dict).

    Loads with ``weights_only=True`` (no code from the file runs). Raises TroupeError for
    files that are not troupe checkpoints or were written by an incompatible troupe.
    """
    path = Path(path)
    if not path.is_file():
        raise TroupeError(f"checkpoint {path} not found")
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. torch's note on a foreign file's pickle protocol
            ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # torch raises many types for foreign or corrupt files
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        raise TroupeError(f"{path} is not a readable troupe checkpoint ({first[:160]})") from None
    if not isinstance(ckpt, dict) or "troupe" not in ckpt or "state_dict" not in ckpt:
        raise TroupeError(f"{path} is not a troupe checkpoint (no troupe metadata)")
    info = ckpt["troupe"]
    if not isinstance(info, dict) or not isinstance(info.get("config"), dict) or not isinstance(ckpt["state_dict"],
                                                                                               dict):
        raise TroupeError(f"{path} is not a troupe checkpoint (damaged metadata)")
    major = str(info.get("version", "0")).split(".")[0]
    if major != __version__.split(".")[0]:
        raise TroupeError(f"{path} was written by troupe {info.get('version')}, which this troupe "
                          f"{__version__} cannot read; use a matching troupe version")
    cfg = TrainConfig.from_dict(info["config"])
    model = PDVAE(cfg.model)
    state = {k[len("model."):]: v for k, v in ckpt["state_dict"].items() if isinstance(k, str) and k.startswith("model.")}
    bad = [k for k, v in state.items() if not isinstance(v, torch.Tensor) or not torch.isfinite(v.float()).all()]
    if bad:
        raise TroupeError(f"{path}: damaged weights (NaN, inf or not tensors in {_first_and_more(bad)})")
    try:
        model.load_state_dict(state)
    except RuntimeError as exc:
        raise TroupeError(f"{path}: weights do not match its own config ({str(exc).splitlines()[0]})") from None
    return model.eval(), cfg, ckpt
