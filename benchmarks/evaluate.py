"""Benchmark: wall time of ``troupe evaluate`` for G generated groups of D seconds.

Makes a synthetic dataset of G groups (train / val / test = 80 / 10 / 10 %) in a temporary folder
(with a temporary feature cache), writes one choreography file per group (the group's dance with
small pose noise, naming its music), then times :func:`troupe.metrics.evaluate.evaluate` on them against
the test split, with the floor (train vs test), twice: with an empty music-feature cache and with
it filled; then once more without the floor. Writes JSON with the times, the machine's load
average (other work on the machine slows every figure) and the metric values. Usage:

    python benchmarks/evaluate.py [--groups 100] [--duration 20] --out benchmarks/results/evaluate.json
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.data import gdance
from troupe.generate import bench
from troupe.metrics.evaluate import evaluate, format_table, single_torch_thread, to_json
from troupe.outputs.choreography import Choreography, file_sha256
from troupe.synth.dataset import SynthConfig, write_dataset

#: Standard deviation of the pose noise of the "generated" files, radians.
NOISE_RAD = 0.03


def write_generated(root: Path, out: Path, seed: int = 0) -> int:
    """One choreography file per sequence of the dataset at ``root``: its dance plus pose noise."""
    rng = np.random.default_rng(seed)
    out.mkdir()
    names = sorted(p.stem for p in (root / "motions_smpl").glob("*.pkl"))
    for name in names:
        poses, trans, meta = gdance.read_motion(root / "motions_smpl" / f"{name}.pkl")
        music = gdance.find_music(root, name)
        noisy = poses + rng.normal(0.0, NOISE_RAD, poses.shape).astype(np.float32)
        with single_torch_thread():
            chor = Choreography.from_smpl(noisy, trans, fps=int(meta.get("fps", 30)), music=str(music),
                                          music_sha256=file_sha256(music))
        chor.save(out / f"{name}.npz")
    return len(names)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--groups", type=int, default=100)
    parser.add_argument("--duration", type=float, default=20.0)
    parser.add_argument("--out", default="benchmarks/results/evaluate.json")
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["TROUPE_CACHE"] = str(Path(tmp) / "cache")
        root = write_dataset(Path(tmp) / "synth", SynthConfig(groups=args.groups, duration_s=args.duration),
                             progress=False)
        files = write_generated(root, Path(tmp) / "generated")
        load_before = os.getloadavg()[0]
        t0 = time.perf_counter()
        result = evaluate(Path(tmp) / "generated", root, progress=False)
        cold_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        evaluate(Path(tmp) / "generated", root, progress=False)
        warm_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        evaluate(Path(tmp) / "generated", root, floor=False, progress=False)
        no_floor_s = time.perf_counter() - t0
        load_after = os.getloadavg()[0]
    print(format_table(result))
    report = {
        "benchmark": "evaluate",
        "troupe_version": __version__,
        "machine": {**bench.machine_info(),
                    "load_average_1min_before_after": [round(load_before, 2), round(load_after, 2)]},
        "groups": args.groups,
        "duration_s": args.duration,
        "generated_files": files,
        "dancers": result.info["generated"]["dancers"],
        "evaluate_cold_cache_s": round(cold_s, 3),
        "evaluate_warm_cache_s": round(warm_s, 3),
        "evaluate_warm_cache_no_floor_s": round(no_floor_s, 3),
        "result": to_json(result),
    }
    bench.write_json(args.out, report)
    print(json.dumps({k: v for k, v in report.items() if k != "result"}, indent=2))


if __name__ == "__main__":
    main()
