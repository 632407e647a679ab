"""Benchmark: render, view and export times for a small and a large group dance.

Cases: 8 dancers x 30 s and 100 dancers x 3 min (30 fps, 960 x 540, music muxed).
The motion is synthetic: groups of ``--group-size`` dancers choreographed to one
random track by ``troupe.synth.choreo_synth.dance_for_track`` (each with its own
seed), tiled across the floor 7 m apart. Writes JSON with wall times and file sizes:

    python benchmarks/render.py [--cases small,large] [--camera front] --out benchmarks/results/render.json
"""

from __future__ import annotations

import argparse
import json
import math
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.generate import bench
from troupe.outputs.choreography import Choreography
from troupe.outputs.export import export
from troupe.outputs.render import render_video
from troupe.outputs.viewer import write_viewer
from troupe.synth import choreo_synth, music_synth

CASES = {"small": (8, 30.0), "large": (100, 180.0)}
TILE_M = 7.0


def tiled_dance(dancers: int, seconds: float, group_size: int, seed: int = 0) -> tuple[Choreography, object]:
    """``dancers`` dancers for ``seconds``: synthetic groups tiled on a square grid, and the track."""
    track = music_synth.random_track(seconds, seed=seed)
    groups = math.ceil(dancers / group_size)
    side = math.ceil(math.sqrt(groups))
    poses, trans = [], []
    for g in range(groups):
        size = min(group_size, dancers - g * group_size)
        dance = choreo_synth.dance_for_track(track, size, seed=seed + 1 + g)
        offset = np.array([TILE_M * (g % side - (side - 1) / 2), 0.0, -TILE_M * (g // side)], np.float32)
        poses.append(dance.smpl_poses)
        trans.append(dance.root_trans + offset)
    return Choreography.from_smpl(np.concatenate(poses), np.concatenate(trans), 30, music="track.wav"), track


def timed(fn) -> tuple[float, object]:
    start = time.perf_counter()
    result = fn()
    return time.perf_counter() - start, result


def size_mb(paths) -> float:
    return round(sum(Path(p).stat().st_size for p in paths) / 1e6, 2)


def run_case(name: str, dancers: int, seconds: float, group_size: int, camera: str, tmp: Path) -> dict:
    make_s, (chor, track) = timed(lambda: tiled_dance(dancers, seconds, group_size))
    music = music_synth.write_wav(track, tmp / f"{name}.wav")
    out: dict = {"dancers": chor.num_dancers, "seconds": seconds, "frames": chor.num_frames, "fps": chor.fps,
                 "make_motion_s": round(make_s, 2)}
    render_s, video = timed(lambda: render_video(chor.joints, tmp / f"{name}.mp4", chor.fps, music, camera=camera,
                                                 progress=False))
    out["render"] = {"camera": camera, "size": "960x540", "wall_s": round(render_s, 2),
                     "frames_per_s": round(chor.num_frames / render_s, 1),
                     "realtime_factor": round(seconds / render_s, 3), "mb": size_mb([video])}
    view_s, page = timed(lambda: write_viewer(chor.joints, tmp / f"{name}.html", chor.fps, music))
    out["view"] = {"wall_s": round(view_s, 2), "mb": size_mb([page])}
    for fmt, target, kwargs in (("bvh", tmp / f"{name}_bvh", {}), ("bvh_one_file", tmp / f"{name}.bvh",
                                                                   {"one_file": True}),
                                ("gltf", tmp / f"{name}.glb", {}), ("gdance", tmp / f"{name}.pkl", {})):
        wall, paths = timed(lambda: export(chor, fmt.split("_")[0], target, **kwargs))
        out[f"export_{fmt}"] = {"wall_s": round(wall, 2), "files": len(paths), "mb": size_mb(paths)}
    print(name, json.dumps(out))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", default="small,large", help="comma-separated: small (8 x 30 s), large (100 x 3 min)")
    parser.add_argument("--group-size", type=int, default=5, help="dancers per synthetic group (default 5)")
    parser.add_argument("--camera", default="front")
    parser.add_argument("--out", default="benchmarks/results/render.json")
    args = parser.parse_args()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.cases.split(","):
            dancers, seconds = CASES[name]
            results[f"{name}_{dancers}x{seconds:.0f}s"] = run_case(name, dancers, seconds, args.group_size,
                                                                   args.camera, Path(tmp))
    result = {
        "benchmark": "render",
        "troupe_version": __version__,
        "machine": bench.machine_info(),
        "cases": results,
    }
    bench.write_json(args.out, result)
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
