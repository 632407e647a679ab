"""Benchmark: the quality table of the shipped model against the floor and two baselines.

On the test split of a synthetic dataset (the one the model was trained on; its test groups
were never seen), every metric of ``troupe evaluate`` for:

- ``test data`` -- the floor: the dataset's train split scored against its test split
  (what real dances of this kind score);
- ``troupe`` -- the model, dancing to each test track with the test group's dancer count and
  start positions, as ``troupe generate`` runs it; and the same without beat snapping and root
  sway (``--no-beat-snap --no-sway``: the model's own timing and the global predictor's paths);
- ``troupe, no turn plan`` -- with a checkpoint that has a turn plan (:mod:`troupe.model.turn_plan`),
  the model with ``--no-turns``: its decoder's own heading, so the table says what the plan's turns cost or buy;
- ``troupe, encoder posterior`` -- the model re-dancing each test group from the encoder's
  posterior of that group's own dance (:meth:`DanceGenerator.encode`), everything else as
  generated: a perfect prior's score, so the table says whether the prior or the decoder and
  global motion predictor hold the model back;
- ``random clips`` -- a random training group's dance (its dancers, repeated if too few), placed
  at the test group's start positions, with the test music;
- ``retrieval`` -- the training group whose music features (mean and spread over time) are
  nearest to the test track's, placed the same way;
- both baselines again with beat snapping (:func:`troupe.generate.beat_snap.snap_joints`), so that what
  snapping adds is not counted as the model's.

Then the model alone for 5, 10 and 100 dancers per track (the paper's Table 2 in spirit).

Then the floor, the model and both baselines again on a held-out synthetic set: every group of a
second dataset made by ``troupe data synth`` with another seed (``--heldout-groups``,
``--heldout-seed``; built in a temporary folder, never seen in training; the baselines still draw
from the training set). The test split's 10 groups give 45 dancers and 10 group vectors
for 72-channel features, so its covariances are rank-deficient and its Frechet distances are
dominated by a few channels that hardly vary among those groups (the floor, the train split
scored against it, is in the thousands). 120 groups (about 600 dancers) give distances that rank
methods as their kinetics differ: three 40-group sets of different seeds put one model at FID_g 76,
25 and 19 and GMR 22, 16 and 25 (checkpoints/README.md), more than models differ by. And GMR again on
``--subset-draws`` random subsets of the held-out groups of the test split's size (every method's groups
of the first seed against the real groups of the same tracks; for real dances, another such subset of
held-out groups against the first): what a test split of that size can and cannot tell apart.

Every method that samples (the model, its ablation and both baselines) is scored with ``--seeds``
sampling seeds (default 5, from ``--seed``): the tables give the mean and standard deviation over
them, the JSON every seed's figures, and a line under each table counts in how many seeds the
model beats each baseline on FID_k, GMR and BAS (seed by seed), since on a 10-group split one
seed's ranking can turn on noise. The floor and the posterior re-dance do not sample.

The training set, for the floor and both baselines, is the train split of ``--data`` plus those of
``--extra-train`` (the datasets a fine-tuning added), so that the baselines draw from everything the
model saw. Writes JSON and a markdown table. Usage:

    python benchmarks/quality.py --data data/synth [--extra-train DIR ...] [--checkpoint CKPT] [--seed 0] [--seeds 5]
        [--scale 5 10 100] [--scale-tracks 3] [--heldout-groups 120] [--heldout-seed 7] [--subset-draws 200]
        [--unison 0]
        --out benchmarks/results/quality.json --markdown benchmarks/results/quality.md
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.cli.main import unit_fraction
from troupe.constants import DEFAULT_UNISON
from troupe.data import gdance
from troupe.generate import beat_snap, bench
from troupe.generate.generator import DanceGenerator
from troupe.metrics import subset_gmr
from troupe.metrics.baselines import Baselines
from troupe.metrics.evaluate import (
    COLUMNS,
    Group,
    compare,
    seed_summary,
    seed_wins,
    sequence_groups,
    set_features,
)
from troupe.synth import dataset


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


def posterior_groups(gen: DanceGenerator, test, **options) -> list[Group]:
    """Each test group re-danced from the encoder's posterior of its own dance (:meth:`DanceGenerator.encode`)
    at its own start positions; ``options`` go to :meth:`DanceGenerator.generate`."""
    out = []
    for seq in test:
        latents = gen.encode(seq.smpl_poses, seq.root_trans, seq.music)
        dance = gen.generate(seq.music, dancers=seq.num_dancers, start=seq.root_trans[:, 0][:, [0, 2]],
                             latents=latents, **options)
        out.append(Group(seq.name, dance.joints, seq.fps, seq.music.beat_frames))
    return out


def heldout_set(data: str | list[str], groups: int, seed: int) -> list:
    """Every group (all splits) of a fresh synthetic dataset of ``groups`` groups made with ``seed``,
    which must differ from the seed that made ``data`` (a folder or several)."""
    for folder in [data] if isinstance(data, str) else data:
        info = Path(folder) / "synth_info.json"
        if info.is_file() and json.loads(info.read_text()).get("seed") == seed:
            raise SystemExit(f"--heldout-seed {seed} is the seed that made {folder}; pick another")
    with tempfile.TemporaryDirectory(prefix="troupe-heldout-") as tmp:
        root = dataset.write_dataset(Path(tmp) / "heldout", dataset.SynthConfig(groups=groups, seed=seed),
                                       progress=False)
        return [seq for split in dataset.SPLITS for seq in gdance.load_split(root, split, progress=False)]


def seeded_row(method: str, make, ref, seeds: list[int], keep: dict | None = None) -> dict:
    """A method scored once per sampling seed: ``make(seed)`` -> (groups, dancer-frames/s or None).
    The row's ``metrics`` are the means over the seeds; ``sd`` their standard deviations and
    ``per_seed`` every seed's figures. ``keep``, if given, gets the first seed's group features
    (g, 72) under the method's name."""
    per, rates = [], []
    for seed in seeds:
        groups, rate = make(seed)
        feats = set_features(groups, progress=False)
        if keep is not None and seed == seeds[0]:
            keep[method] = feats.group
        per.append(compare(feats, ref))
        if rate is not None:
            rates.append(rate)
    summary = seed_summary(per)
    row = {"method": method, "metrics": summary["mean"], "sd": summary["sd"], "seeds": list(seeds), "per_seed": per}
    if rates:
        row["dancer_frames_per_s"] = float(np.mean(rates))
    return row


