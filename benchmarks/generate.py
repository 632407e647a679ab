"""Benchmark: generation wall time, model share and peak memory against dancers, music length and precision.

Each configuration (preset, precision, dancers, seconds) runs in a fresh subprocess so its peak
resident memory (ru_maxrss) is its own. Models have random weights (fitted normalisers are not
needed for speed). Measures this machine's fp32 and bf16 matmul peaks (best single product and sustained
over 2 s: ``troupe.generate.bench.measure_peaks``) once for the session and, for each run, just before and
just after it in its own process. Reports, per run, dancer-frames per second end to end, the share
of the time in the model's forward passes and the GFLOP/s reached there against both peaks of the
precision used, taken around that run (the higher of before and after: on a shared host the
speed drifts by up to 2x within minutes, so a peak from another minute says little) (FLOP account:
``troupe.generate.bench.flop_account``). Writes JSON. Usage:

    python benchmarks/generate.py [--presets tiny paper] [--precisions fp32 bf16] [--dancers 1 10 100 1000]
                                  [--seconds 10 60] [--max-dancer-frames 2000000] [--compile]
                                  --out benchmarks/results/generate.json

``--compile`` also times the paper preset with the decoder and global motion predictor under
``torch.compile`` (the measurement behind not using it by default).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys

from troupe import __version__
from troupe.config import preset
from troupe.generate import bench
from troupe.generate.precision import bf16_supported

CHILD = r"""
import json, resource, sys, time
import numpy as np, torch
from troupe.music.audio import MusicFeatures
from troupe.generate.bench import flop_account, matmul_peak_gflops, matmul_sustained_gflops
from troupe.config import preset
from troupe.generate.generator import DanceGenerator
from troupe.model.pdvae import PDVAE
name, precision, n, seconds, compiled = sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]), sys.argv[5] == "1"
torch.manual_seed(0)
cfg = preset(name).model
model = PDVAE(cfg).eval()
if compiled:
    model.decoder = torch.compile(model.decoder, dynamic=True)
    model.global_motion = torch.compile(model.global_motion, dynamic=True)
gen = DanceGenerator(model)
t = int(seconds * cfg.fps)
feats = MusicFeatures(np.random.default_rng(0).standard_normal((t, cfg.music_dim)).astype(np.float32),
                      np.arange(0, t, 15), cfg.fps, 120.0, seconds)
dtype = torch.bfloat16 if precision == "bf16" else torch.float32
def peaks():  # this precision's matmul peaks now, so a host that speeds up or slows down is caught
    return {"best": matmul_peak_gflops(dtype=dtype), "sustained": matmul_sustained_gflops(dtype=dtype)}
warm = None
if compiled:  # compile once on the same shapes, then time
    t0 = time.perf_counter()
    gen.generate(feats, dancers=n, seed=0, formation_name="grid", precision=precision)
    warm = time.perf_counter() - t0
before = peaks()
t0 = time.perf_counter()
dance = gen.generate(feats, dancers=n, seed=0, formation_name="grid", precision=precision)
wall = time.perf_counter() - t0
after = peaks()
print(json.dumps({"peaks_before": before, "peaks_after": after, "wall_s": wall,
                  "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, "frames": dance.num_frames, "model_s": gen.last_timing["model_s"], "compile_run_s": warm,
                  "flops": flop_account(cfg, n, dance.num_frames)}))
"""


def run_child(name: str, precision: str, n: int, seconds: float, compiled: bool) -> dict:
    proc = subprocess.run([sys.executable, "-c", CHILD, name, precision, str(n), str(seconds), str(int(compiled))],
                          capture_output=True, text=True, check=True)
    r = json.loads(proc.stdout.strip().splitlines()[-1])
    # the fractions are taken against the higher of the peaks measured just before and just after this
    # run (the host's speed drifts by up to 2x over minutes); the session's
    # first measurement stays in the JSON's top-level matmul_peak_gflops / matmul_sustained_gflops
    near = {k: round(max(r["peaks_before"][k], r["peaks_after"][k]), 1) for k in ("best", "sustained")}
    row = {"preset": name, "precision": precision, "compiled": compiled, "dancers": n, "seconds": seconds,
           "peak_rss_mb": round(r["peak_rss_mb"], 1),
           "matmul_gflops_around_run": {"before": {k: round(v, 1) for k, v in r["peaks_before"].items()},
                                        "after": {k: round(v, 1) for k, v in r["peaks_after"].items()}},
           **bench.timing_row(r["flops"], n * r["frames"], r["wall_s"], r["model_s"], near["best"],
                              near["sustained"])}
    if compiled:
        row["first_run_with_compilation_s"] = round(r["compile_run_s"], 1)
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--presets", nargs="+", default=["tiny", "paper"])
    parser.add_argument("--precisions", nargs="+", default=["fp32", "bf16"], choices=["fp32", "bf16"])
    parser.add_argument("--dancers", nargs="+", type=int, default=[1, 10, 100, 1000])
    parser.add_argument("--seconds", nargs="+", type=float, default=[10.0, 60.0])
    parser.add_argument("--max-dancer-frames", type=float, default=2e6,
                        help="skip configurations above this many dancer-frames (they are noted as skipped)")
    parser.add_argument("--compile", action="store_true", help="also time torch.compile (paper, 100 x 10 s)")
    parser.add_argument("--out", default="benchmarks/results/generate.json")
    args = parser.parse_args()
    measured = bench.measure_peaks(bf16_supported())
    peaks, sustained = measured["best"], measured["sustained"]
    precisions = [p for p in args.precisions if p in peaks]
    rows = []
    for name in args.presets:
        for precision in precisions:
            for seconds in args.seconds:
                for n in args.dancers:
                    if n * seconds * 30 > args.max_dancer_frames:
                        rows.append({"preset": name, "precision": precision, "dancers": n, "seconds": seconds,
                                     "skipped": True})
                        continue
                    rows.append(run_child(name, precision, n, seconds, False))
                    print(json.dumps({k: v for k, v in rows[-1].items() if k != "flops"}), flush=True)
    if args.compile:
        for precision in precisions:
            rows.append(run_child("paper", precision, 100, 10.0, True))
            print(json.dumps({k: v for k, v in rows[-1].items() if k != "flops"}), flush=True)
    out = {"benchmark": "generate", "troupe_version": __version__, "machine": bench.machine_info(),
           "matmul_peak_gflops": peaks, "matmul_sustained_gflops": sustained,
           "flops_per_dancer_frame": {p: bench.flops_per_dancer_frame(preset(p).model) for p in args.presets},
           "results": rows}
    bench.write_json(args.out, out)


if __name__ == "__main__":
    main()
