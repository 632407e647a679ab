"""``troupe bench``: how fast generation runs on this machine, against the machine's own limit.

Measures the fp32 (and, where the CPU has it, bf16) matmul peak, both as the best single product
(a shared machine's fastest burst) and sustained over two seconds of back-to-back products (what a
run of seconds gets; it was half the best for bf16 here), then times generation with a
checkpoint (or a preset with random weights) for a few dancer counts in each precision. Each
row gives dancer-frames per second end to end, the share of the time spent in the model's
forward passes, and the GFLOP/s reached there against both peaks of the precision it ran in,
from the FLOP account of :func:`flop_account`: the per-window work (music embedding, prior,
the decoder's music keys/values: :func:`flops_per_window`) once per window of music, and the
decoder and global motion predictor per decoded dancer-frame (:func:`flops_per_dancer_frame`).
``benchmarks/generate.py`` uses the same functions for its larger sweep.
"""

from __future__ import annotations

import json
import os
import platform
import resource
import time

import numpy as np
import torch

from troupe import __version__
from troupe.config import ModelConfig
from troupe.model.layers import BEAT_PHASE_DIM


def matmul_peak_gflops(size: int = 2048, reps: int = 8, dtype: torch.dtype = torch.float32) -> float:
    """Best-of matmul throughput (GFLOP/s) of size x size matrices in ``dtype``, over ``size`` and
    twice ``size`` after three untimed products (oneDNN picks its bf16 kernels, AMX where the CPU
    has it, on the first calls; timing them would understate the peak). On a shared machine this
    catches the fastest bursts; :func:`matmul_sustained_gflops` is what a run of seconds gets."""
    best = 0.0
    for n in (size, 2 * size):
        a, b = torch.randn(n, n, dtype=dtype), torch.randn(n, n, dtype=dtype)
        for _ in range(3):
            a @ b
        for _ in range(reps):
            t0 = time.perf_counter()
            a @ b
            best = max(best, 2 * n ** 3 / (time.perf_counter() - t0) / 1e9)
    return best


def matmul_sustained_gflops(size: int = 2048, seconds: float = 2.0, dtype: torch.dtype = torch.float32) -> float:
    """Matmul throughput (GFLOP/s) of back-to-back size x size products in ``dtype`` over at least
    ``seconds`` (after three untimed ones): the rate a workload lasting seconds can expect here."""
    a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
    for _ in range(3):
        a @ b
    done, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds or done < 3:
        a @ b
        done += 1
    return 2 * size ** 3 * done / (time.perf_counter() - t0) / 1e9


def flops_per_dancer_frame(c: ModelConfig) -> float:
    """FLOPs (2 x multiply-adds) per generated dancer-frame of the decoder and global motion predictor.

    The prior and the decoder's music keys/values run once per window of music and are not
    counted: they do not grow with the number of dancers.
    """
    w, t, k = c.width, c.window, c.neighbours
    block = 4 * w * w + 2 * w * w + 2 * w * c.ff + 2 * t * w + 2 * t * w  # self, cross q/out, ff, attention
    curve = c.phase_channels * (2 if c.quadrature else 1)  # decoder input width
    decoder = c.blocks * (block + curve * w) + curve * w + w * c.motion_dim
    mem = t + k
    gblock = 4 * w * w + 2 * w * w + 2 * w * w * mem / t + 2 * w * c.ff + 2 * t * w + 2 * mem * w
    local_in = (c.motion_dim - 3 - 4) * w
    global_motion = c.global_blocks * gblock + local_in + 2 * c.phase_channels * w * 2 + 3 * w
    return 2.0 * (decoder + global_motion)


def flops_per_window(c: ModelConfig) -> float:
    """FLOPs of the work done once per window of music, whatever the number of dancers.

    The music embedding, the conditional prior (Transformer encoder blocks, the two kernel-31
    temporal convolutions, the phase heads) and every decoder block's music keys/values, over
    ``c.window`` frames. The Siren phase predictor is counted per channel; small terms
    (norms, activations, the rFFT) are left out.
    """
    w, t, d = c.width, c.window, c.phase_channels
    per_frame = (c.music_dim + (BEAT_PHASE_DIM if c.beat_phase else 0)) * w  # embedding
    per_frame += c.blocks * (4 * w * w + 2 * t * w + 2 * w * c.ff)  # prior encoder blocks
    per_frame += c.conv_kernel * (w * w + w * d)  # the two temporal convolutions
    per_frame += c.blocks * 2 * w * w  # the decoder's music keys and values
    siren = sum(a * b for a, b in zip((t,) + tuple(c.siren_hidden), tuple(c.siren_hidden) + (4,)))
    return 2.0 * (t * per_frame + d * (siren + 2 * t))


def flop_account(c: ModelConfig, dancers: int, frames: int) -> dict:
    """FLOPs of one generation of ``dancers`` over ``frames``: per window of music, and per dancer-frame."""
    from troupe.generate.windows import window_starts

    windows = len(window_starts(max(frames, c.window), c.window))
    per_window, per_df = flops_per_window(c), flops_per_dancer_frame(c)
    # every window decodes its whole length for every dancer (the hop is half a window)
    decoded = dancers * windows * c.window
    return {"windows": windows, "flops_per_window": per_window, "flops_per_dancer_frame": per_df,
            "decoded_dancer_frames": decoded, "music_flops": windows * per_window,
            "dancer_flops": decoded * per_df, "total_flops": windows * per_window + decoded * per_df}


