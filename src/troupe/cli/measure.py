"""``troupe evaluate`` (the field's metrics, :mod:`troupe.metrics.evaluate`) and ``troupe bench`` (generation
speed, :mod:`troupe.generate.bench`): the commands that measure. Importing this module imports neither."""

from __future__ import annotations

import argparse

from troupe.cli.main import positive_int, seconds


def cmd_evaluate(args: argparse.Namespace) -> None:
    import json
    import logging

    from troupe.fileio import atomic_path, check_output_path

    if args.out:
        check_output_path(args.out, overwrite=args.overwrite, suffixes=(".json",))
    from troupe.metrics.evaluate import evaluate, format_table, to_json

    result = evaluate(args.generated, args.reference, split=args.split, generated_split=args.generated_split,
                      floor=not args.no_floor, published_bug=args.published_bug, progress=not args.quiet)
    print(format_table(result))
    for note in result.notes:  # after the table, whose "-" and figures they explain
        logging.getLogger("troupe").warning("note: %s", note)
    if args.out:
        with atomic_path(args.out, overwrite=args.overwrite) as tmp:
            tmp.write_text(json.dumps(to_json(result), indent=2) + "\n")
        print(f"wrote {args.out}")


def cmd_bench(args: argparse.Namespace) -> None:
    import logging

    from troupe.fileio import check_output_path

    if args.out:
        check_output_path(args.out, overwrite=args.overwrite, suffixes=(".json",))
    from troupe.generate.bench import run, write_json

    model = None
    if args.preset:
        import torch

        from troupe.config import preset
        from troupe.model.pdvae import PDVAE

        torch.manual_seed(0)
        model = PDVAE(preset(args.preset).model)
    precisions = ("fp32", "bf16") if args.precision == "both" else (args.precision,)
    log = logging.getLogger("troupe.generate")  # each timed generation's stage lines: one line says it all
    logging.getLogger(__name__).info("measuring the matmul peaks, then timing generation (%s; %s dancers x %g s)",
                                     ", ".join(precisions), ", ".join(map(str, args.dancers)), args.seconds)
    level = log.level
    log.setLevel(logging.WARNING)
    try:
        result = run(args.checkpoint, tuple(args.dancers), args.seconds, precisions, model=model)
    finally:
        log.setLevel(level)
    peaks = ", ".join(f"{k} {v} GFLOP/s" for k, v in result["matmul_peak_gflops"].items())
    sustained = ", ".join(f"{k} {v}" for k, v in result["matmul_sustained_gflops"].items())
    print(f"matmul peak on this machine: {peaks} (best single product); sustained over 2 s: {sustained}")
    if "bf16" in precisions and not result["machine"]["bf16_native"]:
        print("bf16 not timed: this CPU has no native bf16 (AVX512-BF16 or AMX); oneDNN's emulation is slower than fp32")
    print(f"--precision auto takes {result['auto_precision']['choice']} here: {result['auto_precision']['reason']}")
    for r in result["results"]:
        print(f"{r['precision']:>5} {r['dancers']:>6} dancers x {r['seconds']:g} s: {r['wall_s']:.2f} s, "
              f"{r['dancer_frames_per_s']:.0f} dancer-frames/s; model {100 * r['model_share_of_wall']:.0f} % of the "
              f"time at {r['model_gflops']:.0f} GFLOP/s ({100 * r['fraction_of_peak']:.0f} % of the {r['precision']} "
              f"peak, {100 * r['fraction_of_sustained_peak']:.0f} % of the sustained one)")
    if args.out:
        write_json(args.out, result)
        print(f"wrote {args.out}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe evaluate`` and ``troupe bench``."""
    splits = ("train", "val", "test")
    p = sub.add_parser("evaluate", help="score generated dances with the field's metrics against a dataset")
    p.add_argument("generated", metavar="GENERATED",
                   help="a choreography .npz file, a folder of them, or a dataset folder (its --generated-split is "
                        "scored); notes after the table say where a figure means little (too few dancers or groups "
                        "for a Frechet distance, a metric left out and why)")
    p.add_argument("--reference", required=True, metavar="DATASET_DIR", help="real dataset in the AIOZ-GDance layout")
    p.add_argument("--out", metavar="METRICS.json", help="also write the metrics as JSON")
    p.add_argument("--split", default="test", choices=splits, help="reference split to compare with (default test)")
    p.add_argument("--generated-split", default="test", choices=splits,
                   help="when GENERATED is a dataset: the split scored as generated (default test)")
    p.add_argument("--published-bug", action="store_true",
                   help="reproduce the published evaluation code's acceleration bug and 1/120 s frame time")
    p.add_argument("--no-floor", action="store_true", help="skip scoring the reference's train split (the floor)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing --out file")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser("bench", help="generation speed on this machine against its matmul peak")
    p.add_argument("--out", metavar="BENCH.json", help="JSON file to write")
    p.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    p.add_argument("--dancers", nargs="+", type=positive_int, default=[1, 10, 100], help="dancer counts")
    p.add_argument("--seconds", type=seconds, default=10.0, help="seconds of music per run (default 10)")
    p.add_argument("--precision", choices=("auto", "fp32", "bf16", "both"), default="both",
                   help="precision(s) to time (default both: fp32, then bf16 where the CPU has it; auto: what "
                        "generate's --precision auto takes here, which bench also prints)")
    p.add_argument("--preset", choices=("tiny", "paper"),
                   help="time this preset with random weights instead of a checkpoint")
    p.add_argument("--overwrite", action="store_true", help="replace an existing JSON file")
    p.add_argument("--quiet", action="store_true", help="only the results: no line before the timings")
    p.set_defaults(func=cmd_bench)
