"""Benchmark: which of the synthetic data's moves a model reproduces, and which it loses.

On a held-out synthetic set (``--groups`` groups of ``troupe data synth --seed --heldout-seed``,
built in a temporary folder), every group is re-danced by the model from the encoder's posterior
of its own dance (:meth:`troupe.generate.generator.DanceGenerator.encode`, everything else as ``troupe
generate`` runs it but the turn plan: the decoder's own heading, ``--no-turns``, since the plan's drawn turns do
not follow the data's moves), so the re-dance stays frame by frame on the data's move labels. For every
move, on the frames the data label with it, the data's and the re-dance's:

- body speed (joints relative to the pelvis, m/s), knee flexion (95th percentile, degrees),
- turning speed (mean absolute change of the root's heading, degrees/s),
- steps per minute (:func:`troupe.metrics.motion.step_frames` of both ankles),
- airborne share (lowest foot joint 5 cm above the dancer's floor);

then the re-dance's figures as a share of the data's. A move is counted *reproduced* when every
share is within ``--tolerance`` of 1 (shares of figures the data hardly has, under 0.05 of the
data set's mean, are left out). Writes JSON and a markdown table. Usage:

    python benchmarks/moves.py [--checkpoint CKPT] [--groups 40] [--heldout-seed 7]
        --out benchmarks/results/moves.json --markdown benchmarks/results/moves.md
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__, skeleton
from troupe.data import gdance
from troupe.data.safe_pickle import load as load_pickle
from troupe.generate import bench
from troupe.generate.generator import DanceGenerator
from troupe.metrics import motion
from troupe.synth import dataset
from troupe.synth import moves as mv

FIGURES = ("body_speed", "knee95_deg", "turn_deg_s", "steps_per_min", "airborne")


def frame_figures(joints: np.ndarray, smpl_poses: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """Per-frame figures (n, t) of a group: body speed, knee flexion (the more bent knee), turning
    speed, step events (1 on the frame an ankle steps) and airborne frames."""
    n, t = joints.shape[:2]
    local = joints - joints[:, :, :1]
    speed = np.linalg.norm(np.diff(local, axis=1), axis=-1).mean(-1) * fps
    speed = np.concatenate((speed[:, :1], speed), axis=1)
    knees = motion.knee_flexion(joints).reshape(n, 2, t).max(1)
    yaw = motion.heading(motion.root_rotations(smpl_poses))
    turn = np.abs(np.diff(yaw, axis=1, prepend=yaw[:, :1])) * fps * 180.0 / np.pi
    ankles = joints[:, :, motion.ANKLES, 1]
    ankles = ankles - np.percentile(ankles.min(-1), 2, axis=1)[:, None, None]
    steps = np.zeros((n, t))
    for i in range(n):
        for s in range(2):
            steps[i, motion.step_frames(ankles[i, :, s])] = 1.0
    lowest = joints[:, :, list(skeleton.FOOT_JOINTS), 1].min(-1)
    air = (lowest - np.percentile(lowest, 2, axis=1)[:, None] > 0.05).astype(np.float64)
    return {"body_speed": speed, "knee": knees, "turn_deg_s": turn, "steps": steps, "airborne": air}


def per_move(figures: list[dict[str, np.ndarray]], labels: list[np.ndarray], fps: float) -> dict[str, dict]:
    """Each move's figures over the frames labelled with it, pooled over groups and dancers."""
    out = {}
    for k, name in enumerate(mv.MOVE_NAMES):
        masks = [lab == k for lab in labels]
        frames = sum(int(m.sum()) for m in masks)
        if frames < fps:  # under a second of it: no figure
            continue
        pool = {key: np.concatenate([f[key][m] for f, m in zip(figures, masks)]) for key in figures[0]}
        out[name] = {"frames": frames, "body_speed": float(pool["body_speed"].mean()),
                     "knee95_deg": float(np.percentile(pool["knee"], 95)),
                     "turn_deg_s": float(pool["turn_deg_s"].mean()),
                     "steps_per_min": float(pool["steps"].sum() / (frames / fps) * 60.0),
                     "airborne": float(pool["airborne"].mean())}
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--groups", type=int, default=40)
    parser.add_argument("--heldout-seed", type=int, default=7)
    parser.add_argument("--tolerance", type=float, default=0.3)
    parser.add_argument("--out", default="benchmarks/results/moves.json")
    parser.add_argument("--markdown", default="benchmarks/results/moves.md")
    args = parser.parse_args()
    start = time.perf_counter()
    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    data_fig, model_fig, labels = [], [], []
    with tempfile.TemporaryDirectory(prefix="troupe-moves-") as tmp:
        root = dataset.write_dataset(Path(tmp) / "heldout",
                                       dataset.SynthConfig(groups=args.groups, seed=args.heldout_seed), progress=False)
        for split in dataset.SPLITS:
            for seq in gdance.load_split(root, split, progress=False):
                ids = np.asarray(load_pickle(root / "motions_smpl" / f"{seq.name}.pkl")["move_ids"])
                latents = gen.encode(seq.smpl_poses, seq.root_trans, seq.music)
                dance = gen.generate(seq.music, dancers=seq.num_dancers, start=seq.root_trans[:, 0][:, [0, 2]],
                                     latents=latents, turns=False)
                t = min(dance.joints.shape[1], ids.shape[1])
                truth = skeleton.smpl_to_joints(seq.smpl_poses[:, :t], seq.root_trans[:, :t])
                data_fig.append(frame_figures(truth, seq.smpl_poses[:, :t], seq.fps))
                model_fig.append(frame_figures(dance.joints[:, :t], dance.smpl_poses[:, :t], seq.fps))
                labels.append(ids[:, :t])
    fps = float(gen.cfg.fps)
    data, model = per_move(data_fig, labels, fps), per_move(model_fig, labels, fps)
    scale = {f: np.mean([row[f] for row in data.values()]) for f in FIGURES}
    rows = {}
    for name in data:
        share = {f: model[name][f] / data[name][f] for f in FIGURES
                 if data[name][f] > 0.05 * scale[f] and data[name][f] > 0}
        rows[name] = {"data": data[name], "model": model[name], "share": share,
                      "reproduced": all(abs(v - 1) <= args.tolerance for v in share.values())}
    result = {"benchmark": "moves", "troupe_version": __version__, "machine": bench.machine_info(),
              "checkpoint": args.checkpoint or "shipped", "groups": args.groups, "heldout_seed": args.heldout_seed,
              "tolerance": args.tolerance, "moves": rows,
              "reproduced": sorted(k for k, v in rows.items() if v["reproduced"]),
              "wall_s": round(time.perf_counter() - start, 1)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    lines = ["| move | frames | " + " | ".join(f"{f} data / model" for f in FIGURES) + " | reproduced |",
             "|---|---|" + "---|" * len(FIGURES) + "---|"]
    for name, row in sorted(rows.items(), key=lambda kv: -kv[1]["data"]["frames"]):
        cells = [f"{row['data'][f]:.3g} / {row['model'][f]:.3g}" for f in FIGURES]
        lines.append(f"| `{name}` | {row['data']['frames']} | " + " | ".join(cells)
                     + f" | {'yes' if row['reproduced'] else 'no'} |")
    lines.append("")
    lines.append(f"Reproduced (every share within {args.tolerance:g} of 1): {len(result['reproduced'])} of {len(rows)}"
                 f" moves: {', '.join(result['reproduced']) or 'none'}.")
    Path(args.markdown).write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