def measure_peaks(bf16: bool) -> dict[str, dict[str, float]]:
    """This machine's matmul peaks, GFLOP/s: {"best": {"fp32": .., "bf16": ..}, "sustained": {...}}
    (bf16 only when ``bf16``); see :func:`matmul_peak_gflops` and :func:`matmul_sustained_gflops`."""
    dtypes = {"fp32": torch.float32, **({"bf16": torch.bfloat16} if bf16 else {})}
    return {"best": {k: round(matmul_peak_gflops(dtype=d), 1) for k, d in dtypes.items()},
            "sustained": {k: round(matmul_sustained_gflops(dtype=d), 1) for k, d in dtypes.items()}}


def timing_row(account: dict, dancer_frames: int, wall_s: float, model_s: float, peak_gflops: float,
               sustained_gflops: float | None = None) -> dict:
    """One benchmark row: end-to-end rate, the model's share of the wall time and its GFLOP/s against
    ``peak_gflops`` (and ``sustained_gflops``), from a :func:`flop_account`."""
    model_gflops = account["total_flops"] / model_s / 1e9
    row = {"wall_s": round(wall_s, 3), "dancer_frames_per_s": round(dancer_frames / wall_s, 1),
           "model_s": round(model_s, 3), "model_share_of_wall": round(model_s / wall_s, 3),
           "model_gflops": round(model_gflops, 1), "fraction_of_peak": round(model_gflops / peak_gflops, 3)}
    if sustained_gflops:
        row["fraction_of_sustained_peak"] = round(model_gflops / sustained_gflops, 3)
    return {**row, "flops": account}


def machine_info() -> dict:
    """What a benchmark ran on: cores, torch threads, platform, torch version, and whether the CPU
    runs bf16 natively (:func:`troupe.generate.precision.bf16_supported`; without it a bf16 row is oneDNN's
    slow emulation)."""
    from troupe.generate.precision import bf16_supported

    return {"cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "platform": platform.platform(), "torch": torch.__version__, "bf16_native": bf16_supported()}


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write a benchmark result as indented JSON, atomically, creating the folder."""
    write_text(path, json.dumps(data, indent=2, default=float) + "\n")


def write_text(path: str | os.PathLike, text: str) -> None:
    """Write a text file (e.g. a benchmark's markdown table) atomically, creating the folder."""
    from pathlib import Path

    from troupe.fileio import atomic_path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(text)


def run(checkpoint: str | None = None, dancers: tuple[int, ...] = (1, 10, 100), seconds: float = 10.0,
        precisions: tuple[str, ...] = ("fp32", "bf16"), model=None) -> dict:
    """Time generation for each precision and dancer count on ``seconds`` of synthetic music features.

    ``model``: a PDVAE to time instead of a checkpoint (e.g. the paper preset with random weights).
    Each row gives the end-to-end rate, the model's share of the time (its forward passes) and
    the GFLOP/s reached there, against the measured matmul peak of the precision it ran in.
    """
    from troupe.generate.generator import DanceGenerator
    from troupe.generate.precision import bf16_supported, resolve_precision
    from troupe.music.audio import MusicFeatures

    gen = DanceGenerator(model) if model is not None else DanceGenerator.from_checkpoint(checkpoint)
    cfg = gen.cfg
    frames = int(round(seconds * cfg.fps))
    feats = MusicFeatures(np.random.default_rng(0).standard_normal((frames, cfg.music_dim)).astype(np.float32),
                          np.arange(0, frames, 15), cfg.fps, 120.0, seconds)
    measured = measure_peaks(bf16_supported())
    peaks, sustained = measured["best"], measured["sustained"]
    rows = []
    auto, why = gen.auto_precision()
    for precision in dict.fromkeys(auto if p == "auto" else resolve_precision(p) for p in precisions):
        if precision not in peaks:  # bf16 asked for on a CPU without it: emulated, not worth timing
            continue
        gen.generate(feats, dancers=1, seed=0, precision=precision)  # warm-up
        for n in dancers:
            t0 = time.perf_counter()
            gen.generate(feats, dancers=n, seed=0, formation_name="grid", precision=precision)
            wall = time.perf_counter() - t0
            rows.append({"precision": precision, "dancers": n, "seconds": seconds,
                         **timing_row(flop_account(cfg, n, frames), n * frames, wall, gen.last_timing["model_s"],
                                      peaks[precision], sustained[precision])})
    return {"benchmark": "troupe bench", "troupe_version": __version__, "checkpoint": gen.checkpoint_name or "random",
            "machine": machine_info(), "auto_precision": {"choice": auto, "reason": why}, "matmul_peak_gflops": peaks, "matmul_sustained_gflops": sustained,
            "flops_per_dancer_frame": flops_per_dancer_frame(cfg), "flops_per_window": flops_per_window(cfg),
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1), "results": rows}
