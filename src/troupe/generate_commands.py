"""``troupe generate``: music -> a group dance (.npz) for any number of dancers."""

from __future__ import annotations

import argparse
import time

from troupe.cli import positive_int, seconds


def cmd_generate(args: argparse.Namespace) -> None:
    from troupe.fileio import check_output_path
    from troupe.generate import DanceGenerator
    from troupe.start_positions import load_start_file

    check_output_path(args.out, overwrite=args.overwrite)  # fail before the long work, not after
    start = load_start_file(args.start, args.dancers) if args.start else None
    t0 = time.perf_counter()
    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    dance = gen.generate(args.music, dancers=args.dancers, seed=args.seed, duration=args.duration,
                         formation_name=args.formation, start=start, batch=args.batch, progress=not args.quiet)
    dance.save(args.out, overwrite=args.overwrite)
    print(f"wrote {args.out}: {dance.num_dancers} dancers, {dance.duration_s:.1f} s "
          f"({time.perf_counter() - t0:.1f} s)")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe generate``."""
    from troupe.start_positions import FORMATIONS

    p = sub.add_parser("generate", help="generate a group dance for a music file")
    p.add_argument("music", metavar="MUSIC", help="audio file (wav, mp3, ogg, flac)")
    p.add_argument("--dancers", type=positive_int, required=True, help="number of dancers")
    p.add_argument("--out", required=True, help="choreography file to write (.npz)")
    p.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    p.add_argument("--seed", type=int, default=0, help="random seed; the same seed gives the same dance")
    p.add_argument("--duration", type=seconds, help="seconds of music to dance to (default: all)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--formation", choices=FORMATIONS,
                       help="start formation (default: sampled from the training data's start positions)")
    where.add_argument("--start", metavar="FILE.json", help="start positions: a JSON list of [x, z] metres")
    p.add_argument("--batch", type=positive_int, default=64, help="dancers decoded at once (default 64)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_generate)
