"""Benchmark: how a crowd is laid out and seen, before and after the crowd default.

For each ``--dancers`` count, two dances of ``--duration`` seconds of one song (default
``machine_wars.mp3`` of Debian's ``asc-music``, else a synthetic track), the same seed:

- ``mixture``: started where the training data's start mixture, widened by sqrt(n / 5), puts them (the
  default before the crowd default; passed as ``start=``);
- ``default``: troupe's default start now (:func:`troupe.start_positions.default_start`: the mixture up
  to 10 dancers, staggered rows beyond).

and for each: the floor extent of the start and over the clip (m), the nearest-neighbour distances at
the start and the closest pair over the clip (m: collisions), and, for the ``front`` camera (18 degrees
down) and the ``auto`` one, the share of dancer-frames hidden (a nearer dancer's projected box covers
half of a dancer's: :func:`troupe.outputs.camera.hidden_share`, every 5th frame) and the median figure
height (pixels at 960 x 540). Writes JSON:

    python benchmarks/crowd.py [--dancers 8 100 300 1000] [--duration 8] [--seed 0]
        --out benchmarks/results/crowd.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from troupe import __version__
from troupe.generate import bench
from troupe.generate.generator import DanceGenerator
from troupe.music.audio import music_features
from troupe.outputs import camera as cameras
from troupe.start_positions import default_start, sample_start_positions
from troupe.synth import music_synth

SONG = Path("/usr/share/games/asc/music/machine_wars.mp3")
EVERY = 5  # frames between the frames looked at


def layout_figures(joints: np.ndarray) -> dict:
    """Extent and spacing of a dance's pelvis paths (joints (N, T, 24, 3) m)."""
    xz = joints[:, :, 0][..., [0, 2]]  # (N, T, 2)
    start = xz[:, 0]
    out = {"start_extent_m": np.ptp(start, 0).round(2).tolist(),
           "clip_extent_m": np.ptp(xz.reshape(-1, 2), 0).round(2).tolist()}
    if len(start) > 1:
        d = cKDTree(start).query(start, 2)[0][:, 1]
        out.update(start_nn_min_m=round(float(d.min()), 3), start_nn_median_m=round(float(np.median(d)), 3))
        out["closest_pair_m"] = round(min(float(cKDTree(xz[:, t]).query(xz[:, t], 2)[0][:, 1].min())
                                          for t in range(0, xz.shape[1], EVERY)), 3)
    return out


def camera_figures(joints: np.ndarray) -> dict:
    """Hidden share and median figure height under the front and the auto cameras."""
    out = {"auto_pitch_deg": cameras.auto_pitch(joints)}
    for name in ("front", "auto"):
        cam = cameras.fit_camera(joints, name)
        out[name] = {"hidden_share": round(cameras.hidden_share(joints, cam, every=EVERY), 3),
                     "figure_px_median": round(float(np.median(cameras.figure_heights(joints, cam, every=EVERY))), 1)}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--dancers", type=int, nargs="+", default=[8, 100, 300, 1000])
    parser.add_argument("--duration", type=float, default=8.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--song", type=Path, default=SONG if SONG.exists() else None)
    parser.add_argument("--out", default="benchmarks/results/crowd.json")
    args = parser.parse_args()
    t0 = time.perf_counter()
    gen = DanceGenerator.from_checkpoint()
    if args.song is None:
        args.song = Path("/tmp/crowd_track.wav")
        music_synth.write_wav(music_synth.synthesize("house", args.duration, seed=1), args.song)
    feats = music_features(args.song, fps=gen.cfg.fps, duration=args.duration)
    mixture = gen.info["start_mixture"]
    rows = []
    for n in args.dancers:
        for name, start in (("mixture", sample_start_positions(mixture, n, seed=args.seed)),
                            ("default", default_start(n, mixture, seed=args.seed))):
            tick = time.perf_counter()
            dance = gen.generate(feats, dancers=n, seed=args.seed, start=start, precision="fp32", progress=False)
            row = {"dancers": n, "start": name, "generate_s": round(time.perf_counter() - tick, 1),
                   **layout_figures(dance.joints), **camera_figures(dance.joints)}
            print(json.dumps(row))
            rows.append(row)
    bench.write_json(args.out, {"benchmark": "crowd", "troupe_version": __version__, "machine": bench.machine_info(),
                                "song": args.song.name, "duration_s": args.duration, "seed": args.seed,
                                "every_frames": EVERY, "rows": rows, "wall_s": round(time.perf_counter() - t0, 1)})
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
