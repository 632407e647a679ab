"""Benchmark: planted feet and directed paths with the shipped model.

1. On the synthetic test split (every test track, the test groups' dancer counts and start
   positions): foot skate (cm/frame, feet below 0.1 m), PFC and TIF of the data itself and of
   the model with foot locking on and off.
2. Keyframes: line -> circle -> grid every 8 s on a 24 s track, for 8 and 64 dancers, plus
   two pairs swapping places: the largest and mean distance of a dancer from its keyframe
   position at the keyframe's time, and TIF on the way. With ``--figure`` it draws the
   8-dancer paths from above.

    python benchmarks/footwork.py --data data/synth --out benchmarks/results/footwork.json \\
        --markdown benchmarks/results/footwork.md --figure docs/images/keyframes.png
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import metrics as M
from troupe.data import gdance
from troupe.fileio import atomic_path
from troupe.generate.bench import machine_info, write_json
from troupe.generate.generator import DanceGenerator
from troupe.generate.keyframes import Keyframes, formation_keyframes, keyframe_frames
from troupe.synth import music_synth


def foot_row(groups: list[np.ndarray], fps: int) -> dict:
    skate = [np.nanmean(M.foot_skate(j, fps)) for j in groups]
    return {"skate_cm_per_frame": float(np.nanmean(skate)), "pfc": float(np.mean([M.pfc(j, fps).mean() for j in groups])),
            "tif": float(np.mean([M.tif(j) for j in groups]))}


def keyframe_row(gen: DanceGenerator, song: Path, keys: Keyframes, seed: int = 0, duration: float | None = None):
    t0 = time.perf_counter()
    dance = gen.generate(song, dancers=keys.num_dancers, seed=seed, keyframes=keys, duration=duration)
    at = keyframe_frames(keys, dance.fps, dance.num_frames)
    err = np.linalg.norm(dance.root_trans[:, at][..., [0, 2]] - keys.positions.transpose(1, 0, 2), axis=-1)
    return dance, {"dancers": keys.num_dancers, "keyframes": len(keys.times), "max_error_m": float(err.max()),
                   "mean_error_m": float(err.mean()), "tif": float(M.tif(dance.joints)),
                   "seconds": round(time.perf_counter() - t0, 2)}


def draw_paths(dance, keys: Keyframes, path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 5), dpi=110)
    colours = plt.cm.tab10(np.arange(dance.num_dancers) % 10)
    xz = dance.root_trans[..., [0, 2]]
    for i in range(dance.num_dancers):
        ax.plot(xz[i, :, 0], xz[i, :, 1], color=colours[i], lw=1.2)
    markers = "os^Dv"
    for k, (t, pos) in enumerate(zip(keys.times, keys.positions)):
        ax.scatter(pos[:, 0], pos[:, 1], s=70, facecolors="none", edgecolors="k", marker=markers[k % len(markers)],
                   label=f"keyframe at {t:.3g} s")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("z (m)")
    ax.set_title("8 dancers: line -> circle -> grid (a change every 8 s), paths from above")
    ax.legend(loc="upper right", fontsize=7)
    fig.tight_layout()
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png")
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/synth")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--out", default="benchmarks/results/footwork.json")
    parser.add_argument("--markdown", default="benchmarks/results/footwork.md")
    parser.add_argument("--figure", default=None)
    args = parser.parse_args()
    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    test = gdance.load_split(args.data, "test", progress=False)
    fps = test[0].fps
    rows = {"test data": foot_row([s.joints() for s in test], fps)}
    for label, lock in (("troupe, foot lock on (default)", True), ("troupe, --no-foot-lock", False)):
        dances = [gen.generate(s.music, dancers=s.num_dancers, seed=i, start=s.root_trans[:, 0][:, [0, 2]],
                               foot_lock=lock).joints for i, s in enumerate(test)]
        rows[label] = foot_row(dances, fps)
    with tempfile.TemporaryDirectory() as tmp:
        song = Path(tmp) / "song.wav"
        music_synth.write_wav(music_synth.synthesize("latin", 24.0, seed=1), song)
        key_rows, drawn = [], None
        for n in (8, 64):
            names = ["line", "circle", "grid"] if n < 20 else ["grid", "random", "grid"]  # a line of 64 is 63 m long
            keys = formation_keyframes(names, n, [0, 8, 16], 24.0)
            dance, row = keyframe_row(gen, song, keys)
            key_rows.append({"case": f"{n} dancers, {' -> '.join(names)}", **row})
            drawn = drawn or (dance, keys)
        pos = np.array([[-1.5, 0], [1.5, 0], [0, 2.0], [0, -2.0]], np.float32)
        swap = Keyframes(np.array([0.0, 6.0, 12.0]), np.stack([pos, pos[[1, 0, 3, 2]], pos]))
        _, row = keyframe_row(gen, song, swap, duration=14.0)
        key_rows.append({"case": "4 dancers, two pairs swap and swap back", **row})
    if args.figure:
        draw_paths(*drawn, args.figure)
    result = {"benchmark": "footwork", "machine": machine_info(), "checkpoint": gen.checkpoint_name,
              "test_groups": len(test), "feet": rows, "keyframes": key_rows}
    write_json(args.out, result)
    lines = ["| | foot skate (cm/frame) | PFC | TIF |", "|---|---|---|---|"]
    lines += [f"| {k} | {v['skate_cm_per_frame']:.3f} | {v['pfc']:.3f} | {v['tif']:.3f} |" for k, v in rows.items()]
    lines += ["", "| keyframes | max error (m) | mean error (m) | TIF |", "|---|---|---|---|"]
    lines += [f"| {r['case']} | {r['max_error_m']:.3f} | {r['mean_error_m']:.4f} | {r['tif']:.3f} |" for r in key_rows]
    text = "\n".join(lines) + "\n"
    with atomic_path(args.markdown) as tmp:
        tmp.write_text(text)
    print(text)


if __name__ == "__main__":
    main()
