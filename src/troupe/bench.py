"""``troupe bench``: how fast generation runs on this machine, against the machine's own limit.

Measures the fp32 (and, where supported, bf16) matmul peak, then times generation with a
checkpoint for a few dancer counts, and reports dancer-frames per second and the fraction of
the matmul peak reached, from an analytic FLOP count (:func:`flops_per_dancer_frame`).
``benchmarks/generate.py`` uses the same functions for its larger sweep.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import time

import numpy as np
import torch

from troupe import __version__
from troupe.config import ModelConfig


def matmul_peak_gflops(size: int = 2048, reps: int = 5, dtype: torch.dtype = torch.float32) -> float:
    """Best-of matmul throughput (GFLOP/s) of two size x size matrices in ``dtype``."""
    a, b = torch.randn(size, size, dtype=dtype), torch.randn(size, size, dtype=dtype)
    a @ b
    best = 0.0
    for _ in range(reps):
        t0 = time.perf_counter()
        a @ b
        best = max(best, 2 * size ** 3 / (time.perf_counter() - t0) / 1e9)
    return best


def flops_per_dancer_frame(c: ModelConfig) -> float:
    """FLOPs (2 x multiply-adds) per generated dancer-frame of the decoder and global motion predictor.

    The prior and the decoder's music keys/values run once per window of music and are not
    counted: they do not grow with the number of dancers.
    """
    w, t, k = c.width, c.window, c.neighbours
    block = 4 * w * w + 2 * w * w + 2 * w * c.ff + 2 * t * w + 2 * t * w  # self, cross q/out, ff, attention
    decoder = c.blocks * (block + c.phase_channels * w) + c.phase_channels * w + w * c.motion_dim
    mem = t + k
    gblock = 4 * w * w + 2 * w * w + 2 * w * w * mem / t + 2 * w * c.ff + 2 * t * w + 2 * mem * w
    local_in = (c.motion_dim - 3 - 4) * w
    global_motion = c.global_blocks * gblock + local_in + 2 * c.phase_channels * w * 2 + 3 * w
    return 2.0 * (decoder + global_motion)


def machine_info() -> dict:
    """What a benchmark ran on: cores, torch threads, platform, torch version."""
    return {"cpu_count": os.cpu_count(), "torch_threads": torch.get_num_threads(),
            "platform": platform.platform(), "torch": torch.__version__}


def write_json(path: str | os.PathLike, data: dict) -> None:
    """Write a benchmark result as indented JSON, atomically, creating the folder."""
    from pathlib import Path

    from troupe.fileio import atomic_path

    Path(path).parent.mkdir(parents=True, exist_ok=True)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(data, indent=2, default=float) + "\n")


def run(checkpoint: str | None = None, dancers: tuple[int, ...] = (1, 10, 100), seconds: float = 10.0) -> dict:
    """Time generation for each dancer count on ``seconds`` of synthetic music features."""
    from troupe.audio import MusicFeatures
    from troupe.generate import DanceGenerator

    gen = DanceGenerator.from_checkpoint(checkpoint)
    cfg = gen.cfg
    frames = int(round(seconds * cfg.fps))
    feats = MusicFeatures(np.random.default_rng(0).standard_normal((frames, cfg.music_dim)).astype(np.float32),
                          np.arange(0, frames, 15), cfg.fps, 120.0, seconds)
    peak = matmul_peak_gflops()
    fpdf = flops_per_dancer_frame(cfg)
    gen.generate(feats, dancers=1, seed=0)  # warm-up
    rows = []
    for n in dancers:
        t0 = time.perf_counter()
        gen.generate(feats, dancers=n, seed=0, formation_name="grid")
        wall = time.perf_counter() - t0
        rate = n * frames / wall
        rows.append({"dancers": n, "seconds": seconds, "wall_s": round(wall, 3),
                     "dancer_frames_per_s": round(rate, 1), "gflops": round(rate * fpdf / 1e9, 2),
                     "fraction_of_fp32_peak": round(rate * fpdf / 1e9 / peak, 4)})
    return {"benchmark": "troupe bench", "troupe_version": __version__, "checkpoint": gen.checkpoint_name,
            "machine": machine_info(),
            "matmul_peak_fp32_gflops": round(peak, 1), "flops_per_dancer_frame": fpdf,
            "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1), "results": rows}


def cmd_bench(args: argparse.Namespace) -> None:
    from troupe.fileio import check_output_path

    if args.out:
        check_output_path(args.out, overwrite=args.overwrite)
    result = run(args.checkpoint, tuple(args.dancers), args.seconds)
    print(f"fp32 matmul peak {result['matmul_peak_fp32_gflops']} GFLOP/s")
    for r in result["results"]:
        print(f"{r['dancers']:>6} dancers x {r['seconds']:g} s: {r['wall_s']:.2f} s, "
              f"{r['dancer_frames_per_s']:.0f} dancer-frames/s, {r['gflops']:.1f} GFLOP/s "
              f"({100 * r['fraction_of_fp32_peak']:.1f} % of peak)")
    if args.out:
        write_json(args.out, result)
        print(f"wrote {args.out}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe bench``."""
    from troupe.cli import positive_int, seconds

    p = sub.add_parser("bench", help="generation speed on this machine against its matmul peak")
    p.add_argument("--out", help="JSON file to write")
    p.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    p.add_argument("--dancers", nargs="+", type=positive_int, default=[1, 10, 100], help="dancer counts")
    p.add_argument("--seconds", type=seconds, default=10.0, help="seconds of music per run (default 10)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing JSON file")
    p.set_defaults(func=cmd_bench)
