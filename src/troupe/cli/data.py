"""``troupe data ...``: making and inspecting datasets."""

from __future__ import annotations

import argparse

from troupe.cli.main import positive_int, seconds, seed

RIG_CHOICES = "auto|cmu|mixamo|generic|smpl|FILE.json"


def dancer_range(text: str) -> tuple[int, int]:
    """argparse type: "N" or "LO-HI" dancers per group, 1 <= LO <= HI <= 64."""
    parts = text.split("-")
    try:
        lo, hi = (int(parts[0]), int(parts[-1])) if len(parts) in (1, 2) else (0, 0)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or LO-HI dancers, got {text!r}") from None
    if not 1 <= lo <= hi <= 64:
        raise argparse.ArgumentTypeError(f"need 1 <= LO <= HI <= 64 dancers, got {text!r}")
    return lo, hi


def tempo_change(text: str) -> float:
    """argparse type: a fraction in [0, 1)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a fraction such as 0.15, got {text!r}") from None
    if not 0.0 <= value < 1.0:
        raise argparse.ArgumentTypeError(f"must be in [0, 1), got {text}")
    return value


def cmd_data_synth(args: argparse.Namespace) -> None:
    from troupe.fileio import check_output_folder

    check_output_folder(args.out, args.overwrite)  # before the imports: they take seconds
    from troupe.synth.dataset import SynthConfig, write_dataset

    cfg = SynthConfig(groups=args.groups, seed=args.seed, duration_s=args.duration,
                      min_dancers=args.min_dancers, max_dancers=args.max_dancers)
    out = write_dataset(args.out, cfg, overwrite=args.overwrite, progress=not args.quiet)
    print(f"wrote {cfg.groups} groups to {out}")


def cmd_data_build(args: argparse.Namespace) -> None:
    from troupe.synth.build import BuildConfig, build_dataset

    cfg = BuildConfig(groups=args.groups, seed=args.seed, min_dancers=args.dancers[0], max_dancers=args.dancers[1],
                      max_tempo_change=args.max_tempo_change, rig=args.rig, up=args.up, fps=args.fps)
    out = build_dataset(args.motion, args.music, args.out, cfg, overwrite=args.overwrite, progress=not args.quiet,
                        workers=args.workers)
    print(f"wrote a dataset built from {args.motion} and {args.music} to {out}")


def cmd_data_index(args: argparse.Namespace) -> None:
    import logging

    from troupe.fileio import check_output_path

    check_output_path(args.out, overwrite=args.overwrite, suffixes=(".npz",))  # before torch loads
    from troupe.data.gdance import load_split
    from troupe.generate.motion_db import build_database
    from troupe.train.checkpoint import load_checkpoint, shipped_checkpoint

    ckpt = args.checkpoint or str(shipped_checkpoint())
    model, _, _ = load_checkpoint(ckpt)
    logging.getLogger(__name__).info("reading the %s split of %s", args.split, args.dataset)
    sequences = load_split(args.dataset, args.split, fps=model.cfg.fps, progress=not args.quiet)
    if args.max_groups:
        sequences = sequences[:args.max_groups]
    out = build_database(sequences, model.eval(), args.out, per_group=args.dancers_per_group,
                         source=f"{args.dataset} ({args.split} split, {len(sequences)} groups)",
                         checkpoint=ckpt.rsplit("/", 1)[-1], overwrite=args.overwrite, progress=not args.quiet)
    print(f"wrote {out}: {len(sequences)} groups x up to {args.dancers_per_group} dancers of {args.dataset}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe data`` and its subcommands."""
    data = sub.add_parser("data", help="make or inspect datasets")
    data_sub = data.add_subparsers(dest="data_command", required=True, metavar="DATA_COMMAND")
    synth = data_sub.add_parser("synth", help="write a synthetic group-dance dataset in the AIOZ-GDance layout")
    synth.add_argument("--out", required=True, help="dataset folder to create")
    synth.add_argument("--groups", type=positive_int, default=100, help="number of groups (default 100)")
    synth.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    synth.add_argument("--duration", type=seconds, default=20.0, help="seconds per group (default 20)")
    synth.add_argument("--min-dancers", type=positive_int, default=2, help="fewest dancers per group (default 2)")
    synth.add_argument("--max-dancers", type=positive_int, default=8, help="most dancers per group (default 8)")
    synth.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    synth.add_argument("--quiet", action="store_true", help="no progress bar")
    synth.set_defaults(func=cmd_data_synth)

    build = data_sub.add_parser(
        "build", help="build a group-dance dataset (AIOZ-GDance layout) from your BVH mocap and music",
        description="Retarget BVH clips onto SMPL, time-warp them so their kinematic beats fall on the music's "
                    "beats, and assemble groups in formations.")
    build.add_argument("--motion", required=True, help="folder of .bvh clips (searched recursively)")
    build.add_argument("--music", required=True, help="folder of music files (.wav, .mp3, .ogg, .flac)")
    build.add_argument("--out", required=True, help="dataset folder to create")
    build.add_argument("--dancers", type=dancer_range, default=(2, 5), metavar="LO-HI",
                       help="dancers per group, N or LO-HI (default 2-5)")
    build.add_argument("--groups", type=positive_int, default=50, help="number of groups (default 50)")
    build.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    build.add_argument("--max-tempo-change", type=tempo_change, default=0.15, metavar="FRACTION",
                       help="largest local speed-up or slow-down of a clip (default 0.15)")
    build.add_argument("--rig", default="auto", metavar=RIG_CHOICES,
                       help="joint-name map of the BVH skeleton (default auto: detected from the joint names)")
    build.add_argument("--up", default="auto", choices=("auto", "y", "z"), help="up axis of the BVH (default auto)")
    build.add_argument("--fps", type=positive_int, default=30, help="frame rate of the dataset (default 30)")
    build.add_argument("--workers", type=positive_int, help="processes for music features (default min(4, CPUs))")
    build.add_argument("--overwrite", action="store_true", help="replace an existing dataset folder")
    build.add_argument("--quiet", action="store_true", help="no progress bar")
    build.set_defaults(func=cmd_data_build)

    index = data_sub.add_parser(
        "index", help="index a dataset's motion into a database for troupe generate --engine match",
        description="Cut a dataset split's dancers into clips, describe them by the checkpoint's phase "
                    "features, their music and their poses, and write the database (.npz, read without running "
                    "anything from it).")
    index.add_argument("dataset", metavar="DATASET", help="dataset folder in the AIOZ-GDance layout "
                       "(troupe data synth or troupe data build output)")
    index.add_argument("--checkpoint", help="model whose encoder describes the clips (default: the shipped "
                       "model); generate with the same checkpoint")
    index.add_argument("--out", required=True, metavar="DB.npz", help="database file to write")
    index.add_argument("--split", default="train", choices=("train", "val", "test"),
                       help="which split to index (default train)")
    index.add_argument("--dancers-per-group", type=positive_int, default=1, metavar="K",
                       help="dancers of each group taken as clips (default 1: a group's dancers often dance alike)")
    index.add_argument("--max-groups", type=positive_int, help="index only the first G groups of the split")
    index.add_argument("--overwrite", action="store_true", help="replace an existing database file")
    index.add_argument("--quiet", action="store_true", help="no progress bar")
    index.set_defaults(func=cmd_data_index)
