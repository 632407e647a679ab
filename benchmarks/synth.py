"""Benchmark: speed of ``troupe data synth`` and of reading the dataset back.

Writes JSON with the wall time to synthesise G groups of D seconds, and to load the
train split (music features computed, then cached). Usage:

    python benchmarks/synth.py [--groups 100] [--duration 20] --out benchmarks/results/synth.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

from troupe import __version__
from troupe.data import gdance
from troupe.generate import bench
from troupe.synth.dataset import SynthConfig, write_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", type=int, default=100)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--out", default="benchmarks/results/synth.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["TROUPE_CACHE"] = str(Path(tmp) / "cache")
        cfg = SynthConfig(groups=args.groups, duration_s=args.duration)
        t0 = time.perf_counter()
        root = write_dataset(Path(tmp) / "synth", cfg, progress=False)
        synth_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        seqs = gdance.load_split(root, "train", progress=False)
        load_cold_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        gdance.load_split(root, "train", progress=False)
        load_warm_s = time.perf_counter() - t0
    result = {
        "benchmark": "synth",
        "troupe_version": __version__,
        "machine": bench.machine_info(),
        "groups": args.groups,
        "duration_s": args.duration,
        "synth_wall_s": round(synth_s, 3),
        "synth_groups_per_s": round(args.groups / synth_s, 2),
        "train_sequences": len(seqs),
        "load_train_cold_s": round(load_cold_s, 3),
        "load_train_cached_s": round(load_warm_s, 3),
    }
    bench.write_json(args.out, result)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
