"""Checkpoint files: the shipped model's path, slim export for generation, weight averaging, and loading.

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


def average_checkpoints(srcs: list[str | Path], dst: str | Path, weights: list[float] | None = None,
                        half: bool = True, overwrite: bool = False) -> Path:
    """Write the weighted mean of checkpoints' weights as a slim checkpoint (a "model soup").

    For runs of one lineage, e.g. a model and its fine-tuning: all must share the model config
    and the data normalisers (``*_norm`` buffers), which are checked, since a mean across
    normalisations means nothing. ``weights`` (default equal) are normalised to sum to 1.
    Floating-point tensors are averaged in fp32, then stored in fp16 if ``half``; everything else
    must be equal. Metadata (config, start mixture) comes from the first; its ``averaged_from``
    records each source's file name, weight and step.
    """
    if len(srcs) < 2:
        raise TroupeError("average_checkpoints needs at least two checkpoints")
    weights = [1.0] * len(srcs) if weights is None else [float(w) for w in weights]
    if len(weights) != len(srcs) or min(weights) < 0 or sum(weights) <= 0:
        raise TroupeError(f"need one weight >= 0 per checkpoint, not all 0 (got {weights} for {len(srcs)})")
    weights = [w / sum(weights) for w in weights]
    loaded = [load_checkpoint(src) for src in srcs]  # the same checks as for generation; (model, cfg, raw dict)
    ckpts = [ckpt for _, _, ckpt in loaded]
    first = ckpts[0]

    def kept(key: str, value: torch.Tensor) -> bool:  # copied from the first, and must be equal in all
        return "_norm." in key or not value.is_floating_point()

    for src, (_, cfg, ckpt) in zip(srcs[1:], loaded[1:]):
        if cfg.model != loaded[0][1].model:
            raise TroupeError(f"{src}: another model config than {srcs[0]}'s; only one architecture averages")
        if set(ckpt["state_dict"]) != set(first["state_dict"]):
            raise TroupeError(f"{src}: other weights than {srcs[0]}'s")
        for k, v in first["state_dict"].items():  # shapes match: each loaded into the same config
            other = ckpt["state_dict"][k]
            if kept(k, v) and not torch.equal(other.to(v.dtype), v):
                raise TroupeError(f"{src}: {k} differs from {srcs[0]}'s (another dataset's normalisation?)")
    state = {}
    for k, v in first["state_dict"].items():
        if kept(k, v):
            state[k] = v
            continue
        mean = sum(w * c["state_dict"][k].float() for w, c in zip(weights, ckpts))
        state[k] = mean.half() if half else mean
    info = dict(first["troupe"])
    info["averaged_from"] = [{"file": Path(s).name, "weight": round(w, 6), "global_step": int(c.get("global_step", 0))}
                             for s, w, c in zip(srcs, weights, ckpts)]
    slim = {"state_dict": state, "troupe": info, "global_step": int(first.get("global_step", 0))}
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