def method_rows(gen: DanceGenerator, train, test, seeds: list[int], ablation: bool = True,
                keep: dict | None = None, **options):
    """The floor, the model (and, with ``ablation``, the model without beat snapping and sway) and
    both baselines plain and beat-snapped, each scored against ``test`` -> (rows, test features).
    Every method that samples (all but the floor and the posterior re-dance) is scored once per
    seed of ``seeds``; the model's row counts in how many seeds it beats each baseline. ``keep`` gets
    the model's and the baselines' group features of the first seed (:func:`seeded_row`). ``options`` go
    to the model's :meth:`DanceGenerator.generate` (e.g. ``unison=0.9``)."""
    ref = set_features(sequence_groups(test), scores=False, desc="reference", progress=False)
    floor = sequence_groups(train)
    rows = [{"method": "test data (floor: train vs test)", "metrics": compare(set_features(floor, progress=False), ref)}]
    model = seeded_row("troupe (shipped model)", lambda s: model_groups(gen, test, seed=s, **options), ref, seeds,
                       keep)
    rows.append(model)
    rows.append({"method": "troupe, encoder posterior (a perfect prior)",
                 "metrics": compare(set_features(posterior_groups(gen, test), progress=False), ref)})
    if gen.info.get("turn_plan") is not None:  # what the turn plan changes: the decoder's own heading instead
        rows.append(seeded_row("troupe, no turn plan (--no-turns)",
                               lambda s: model_groups(gen, test, seed=s, turns=False, **options), ref, seeds))
    if ablation:
        rows.append(seeded_row("troupe, no beat snap, no sway",
                               lambda s: model_groups(gen, test, seed=s, beat_snap=False, sway=False, **options),
                               ref, seeds))
    model["beats"] = {}
    for kind, label in (("random", "random training clips"), ("retrieval", "music-nearest retrieval")):
        for snap in (False, True):
            name = label + (", beat-snapped" if snap else "")
            row = seeded_row(name, lambda s: (baseline_groups(kind, train, test, s, snap=snap), None), ref, seeds,
                             keep)
            model["beats"][name] = seed_wins(model["per_seed"], row["per_seed"])
            rows.append(row)
    return rows, ref


