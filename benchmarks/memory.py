"""Benchmark: peak memory of generation (and saving) against the number of dancers.

Each dancer count runs in its own process (so ``ru_maxrss`` is its own): the ``paper`` preset
with random weights, 10 s of music features, grid formation, then ``Choreography.save``. Dances
above ``troupe.spill.SPILL_DANCER_FRAMES`` go through scratch files. Writes JSON:

    python benchmarks/memory.py --dancers 100 10000 --precision bf16 --out benchmarks/results/memory.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from troupe.generate.bench import machine_info, write_json

CHILD = r"""
import json, resource, sys, tempfile, time
import numpy as np, torch
from troupe.music.audio import MusicFeatures
from troupe.config import preset
from troupe.generate.generator import DanceGenerator
from troupe.model.pdvae import PDVAE
name, n, seconds, precision = sys.argv[1], int(sys.argv[2]), float(sys.argv[3]), sys.argv[4]
torch.manual_seed(0)
cfg = preset(name).model
gen = DanceGenerator(PDVAE(cfg).eval())
t = int(seconds * cfg.fps)
feats = MusicFeatures(np.random.default_rng(0).standard_normal((t, cfg.music_dim)).astype(np.float32),
                      np.arange(0, t, 15), cfg.fps, 120.0, seconds)
t0 = time.perf_counter()
dance = gen.generate(feats, dancers=n, seed=0, formation_name="grid", precision=precision)
wall = time.perf_counter() - t0
with tempfile.TemporaryDirectory() as tmp:
    dance.save(tmp + "/dance.npz")
print(json.dumps({"wall_s": wall, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}))
"""


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--dancers", nargs="+", type=int, default=[100, 10000])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--precision", default="bf16")
    parser.add_argument("--out", default="benchmarks/results/memory.json")
    args = parser.parse_args()
    rows = []
    for n in args.dancers:
        proc = subprocess.run([sys.executable, "-c", CHILD, args.preset, str(n), str(args.seconds), args.precision],
                              capture_output=True, text=True, check=True)
        rows.append({"dancers": n, **json.loads(proc.stdout.strip().splitlines()[-1])})
        print(json.dumps(rows[-1]), flush=True)
    base = rows[0]["peak_rss_mb"]
    for r in rows:
        r["peak_vs_first"] = round(r["peak_rss_mb"] / base, 3)
    write_json(args.out, {"benchmark": "memory", "machine": machine_info(), "preset": args.preset,
                          "seconds": args.seconds, "precision": args.precision, "results": rows})


if __name__ == "__main__":
    main()
