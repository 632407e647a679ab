"""Checkpoint files: the shipped model's path, slim export for generation, weight averaging, and loading.

Apart from :mod:`troupe.train.trainer` so that generation reads a checkpoint without importing
Lightning (about 3 s of a ``troupe generate`` run here).
"""

from __future__ import annotations

import os
import re
import warnings
import zipfile
from pathlib import Path

import torch

from troupe import __version__
from troupe.config import RemovedOption, TrainConfig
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
    path = Path(env) if env else Path(__file__).resolve().parents[3] / "checkpoints" / SHIPPED_NAME
    if not path.is_file():
        raise TroupeError(f"no shipped model at {path}; pass --checkpoint CKPT (train one with troupe train)")
    return path


def export_checkpoint(src: str | Path, dst: str | Path, half: bool = True, start_mixture: dict | None = None,
                      overwrite: bool = False, turn_plan: dict | None = None) -> Path:
    """Write a slim checkpoint for generation: weights (fp16 if ``half``), config, start mixture, turn plan,
    version. ``start_mixture`` / ``turn_plan`` replace the source's (:func:`troupe.start_positions.fit_start_mixture`,
    :func:`troupe.model.turn_plan.fit_turn_plan`), e.g. to give a model trained before turn plans existed one.

    Drops optimizer and loop state; :func:`load_checkpoint` reads it like any checkpoint.
    """
    ckpt = read_checkpoint(src)
    state = {k: (v.half() if half and v.is_floating_point() else v) for k, v in ckpt["state_dict"].items()}
    info = dict(ckpt["troupe"])
    if start_mixture is not None:
        info["start_mixture"] = start_mixture
    if turn_plan is not None:
        info["turn_plan"] = turn_plan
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


def _size(n: int) -> str:
    """A file size for a message: ``"812 bytes"``, ``"1,989,477 bytes"``."""
    return f"{n:,} bytes"


#: The first bytes of PyTorch's legacy (pre-1.6, non-zip) format: pickle protocol 2, then its magic number.
_LEGACY_TORCH = b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19"


def _check_whole(path: Path) -> None:
    """Refuse an empty, truncated or damaged file before torch reads it (torch checks no checksums).

    A zip archive (what ``torch.save`` writes) must have its directory at the end and every
    member must match its CRC-32, which catches flipped bytes inside the weights too; one pass
    over the file, about a second per GB.
    """
    size = path.stat().st_size
    where = f"checkpoint {path} ({_size(size)})"
    again = "copy or download it again"
    if size == 0:
        raise TroupeError(f"{where} is empty; {again}")
    with open(path, "rb") as f:
        if f.read(4) != b"PK\x03\x04":
            return  # not a zip: torch's legacy format, or no PyTorch file at all (see _unloadable)
    if not zipfile.is_zipfile(path):  # the directory at a zip's end is missing
        raise TroupeError(f"{where} is truncated: its end is missing (an interrupted download or copy?); {again}")
    try:
        with zipfile.ZipFile(path) as zf:
            names = zf.namelist()
            bad = zf.testzip()
    except (zipfile.BadZipFile, OSError, EOFError, ValueError, NotImplementedError, RuntimeError):
        bad = "?"
    if bad is not None:
        raise TroupeError(f"{where} is damaged: its data fail their checksums; {again}")
    if not any(n.endswith("/data.pkl") for n in names):
        raise TroupeError(f"{path} is a zip archive, not a troupe checkpoint")


def _unloadable(path: Path, exc: Exception) -> TroupeError:
    """Why ``torch.load`` refused a file that :func:`_check_whole` passed, in the user's words."""
    with open(path, "rb") as f:
        head = f.read(len(_LEGACY_TORCH))
    if head.startswith(b"PK\x03\x04"):  # whole and a PyTorch file: the weights-only reader refused its objects
        found = re.search(r"GLOBAL ([\w.]+)", str(exc))
        what = f" ({found.group(1)})" if found else ""
        return TroupeError(f"{path} is not a troupe checkpoint: a PyTorch file holding Python objects{what}, "
                           "which troupe never loads (its own checkpoints hold only tensors and plain data)")
    size = _size(path.stat().st_size)
    if head.startswith(_LEGACY_TORCH):
        return TroupeError(f"checkpoint {path} ({size}) is damaged or not a troupe checkpoint: an old-format "
                           "PyTorch file that does not read")
    return TroupeError(f"{path} is not a troupe checkpoint: not a PyTorch file at all ({size})")