def wins_line(rows: list[dict], keys=("fid_k", "gmr", "bas")) -> str:
    """A sentence on how often the model row beats each baseline, seed by seed."""
    model = next(r for r in rows if "beats" in r)
    n = len(model["seeds"])
    heads = {k: h for k, h, _ in COLUMNS}
    parts = [f"{name}: " + ", ".join(f"{heads[k]} {wins[k]}" for k in keys) for name, wins in model["beats"].items()]
    return f"Seeds (of {n}) in which the model beats each baseline: " + "; ".join(parts) + ".\n"


def subset_summary(keep: dict, reference: np.ndarray, size: int, draws: int, seed: int) -> dict:
    """:func:`troupe.metrics.group.subset_gmr` of the kept methods -> each one's median and quartiles, and the
    fraction of subsets in which the model ("troupe (shipped model)") beats each baseline."""
    gmr = subset_gmr(keep, reference, size, draws, seed)
    model = gmr.pop("troupe (shipped model)")
    out = {"size": size, "draws": draws, "seed": seed,
           "gmr": {"troupe (shipped model)": _quartiles(model)} | {k: _quartiles(v) for k, v in gmr.items()},
           "model_beats": {k: float(np.mean(model < v)) for k, v in gmr.items() if k != "real"}}
    return out


def _quartiles(x: np.ndarray) -> dict[str, float]:
    p25, median, p75 = np.percentile(x, [25, 50, 75])
    return {"median": float(median), "p25": float(p25), "p75": float(p75)}


def subset_markdown(summary: dict, seed: int) -> str:
    """The subset figures as a sentence and a table."""
    n, d = summary["size"], summary["draws"]
    lines = [f"{d} random subsets of {n} groups (the test split's size) of the held-out set: each method's groups "
             f"(seed {seed}) scored against the real groups of the same tracks, and for real dances another {n} "
             "held-out groups against those.\n",
             "| method | GMR, median | 25th percentile | 75th percentile |", "|---|---|---|---|"]
    for name, q in summary["gmr"].items():
        label = f"real dances (another {n} held-out groups)" if name == "real" else name
        lines.append(f"| {label} | {_number(q['median'])} | {_number(q['p25'])} | {_number(q['p75'])} |")
    beats = "; ".join(f"{k} {100 * v:.0f} %" for k, v in summary["model_beats"].items())
    return "\n".join(lines) + f"\n\nSubsets in which the model's GMR beats each baseline's: {beats}.\n"


