"""Benchmark: do generated dances recombine their motion database, or replay it? (the copy measure)

The copy measure of :mod:`troupe.metrics.copying`: for every 0.5-s window of a dance, its nearest window of
the database; a copied run is a chain of consecutive windows whose nearest windows follow one database clip
(one dancer of one group) frame by frame. Reported, each against the train split of ``--database-data``
(the database a motion-matching engine draws from, in troupe's AIOZ-GDance layout):

- ``generated``: the dancers of the ``--generated`` choreography files (``.npz``, all together and file by
  file);
- ``chance``: the real dances of ``--heldout`` (every split of another dataset, none of whose dances is in
  the database), whose nearest windows also chain now and then by chance: the level a dance that does not
  copy sits at.

A copier shows runs far longer than chance's and a share of its windows in runs of ``--long-s`` seconds or
more; a recombining engine shows runs about as long as its clips. ``--max-ref-dancers`` and
``--max-heldout-dancers`` draw that many dancers at random (``--seed``) to bound the time (the search is
exact, windows x database windows x 420 multiply-adds). Writes JSON with the machine and the wall time.
Usage:

    python benchmarks/copying.py --database-data DIR --heldout DIR [--generated NPZ ...]
        [--max-ref-dancers N] [--max-heldout-dancers N] [--seed 0] [--long-s 1.0]
        [--window-s 0.5] [--hop-frames 3] [--tolerance-frames 2] --out benchmarks/results/copying.json
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.constants import FPS
from troupe.data import gdance
from troupe.generate import bench
from troupe.metrics import copying
from troupe.outputs.choreography import Choreography
from troupe.synth.dataset import SPLITS, split_file


def dataset_joints(root: str, splits: tuple[str, ...]) -> tuple[list[np.ndarray], list[str]]:
    """World joints (n, t, 24, 3) m at :data:`FPS` of every group of ``splits`` of a dataset folder (the
    splits it has), with the groups' names."""
    seqs = [seq for split in splits if split_file(Path(root), split).is_file()
            for seq in gdance.load_split(root, split, progress=False)]
    if not seqs:
        raise SystemExit(f"{root} has no groups in its {'/'.join(splits)} split files")
    return [seq.joints() for seq in seqs], [seq.name for seq in seqs]


def database_clips(path: str) -> tuple[list[np.ndarray], list[str]]:
    """World joints (1, t, 24, 3) of every clip of a motion database file (``troupe data index``), with the
    clips' source groups: the reference when only some dancers of a split were indexed."""
    from troupe import skeleton

    with np.load(path, allow_pickle=False) as f:
        poses, root, starts, names = f["poses"].astype(np.float32), f["root"], f["clip_start"], f["clip_names"]
    clips = [skeleton.smpl_to_joints(poses[None, a:b], root[None, a:b]) for a, b in zip(starts[:-1], starts[1:])]
    return clips, [str(n).split("#")[0] for n in names]


def cap_dancers(groups: list[np.ndarray], cap: int | None, rng: np.random.Generator) -> list[np.ndarray]:
    """At most ``cap`` dancers of ``groups`` (each (n, t, 24, 3)), drawn at random, each group keeping the
    drawn ones in their order; groups left without a dancer are dropped."""
    total = sum(len(g) for g in groups)
    if cap is None or cap >= total:
        return groups
    keep = np.zeros(total, bool)
    keep[rng.choice(total, size=cap, replace=False)] = True
    out, seen = [], 0
    for g in groups:
        mine = keep[seen:seen + len(g)]
        seen += len(g)
        if mine.any():
            out.append(g[mine])
    return out


def check_heldout(database: str, heldout: str, db_names: list[str], ho_names: list[str]) -> None:
    """Exit if the held-out set may hold dances of the database: the same folder, a synthetic set made with
    the same seed, or (for data that is not synthetic) a group name of both."""
    if Path(database).resolve() == Path(heldout).resolve():
        raise SystemExit("--heldout is the database's folder; give a dataset whose dances are not in it")
    infos = [Path(d) / "synth_info.json" for d in (database, heldout)]
    if all(p.is_file() for p in infos):
        seeds = [json.loads(p.read_text()).get("seed") for p in infos]
        if seeds[0] == seeds[1]:
            raise SystemExit(f"--heldout was made with the database's seed ({seeds[0]}); make it with another")
        return  # synthetic sets of different seeds may share names, never dances
    shared = sorted(set(db_names) & set(ho_names))
    if shared:
        raise SystemExit(f"--heldout shares {len(shared)} group(s) with the database, e.g. {shared[0]}")


def dancers_and_seconds(groups: list[np.ndarray], fps: int) -> dict:
    return {"groups": len(groups), "dancers": int(sum(len(g) for g in groups)),
            "dancer_seconds": float(sum(g.shape[0] * g.shape[1] for g in groups) / fps)}