def read_checkpoint(path: str | Path, map_location: str = "cpu", mmap: bool = False) -> dict:
    """A troupe checkpoint's raw dict, from a file checked to be one that this troupe can read.

    Loads with ``weights_only=True`` (no code from the file runs). Every failure is a one-line
    TroupeError in the user's words: a missing, empty, truncated or damaged file; a file that is
    no troupe checkpoint (random bytes, a plain torch file, another model's Lightning checkpoint);
    a checkpoint of another major troupe version.
    """
    path = Path(path)
    if path.is_dir():
        raise TroupeError(f"checkpoint {path} is a folder; give a .ckpt file")
    if not path.is_file():
        raise TroupeError(f"checkpoint {path} not found")
    _check_whole(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # e.g. torch's note on a foreign file's pickle protocol
            ckpt = torch.load(path, map_location=map_location, weights_only=True, mmap=mmap or None)
    except Exception as exc:  # torch raises many types for foreign or corrupt files
        raise _unloadable(path, exc) from None
    if not isinstance(ckpt, dict):
        raise TroupeError(f"{path} is not a troupe checkpoint: a PyTorch file holding a {type(ckpt).__name__}, "
                          "not a checkpoint")
    if "troupe" not in ckpt:
        if "pytorch-lightning_version" in ckpt:
            what = "a Lightning checkpoint of another model"
        elif "state_dict" in ckpt:
            what = "a PyTorch checkpoint"
        else:
            keys = [str(k) for k in ckpt][:3]
            what = f"a plain PyTorch file (keys: {', '.join(keys)})" if keys else "an empty PyTorch dict"
        raise TroupeError(f"{path} is not a troupe checkpoint: {what}, without troupe's metadata")
    info = ckpt["troupe"]
    if not isinstance(info, dict) or not isinstance(info.get("config"), dict) or not isinstance(
            ckpt.get("state_dict"), dict):
        raise TroupeError(f"{path} is a damaged troupe checkpoint (its metadata or weights are missing)")
    written = info.get("version")
    if not isinstance(written, str) or not written:
        raise TroupeError(f"{path} is a damaged troupe checkpoint (it records no troupe version)")
    if written.split(".")[0] != __version__.split(".")[0]:
        raise TroupeError(f"{path} was written by troupe {written}, which this troupe {__version__} cannot read "
                          f"(checkpoints carry over within one major version); use troupe {written} or retrain")
    return ckpt


def load_checkpoint(path: str | Path, map_location: str = "cpu") -> tuple[PDVAE, TrainConfig, dict]:
    """Rebuild the exact model of a checkpoint -> (model in eval mode, its config, the raw checkpoint dict).

    Reads it with :func:`read_checkpoint` (so no code from the file runs, and every unusable file
    is a one-line TroupeError), then checks its config and weights.
    """
    path = Path(path)
    ckpt = read_checkpoint(path, map_location)
    info = ckpt["troupe"]
    written = str(info.get("version"))
    newer = f"was written by troupe {written}; this troupe {__version__}" if written != __version__ else ""
    try:
        cfg = TrainConfig.from_dict(info["config"])
    except RemovedOption as exc:  # a model of an experiment that did not ship: not damaged, not buildable
        raise TroupeError(f"{path} was trained with {exc}") from None
    except TroupeError as exc:
        if newer:
            raise TroupeError(f"{path} {newer} does not know its model's settings ({exc}); use troupe "
                              f"{written}") from None
        raise TroupeError(f"{path} is a damaged troupe checkpoint ({exc})") from None
    model = PDVAE(cfg.model)
    state = {k[len("model."):]: v for k, v in ckpt["state_dict"].items() if isinstance(k, str) and k.startswith("model.")}
    bad = [k for k, v in state.items() if not isinstance(v, torch.Tensor) or not torch.isfinite(v.float()).all()]
    if bad:
        raise TroupeError(f"{path}: damaged weights (NaN, inf or not tensors in {_first_and_more(bad)})")
    ours = model.state_dict()
    misfit = sorted(set(ours) ^ set(state)) or [k for k, v in state.items() if v.shape != ours[k].shape]
    if misfit:
        what = f"{_first_and_more(misfit)} missing, extra or of another shape"
        if newer:
            raise TroupeError(f"{path} {newer} builds another model from its config ({what}); use troupe "
                              f"{written}")
        raise TroupeError(f"{path}: weights do not match its own config ({what})")
    model.load_state_dict(state)
    return model.eval(), cfg, ckpt
