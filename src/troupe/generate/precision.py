"""The model's arithmetic for generation: ``--precision auto|fp32|bf16``.

``auto`` takes bf16 only where it is faster on this host:

* no native bf16 (neither AVX512-BF16 nor AMX): fp32. oneDNN "supports" bf16 on plain AVX512 by
  converting to fp32 and back, 3-4x slower than fp32;
* AMX: bf16 (its tiles run bf16 matmuls several times faster than fp32);
* AVX512-BF16 without AMX: a one-time timing decides. The faster instructions do not always
  pay for autocast's casts and the model's fp32 edges: on a 2-core AMD EPYC (AVX512-BF16, no
  AMX) generation ran 7379 / 6570 dancer-frames/s in fp32 / bf16. The timing decodes one window
  of :data:`TIMED_DANCERS` dancers in each precision, on one thread, in CPU time
  (:meth:`DanceGenerator.time_precisions <troupe.generate.generator.DanceGenerator.time_precisions>`,
  1-3 s for the shipped model) and is kept in ``$TROUPE_CACHE/precision.json`` (:func:`troupe.fileio.cache_dir`), keyed
  by the CPU model, the torch version and the model's size, so it runs once per environment.

This module reads the cache without torch, so that ``--help`` can say what was measured.
"""

from __future__ import annotations

import datetime
import json
import logging
from pathlib import Path
from typing import Callable

from troupe.errors import TroupeError

log = logging.getLogger(__name__)

#: Choices of ``--precision``.
PRECISIONS = ("auto", "fp32", "bf16")
#: bf16 is chosen from a timing only when it takes at most this fraction of fp32's time (the rest is the
#: noise of a shared machine: a tie goes to fp32, which is also the more exact).
BF16_MARGIN = 0.9
#: Dancers decoded in the one-time timing (one decode batch, :data:`troupe.constants.DECODE_BATCH`).
TIMED_DANCERS = 32
#: File of the timings under the cache folder.
CACHE_NAME = "precision.json"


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


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``, else :func:`platform.processor`), for the cache key."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine() or "unknown CPU"