def _line(name: str, r: dict) -> str:
    return (f"{name:<28} {r['windows']:>8} {r['share_chained']:>8.3f} {r['run_s_median']:>7.2f} "
            f"{r['run_s_p90']:>7.2f} {r['run_s_p95']:>7.2f} {r['run_s_max']:>7.2f} {r['share_in_long_runs']:>8.3f}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--database-data", required=True, metavar="DIR",
                        help="dataset whose train split is the motion database")
    parser.add_argument("--database", metavar="DB.npz",
                        help="a motion database file of that dataset: its clips are the reference (default: every "
                             "dancer of the train split)")
    parser.add_argument("--heldout", required=True, metavar="DIR",
                        help="another dataset (every split): real dances not in the database, the chance level")
    parser.add_argument("--generated", nargs="*", default=[], metavar="NPZ", help="choreography files to measure")
    parser.add_argument("--max-ref-dancers", type=int, default=None, metavar="N",
                        help="database dancers to use at most, drawn at random (default: all)")
    parser.add_argument("--max-heldout-dancers", type=int, default=None, metavar="N",
                        help="held-out dancers to use at most, drawn at random (default: all)")
    parser.add_argument("--seed", type=int, default=0, help="seed of those draws (default 0)")
    parser.add_argument("--window-s", type=float, default=copying.WINDOW_S)
    parser.add_argument("--hop-frames", type=int, default=copying.default_hop(FPS))
    parser.add_argument("--tolerance-frames", type=int, default=copying.TOLERANCE_FRAMES)
    parser.add_argument("--long-s", type=float, default=1.0,
                        help="runs at least this long (s) count as long (share_in_long_runs; default 1.0)")
    parser.add_argument("--out", default="benchmarks/results/copying.json")
    args = parser.parse_args()
    for flag in ("max_ref_dancers", "max_heldout_dancers"):
        if getattr(args, flag) is not None and getattr(args, flag) < 1:
            parser.error(f"--{flag.replace('_', '-')} must be at least 1")
    if args.hop_frames < 1 or args.tolerance_frames < 0 or args.window_s <= 0:
        parser.error("need --hop-frames >= 1, --tolerance-frames >= 0 and --window-s > 0")

    start = time.perf_counter()
    rng = np.random.default_rng(args.seed)
    database, db_names = (database_clips(args.database) if args.database
                          else dataset_joints(args.database_data, ("train",)))
    heldout, ho_names = dataset_joints(args.heldout, SPLITS)
    check_heldout(args.database_data, args.heldout, db_names, ho_names)
    database = cap_dancers(database, args.max_ref_dancers, rng)
    heldout = cap_dancers(heldout, args.max_heldout_dancers, rng)
    generated = {}
    for path in args.generated:
        dance = Choreography.load(path)
        if dance.fps != FPS:
            raise SystemExit(f"{path} is at {dance.fps} fps; the database is at {FPS}")
        generated[str(path)] = dance.joints
    loaded = time.perf_counter()
    options = {"fps": FPS, "window_s": args.window_s, "hop_frames": args.hop_frames,
               "tolerance_frames": args.tolerance_frames, "long_s": args.long_s}
    chance = copying.copy_report(heldout, database, **options)
    result = {"benchmark": "copying", "troupe_version": __version__, "machine": bench.machine_info(),
              "settings": options, "seed": args.seed,
              "database": {"data": args.database_data, "split": "train", "file": args.database,
                           **dancers_and_seconds(database, FPS)},
              "heldout": {"data": args.heldout, "splits": list(SPLITS), **dancers_and_seconds(heldout, FPS)},
              "chance": chance, "generated": None, "per_file": {}}
    if generated:
        result["generated"] = {"files": list(generated), **dancers_and_seconds(list(generated.values()), FPS),
                               **copying.copy_report(list(generated.values()), database, **options)}
        if len(generated) > 1:
            result["per_file"] = {k: copying.copy_report([v], database, **options) for k, v in generated.items()}
    result["load_s"] = round(loaded - start, 2)
    result["wall_s"] = round(time.perf_counter() - start, 2)
    bench.write_json(args.out, result)
    print(f"database: {result['database']['dancers']} dancers, {chance['reference_windows']} windows; "
          f"held-out: {result['heldout']['dancers']} dancers")
    print(f"{'':<28} {'windows':>8} {'chained':>8} {'median':>7} {'p90':>7} {'p95':>7} {'max':>7} "
          f"{'>=' + format(args.long_s, 'g') + ' s':>8}")
    print(_line("chance (held-out real)", chance))
    if result["generated"]:
        print(_line("generated (all files)", result["generated"]))
    for name, r in result["per_file"].items():
        print(_line(Path(name).name[:28], r))
    print(f"wall {result['wall_s']} s -> {args.out}")


if __name__ == "__main__":
    main()
