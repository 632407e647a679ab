"""Benchmark: generation wall time and peak memory against dancers and music length.

Each configuration (preset, dancers, seconds) runs in a fresh subprocess so its peak
resident memory (ru_maxrss) is its own. Models have random weights (fitted normalisers
are not needed for speed). Also measures this machine's fp32 matmul peak and reports the
fraction of it that generation reaches, from an analytic FLOP count of the decoder and
global motion predictor per dancer-frame. Writes JSON. Usage:

    python benchmarks/generate.py [--presets tiny paper] [--dancers 1 10 100 1000] [--seconds 10 60]
                                  [--max-dancer-frames 2000000] --out benchmarks/results/generate.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys


from troupe import __version__, bench

CHILD = r"""
import json, resource, sys, time
import numpy as np, torch
from troupe.audio import MusicFeatures
from troupe.config import preset
from troupe.generate import DanceGenerator
from troupe.model.pdvae import PDVAE
name, n, seconds = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
torch.manual_seed(0)
cfg = preset(name).model
gen = DanceGenerator(PDVAE(cfg))
t = int(seconds * cfg.fps)
feats = MusicFeatures(np.random.default_rng(0).standard_normal((t, cfg.music_dim)).astype(np.float32),
                      np.arange(0, t, 15), cfg.fps, 120.0, seconds)
t0 = time.perf_counter()
dance = gen.generate(feats, dancers=n, seed=0, formation_name="grid")
wall = time.perf_counter() - t0
print(json.dumps({"wall_s": wall, "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
                  "frames": dance.num_frames}))
"""


def flops_per_dancer_frame(name: str) -> float:
    from troupe.config import preset

    return bench.flops_per_dancer_frame(preset(name).model)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"])
    parser.add_argument("--dancers", nargs="+", type=int, default=[1, 10, 100, 1000])
    parser.add_argument("--seconds", nargs="+", type=float, default=[10.0, 60.0])
    parser.add_argument("--max-dancer-frames", type=float, default=2e6,
                        help="skip configurations above this many dancer-frames (they are noted as skipped)")
    parser.add_argument("--out", default="benchmarks/results/generate.json")
    args = parser.parse_args()
    peak = bench.matmul_peak_gflops()
    rows = []
    for name in args.presets:
        fpdf = flops_per_dancer_frame(name)
        for seconds in args.seconds:
            for n in args.dancers:
                dancer_frames = n * seconds * 30
                if dancer_frames > args.max_dancer_frames:
                    rows.append({"preset": name, "dancers": n, "seconds": seconds, "skipped": True})
                    continue
                proc = subprocess.run([sys.executable, "-c", CHILD, name, str(n), str(seconds)],
                                      capture_output=True, text=True, check=True)
                r = json.loads(proc.stdout.strip().splitlines()[-1])
                rate = n * r["frames"] / r["wall_s"]
                rows.append({"preset": name, "dancers": n, "seconds": seconds, "wall_s": round(r["wall_s"], 3),
                             "peak_rss_mb": round(r["peak_rss_mb"], 1),
                             "dancer_frames_per_s": round(rate, 1),
                             "gflops": round(rate * fpdf / 1e9, 2),
                             "fraction_of_matmul_peak": round(rate * fpdf / 1e9 / peak, 4)})
                print(json.dumps(rows[-1]), flush=True)
    out = {"benchmark": "generate", "troupe_version": __version__,
           "machine": bench.machine_info(),
           "matmul_peak_fp32_gflops": round(peak, 1),
           "flops_per_dancer_frame": {p: flops_per_dancer_frame(p) for p in args.presets},
           "results": rows}
    bench.write_json(args.out, out)
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