def torch_version() -> str:
    """The installed torch's version, read from its package metadata (no torch import)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("torch")
    except PackageNotFoundError:
        return "unknown"


def bf16_units() -> tuple[bool, bool]:
    """``(avx512_bf16, amx)``: whether this CPU has AVX512-BF16 and AMX (bf16 tiles).

    Asks torch's CPU feature probe; without it (another torch), the flags of ``/proc/cpuinfo``.
    """
    import torch  # here, not at the top: `troupe --help` reads PRECISIONS without torch

    probes = [getattr(torch.cpu, name, None) for name in ("_is_avx512_bf16_supported", "_is_amx_tile_supported")]
    if all(callable(p) for p in probes):
        return bool(probes[0]()), bool(probes[1]())
    flags = _cpu_flags()
    return "avx512_bf16" in flags, bool(flags & {"amx_bf16", "amx_tile"})


def bf16_supported() -> bool:
    """Whether this CPU runs bfloat16 matrix products natively: AVX512-BF16 or AMX (not oneDNN's
    emulation on plain AVX512, which runs matmuls 3-4x slower than fp32: 34 against 122 GFLOP/s)."""
    return any(bf16_units())


def choose(avx512_bf16: bool, amx: bool, timing: dict | None) -> tuple[str, str]:
    """The precision ``auto`` takes, and why, from the CPU's bf16 units and a timing.

    Args:
        avx512_bf16, amx: what :func:`bf16_units` found.
        timing: ``{"fp32_s": .., "bf16_s": ..}``, seconds of the same decoding in each precision (``"ratio"``,
            bf16 / fp32, where given, decides instead), or None (not measured: fp32 where it would be needed).
    Returns:
        ``(precision, reason)``: "fp32" or "bf16", and a few words for the log.
    """
    if amx:
        return "bf16", "this CPU has AMX"
    if not avx512_bf16:
        return "fp32", "this CPU has no native bf16 (AVX512-BF16 or AMX)"
    if not timing:
        return "fp32", "AVX512-BF16 without AMX, not timed"
    ratio = timing.get("ratio") or timing["bf16_s"] / timing["fp32_s"]
    word = "faster" if ratio <= BF16_MARGIN else "not faster"
    return ("bf16" if ratio <= BF16_MARGIN else "fp32"), (
        f"bf16 took {ratio:.2f}x fp32's time here ({timing['bf16_s']:.3f} / {timing['fp32_s']:.3f} CPU s a window "
        f"of {timing.get('dancers', TIMED_DANCERS)} dancers): {word} (bf16 needs at most {BF16_MARGIN:g}x)")


def cache_file() -> Path:
    """Where the timings are kept: ``precision.json`` in :func:`troupe.fileio.cache_dir`."""
    from troupe.fileio import cache_dir

    return cache_dir() / CACHE_NAME


def timing_key(model_key: str) -> str:
    """The cache key of a timing: this CPU's model, the torch version and ``model_key`` (the model's size)."""
    return f"{cpu_model()} | torch {torch_version()} | {model_key}"


def read_timings() -> dict[str, dict]:
    """Every cached timing, by :func:`timing_key`; empty when there is none or it cannot be read."""
    try:
        data = json.loads(cache_file().read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _store(key: str, timing: dict) -> None:
    from troupe.fileio import atomic_path

    data = read_timings()
    data[key] = timing
    path = cache_file()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            tmp.write_text(json.dumps(data, indent=2) + "\n")
    except (OSError, TroupeError) as exc:  # a read-only cache: measured again next time
        log.debug("could not keep the precision timing in %s: %s", path, exc)


def auto_precision(measure: Callable[[], dict] | None = None, model_key: str = "") -> tuple[str, str]:
    """What ``--precision auto`` takes here, and why: :func:`choose` on this CPU's bf16 units and, on
    AVX512-BF16 without AMX, the cached timing of ``model_key`` or, the first time, ``measure()``
    (-> ``{"fp32_s", "bf16_s", "ratio"}``), which is then cached. Without ``measure`` and no cached
    timing there, fp32."""
    avx512_bf16, amx = bf16_units()
    timing = None
    if avx512_bf16 and not amx:
        key = timing_key(model_key)
        timing = read_timings().get(key)
        if timing is None and measure is not None:
            log.info("timing the model in fp32 and bf16, once on this CPU (for --precision auto; kept in %s)",
                     cache_file())
            timing = {**measure(), "when": datetime.datetime.now().isoformat(timespec="seconds")}
            timing["choice"] = choose(avx512_bf16, amx, timing)[0]
            _store(key, timing)
    return choose(avx512_bf16, amx, timing)


def resolve_precision(precision: str, measure: Callable[[], dict] | None = None, model_key: str = "") -> str:
    """"fp32" or "bf16" for a ``--precision`` choice; "auto" is :func:`auto_precision`'s."""
    if precision not in PRECISIONS:
        raise TroupeError(f"--precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision != "auto":
        return precision
    choice, reason = auto_precision(measure, model_key)
    log.debug("--precision auto: %s (%s)", choice, reason)
    return choice


def precision_help() -> str:
    """``--precision``'s help: what ``auto`` does and, where this CPU has been timed, what was measured."""
    text = ("the model's arithmetic: fp32, bf16, or auto (default): bf16 where the CPU has AMX; with AVX512-BF16 "
            f"but no AMX, bf16 only if a one-time timing of the model's decoding (a window of {TIMED_DANCERS} dancers "
            f"in each, CPU time) finds it taking at most {BF16_MARGIN:g}x fp32's time (kept in {cache_file()}); else fp32")
    prefix = timing_key("")
    here = [(k, t) for k, t in read_timings().items() if k.startswith(prefix) and isinstance(t, dict)]
    if here:
        try:
            shown = "; ".join(f"{k[len(prefix):]}: fp32 {t['fp32_s']:.3f} s, bf16 {t['bf16_s']:.3f} s a window -> "
                              f"{t.get('choice', '?')}" for k, t in here)
            text += f". Measured on this machine ({cpu_model()}, torch {torch_version()}): {shown}"
        except (KeyError, TypeError, ValueError):
            pass
    return text
