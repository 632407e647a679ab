"""Benchmark: training throughput (steps/s and windows/s) of the ``tiny`` and ``paper`` presets.

Times optimiser steps (forward, losses, backward, Adam) on random windows of the preset's
shape (batch, dancers, window), after warm-up steps, on this machine's CPU (or GPU when
``--device cuda``). Writes JSON. Usage:

    python benchmarks/train.py [--presets tiny paper] [--steps 5] [--paper-batch 4] [--set SECTION.FIELD=VALUE ...]
        --out benchmarks/results/train.json

``--set`` changes every measured preset as ``troupe train --set`` does (e.g. ``model.width=128``), to size
a model between the presets before training it.
"""

from __future__ import annotations

import argparse
import json
import time

import torch

from troupe import __version__
from troupe.config import override, preset
from troupe.errors import TroupeError
from troupe.generate import bench
from troupe.model.losses import pdvae_loss
from troupe.model.pdvae import PDVAE
from troupe.motion import MotionLayout


def measure(name: str, cfg, steps: int, warmup: int, batch: int | None, device: str, sets: list[str] = ()) -> dict:
    """Time ``steps`` optimiser steps of ``cfg`` (preset ``name`` changed by ``sets``) -> one JSON row."""
    b = batch or cfg.optim.batch_size
    m, t = cfg.data.max_dancers, cfg.model.window
    model = PDVAE(cfg.model).to(device)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.optim.lr)
    g = torch.Generator().manual_seed(0)
    motion = MotionLayout().pack(torch.randn(b, m, t, 72, generator=g) * 0.2, torch.randn(b, m, t, 3, generator=g))
    music = torch.randn(b, t, cfg.model.music_dim, generator=g)
    motion, music = motion.to(device), music.to(device)
    mask = torch.ones(b, m, dtype=torch.bool, device=device)

    def step(i: int) -> None:
        res = pdvae_loss(model, model(motion, music), mask, cfg.loss, i)
        opt.zero_grad(set_to_none=True)
        res.total.backward()
        opt.step()

    for i in range(warmup):
        step(i)
    if device == "cuda":
        torch.cuda.synchronize()
    t0 = time.perf_counter()
    for i in range(steps):
        step(i)
    if device == "cuda":
        torch.cuda.synchronize()
    wall = time.perf_counter() - t0
    return {
        "preset": name, "set": list(sets), "batch": b, "dancers": m, "window": t,
        "parameters_m": round(sum(p.numel() for p in model.parameters()) / 1e6, 2),
        "steps": steps, "wall_s": round(wall, 3),
        "steps_per_s": round(steps / wall, 3),
        "windows_per_s": round(steps * b / wall, 2),
        "dancer_frames_per_s": round(steps * b * m * t / wall, 1),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"])
    parser.add_argument("--steps", type=int, default=5)
    parser.add_argument("--warmup", type=int, default=2)
    parser.add_argument("--paper-batch", type=int, default=4, help="paper batch on CPU (the paper uses 32 per GPU)")
    parser.add_argument("--device", default="cpu")
    parser.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                        help="change every measured preset, as troupe train --set does (repeatable)")
    parser.add_argument("--out", default="benchmarks/results/train.json")
    args = parser.parse_args()
    try:
        configs = {p: override(preset(p), args.set) for p in args.presets}
    except TroupeError as e:
        parser.error(str(e))
    results = [measure(p, configs[p], args.steps, args.warmup, args.paper_batch if p == "paper" and args.device == "cpu"
                       else None, args.device, args.set) for p in args.presets]
    out = {
        "benchmark": "train", "troupe_version": __version__, "device": args.device,
        "machine": bench.machine_info(),
        "results": results,
    }
    bench.write_json(args.out, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