def _number(v: float) -> str:
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def markdown(rows: list[dict]) -> str:
    """The rows as a markdown table; a sampled method's cells are its mean ± standard deviation over
    seeds (the mean alone where the seeds agree)."""
    keys = [(k, h) for k, h, _ in COLUMNS]
    head = "| method | " + " | ".join(h for _, h in keys) + " |"
    lines = [head, "|" + "---|" * (len(keys) + 1)]
    for row in rows:
        cells = []
        for k, _ in keys:
            v, sd = row["metrics"].get(k), row.get("sd", {}).get(k)
            if v is None or not np.isfinite(v):
                cells.append("-")
                continue
            cell = _number(v)
            if sd is not None and np.isfinite(sd) and sd > 1e-9 * max(1.0, abs(v)):  # else the seeds agree
                cell += f" ± {sd:.0f}" if sd >= 10 else f" ± {sd:.2g}"
            cells.append(cell)
        lines.append(f"| {row['method']} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--data", default="data/synth")
    parser.add_argument("--extra-train", nargs="+", default=[], metavar="DIR",
                        help="more datasets the model was trained on (e.g. a fine-tuning's): their train splits "
                             "join the floor's and the baselines' training set, so the baselines draw from "
                             "everything the model saw")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped model")
    parser.add_argument("--scale", nargs="+", type=int, default=[5, 10, 100], metavar="N",
                        help="dancer counts of the scale rows (default 5 10 100)")
    parser.add_argument("--scale-tracks", type=int, default=3, help="test tracks used for the scale rows")
    parser.add_argument("--seed", type=int, default=0, help="first sampling seed (default 0)")
    parser.add_argument("--seeds", type=int, default=5,
                        help="sampling seeds per method: --seed, --seed + 1, ... (default 5); the scale rows use --seed")
    parser.add_argument("--heldout-groups", type=int, default=120,
                        help="groups of the held-out synthetic set (default 120; 0 leaves that table out)")
    parser.add_argument("--heldout-seed", type=int, default=7, help="seed of the held-out set (default 7)")
    parser.add_argument("--subset-draws", type=int, default=200,
                        help="random test-sized subsets of the held-out set on which GMR is also scored (default 200; "
                             "0 leaves them out)")
    parser.add_argument("--unison", type=unit_fraction, default=DEFAULT_UNISON,
                        help=f"the model's --unison (default {DEFAULT_UNISON:g})")
    parser.add_argument("--out", default="benchmarks/results/quality.json")
    parser.add_argument("--markdown", default="benchmarks/results/quality.md")
    args = parser.parse_args()
    if args.seeds < 1:
        parser.error("--seeds must be at least 1")
    if args.subset_draws < 0:
        parser.error("--subset-draws must be 0 or more")

    train_dirs = [args.data, *args.extra_train]
    train = [seq for folder in train_dirs for seq in gdance.load_split(folder, "train", progress=False)]
    test = gdance.load_split(args.data, "test", progress=False)
    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    seeds = list(range(args.seed, args.seed + args.seeds))
    options = {"unison": args.unison}
    rows, ref = method_rows(gen, train, test, seeds, **options)
    scale_rows = []
    for n in args.scale:
        dances, rate = model_groups(gen, test[: args.scale_tracks], dancers=n, seed=args.seed, **options)
        scale_rows.append({"method": f"troupe, {n} dancers", "dancers": n,
                           "metrics": compare(set_features(dances, progress=False), ref),
                           "dancer_frames_per_s": rate})
    heldout_rows, subsets = [], None
    if args.heldout_groups > 0:
        heldout = heldout_set(train_dirs, args.heldout_groups, args.heldout_seed)
        keep = {}
        heldout_rows, heldout_ref = method_rows(gen, train, heldout, seeds, ablation=False, keep=keep, **options)
        if args.subset_draws > 0 and 2 * len(test) <= len(heldout):
            subsets = subset_summary(keep, heldout_ref.group, len(test), args.subset_draws, args.seed)
    result = {"benchmark": "quality", "troupe_version": __version__, "data": args.data, "extra_train": args.extra_train,
              "checkpoint": gen.checkpoint_name, "unison": args.unison, "test_groups": len(test),
              "train_groups": len(train), "seeds": seeds,
              "rows": rows, "scale": scale_rows,
              "heldout": {"groups": args.heldout_groups, "seed": args.heldout_seed, "rows": heldout_rows,
                          "test_sized_subsets": subsets}}
    source = " + ".join(f"{d} train" for d in train_dirs)
    table = (f"Training set of the floor and the baselines: {source} ({len(train)} groups).\n\n"
             f"Sampled methods: mean ± standard deviation over seeds {seeds[0]}-{seeds[-1]}; the model at "
             f"--unison {args.unison:g}.\n\n"
             "## Quality on the synthetic test split\n\n" + markdown(rows) + "\n" + wins_line(rows)
             + "\n## Scale (model only, first {} test tracks)\n\n".format(args.scale_tracks) + markdown(scale_rows))
    if heldout_rows:
        table += ("\n## Held-out synthetic set ({} groups, seed {}, all splits)\n\n".format(
            args.heldout_groups, args.heldout_seed) + markdown(heldout_rows) + "\n" + wins_line(heldout_rows))
    if subsets:
        table += "\n## GMR on test-sized subsets of the held-out set\n\n" + subset_markdown(subsets, args.seed)
    bench.write_json(args.out, result)
    bench.write_text(args.markdown, table)
    print(table)


if __name__ == "__main__":
    main()
