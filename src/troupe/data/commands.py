"""``troupe data ...``: making and inspecting datasets."""

from __future__ import annotations

import argparse

from troupe.cli import positive_int, seconds


def cmd_data_synth(args: argparse.Namespace) -> None:
    from troupe.data.synthetic import SynthConfig, write_dataset

    cfg = SynthConfig(groups=args.groups, seed=args.seed, duration_s=args.duration,
                      min_dancers=args.min_dancers, max_dancers=args.max_dancers)
    out = write_dataset(args.out, cfg, overwrite=args.overwrite, progress=not args.quiet)
    print(f"wrote {cfg.groups} groups to {out}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe data`` and its subcommands."""
    data = sub.add_parser("data", help="make or inspect datasets")
    data_sub = data.add_subparsers(dest="data_command", required=True, metavar="DATA_COMMAND")
    synth = data_sub.add_parser("synth", help="write a synthetic group-dance dataset in the AIOZ-GDance layout")
    synth.add_argument("--out", required=True, help="dataset folder to create")
    synth.add_argument("--groups", type=positive_int, default=100, help="number of groups (default 100)")
    synth.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    synth.add_argument("--duration", type=seconds, default=20.0, help="seconds per group (default 20)")
    synth.add_argument("--min-dancers", type=positive_int, default=2, help="fewest dancers per group (default 2)")
    synth.add_argument("--max-dancers", type=positive_int, default=8, help="most dancers per group (default 8)")
    synth.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(func=cmd_data_synth)
