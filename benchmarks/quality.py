"""Benchmark: the quality table of the shipped model against the floor and two baselines.

On the test split of a synthetic dataset (the one the model was trained on; its test groups
were never seen), every metric of ``troupe evaluate`` for:

- ``test data`` -- the floor: the dataset's train split scored against its test split
  (what real dances of this kind score);
- ``troupe`` -- the model, dancing to each test track with the test group's dancer count and
  start positions, as ``troupe generate`` runs it; and the same without beat snapping and root
  sway (``--no-beat-snap --no-sway``: the model's own timing and the global predictor's paths);
- ``random clips`` -- a random training group's dance (its dancers, repeated if too few), placed
  at the test group's start positions, with the test music;
- ``retrieval`` -- the training group whose music features (mean and spread over time) are
  nearest to the test track's, placed the same way;
- both baselines again with beat snapping (:func:`troupe.beat_snap.snap_joints`), so that what
  snapping adds is not counted as the model's.

Then the model alone for 5, 10 and 100 dancers per track (the paper's Table 2 in spirit).
Writes JSON and a markdown table. Usage:

    python benchmarks/quality.py --data data/synth [--checkpoint CKPT] [--scale 5 10 100]
        [--scale-tracks 3] --out benchmarks/results/quality.json --markdown benchmarks/results/quality.md
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from troupe import __version__, beat_snap, bench
from troupe.baselines import Baselines
from troupe.data import gdance
from troupe.evaluate import COLUMNS, Group, compare, set_features, single_torch_thread
from troupe.generate import DanceGenerator


def baseline_groups(kind: str, train, test, seed: int = 0, snap: bool = False) -> list[Group]:
    rng = np.random.default_rng(seed)
    base = Baselines(train)
    out = []
    for seq in test:
        joints = base.dance(kind, seq.music, seq.root_trans[:, 0][:, [0, 2]], seq.num_frames, rng)
        if snap:
            joints = beat_snap.snap_joints(joints, seq.music.beat_frames, seq.fps)
        out.append(Group(seq.name, joints, seq.fps, seq.music.beat_frames))
    return out


def model_groups(gen: DanceGenerator, test, dancers: int | None = None, seed: int = 0,
                 **options) -> tuple[list[Group], float]:
    """The model's dances for the test tracks and its dancer-frames per second; ``options`` go to
    :meth:`DanceGenerator.generate` (e.g. ``beat_snap=False``)."""
    out, t0, frames = [], time.perf_counter(), 0
    for i, seq in enumerate(test):
        kw = {"start": seq.root_trans[:, 0][:, [0, 2]]} if dancers is None else {"formation_name": "grid"}
        dance = gen.generate(seq.music, dancers=dancers or seq.num_dancers, seed=seed + i, **kw, **options)
        out.append(Group(seq.name, dance.joints, seq.fps, seq.music.beat_frames))
        frames += dance.num_dancers * dance.num_frames
    return out, frames / (time.perf_counter() - t0)


def markdown(rows: list[dict]) -> str:
    keys = [(k, h) for k, h, _ in COLUMNS]
    head = "| method | " + " | ".join(h for _, h in keys) + " |"
    lines = [head, "|" + "---|" * (len(keys) + 1)]
    for row in rows:
        cells = []
        for k, _ in keys:
            v = row["metrics"].get(k)
            cells.append("-" if v is None or not np.isfinite(v) else f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}")
        lines.append(f"| {row['method']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/synth")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped model")
    parser.add_argument("--scale", nargs="+", type=int, default=[5, 10, 100], metavar="N",
                        help="dancer counts of the scale rows (default 5 10 100)")
    parser.add_argument("--scale-tracks", type=int, default=3, help="test tracks used for the scale rows")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/quality.json")
    parser.add_argument("--markdown", default="benchmarks/results/quality.md")
    args = parser.parse_args()

    train = gdance.load_split(args.data, "train", progress=False)
    test = gdance.load_split(args.data, "test", progress=False)
    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    with single_torch_thread():
        ref = set_features([Group(s.name, s.joints(), s.fps, s.music.beat_frames) for s in test], scores=False,
                           desc="reference", progress=False)
        floor = [Group(s.name, s.joints(), s.fps, s.music.beat_frames) for s in train]
    rows = [{"method": "test data (floor: train vs test)", "metrics": compare(set_features(floor, progress=False), ref)}]
    dances, rate = model_groups(gen, test, seed=args.seed)
    rows.append({"method": "troupe (shipped model)", "metrics": compare(set_features(dances, progress=False), ref),
                 "dancer_frames_per_s": rate})
    dances, rate = model_groups(gen, test, seed=args.seed, beat_snap=False, sway=False)
    rows.append({"method": "troupe, no beat snap, no sway", "metrics": compare(set_features(dances, progress=False),
                                                                                ref), "dancer_frames_per_s": rate})
    for kind, label in (("random", "random training clips"), ("retrieval", "music-nearest retrieval")):
        for snap in (False, True):
            groups = baseline_groups(kind, train, test, args.seed, snap=snap)
            rows.append({"method": label + (", beat-snapped" if snap else ""),
                         "metrics": compare(set_features(groups, progress=False), ref)})
    scale_rows = []
    for n in args.scale:
        dances, rate = model_groups(gen, test[: args.scale_tracks], dancers=n, seed=args.seed)
        scale_rows.append({"method": f"troupe, {n} dancers", "dancers": n,
                           "metrics": compare(set_features(dances, progress=False), ref),
                           "dancer_frames_per_s": rate})
    result = {"benchmark": "quality", "troupe_version": __version__, "data": args.data,
              "checkpoint": gen.checkpoint_name, "test_groups": len(test), "train_groups": len(train),
              "rows": rows, "scale": scale_rows}
    table = ("## Quality on the synthetic test split\n\n" + markdown(rows)
             + "\n## Scale (model only, first {} test tracks)\n\n".format(args.scale_tracks) + markdown(scale_rows))
    bench.write_json(args.out, result)
    bench.write_text(args.markdown, table)
    print(table)


if __name__ == "__main__":
    main()
