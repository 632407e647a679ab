"""The model's arithmetic for generation: ``--precision auto|fp32|bf16``."""

from __future__ import annotations

import torch

from troupe.errors import TroupeError

#: Choices of ``--precision``.
PRECISIONS = ("auto", "fp32", "bf16")


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 matrix products natively (AVX512-BF16 or AMX, via oneDNN)."""
    try:
        return bool(torch.ops.mkldnn._is_mkldnn_bf16_supported())
    except (AttributeError, RuntimeError):
        return False


def resolve_precision(precision: str) -> str:
    """"fp32" or "bf16" for a ``--precision`` choice; "auto" is bf16 where :func:`bf16_supported`."""
    if precision not in PRECISIONS:
        raise TroupeError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if bf16_supported() else "fp32"
    return precision
