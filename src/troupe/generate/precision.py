"""The model's arithmetic for generation: ``--precision auto|fp32|bf16``."""

from __future__ import annotations

from troupe.errors import TroupeError

#: Choices of ``--precision``.
PRECISIONS = ("auto", "fp32", "bf16")


def _cpu_flags() -> set[str]:
    """The CPU feature flags of ``/proc/cpuinfo`` (Linux); empty where it cannot be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("flags"):
                    return set(line.split(":", 1)[1].split())
    except OSError:
        pass
    return set()


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 matrix products natively: AVX512-BF16 or AMX.

    oneDNN also "supports" bf16 on plain AVX512 by converting to fp32 and back, which runs
    matmuls 3-4x slower than fp32 (measured: 34 against 122 GFLOP/s), so that does not count.
    Asks torch's CPU feature probe; without it (another torch), the flags of ``/proc/cpuinfo``.
    """
    import torch  # here, not at the top: `troupe --help` reads PRECISIONS without torch

    probes = [getattr(torch.cpu, name, None) for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")]
    if all(callable(p) for p in probes):
        return any(bool(p()) for p in probes)
    return bool(_cpu_flags() & {"avx512_bf16", "amx_bf16"})


def resolve_precision(precision: str) -> str:
    """"fp32" or "bf16" for a ``--precision`` choice; "auto" is bf16 where :func:`bf16_supported`."""
    if precision not in PRECISIONS:
        raise TroupeError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "auto":
        return "bf16" if bf16_supported() else "fp32"
    return precision
