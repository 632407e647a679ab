"""``troupe train``: train PDVAE on a dataset in the AIOZ-GDance layout."""

from __future__ import annotations

import argparse
import dataclasses

from troupe.cli.main import non_negative_float, positive_float, positive_int, seed


def _devices(text: str) -> str | int:
    return text if text == "auto" or "," in text else positive_int(text)


def cmd_train(args: argparse.Namespace) -> None:
    from pathlib import Path

    from troupe.fileio import check_can_create

    check_can_create(Path(args.out) / "config.json", parents=True)  # made if missing; before Lightning loads
    from troupe.config import override, preset
    from troupe.errors import TroupeError
    from troupe.train.trainer import is_primary_process, load_run_config, train

    cfg = load_run_config(args.out) if args.resume else None
    cfg = cfg or preset(args.preset)  # a resumed run keeps its own settings (steps, lr, ...) unless given
    optim = {k: v for k, v in (("max_steps", args.max_steps), ("batch_size", args.batch_size), ("lr", args.lr),
                                ("val_every", args.val_every), ("num_workers", args.workers),
                                ("grad_clip", args.grad_clip), ("max_nonfinite_steps", args.max_bad_steps))
             if v is not None}
    cfg = cfg.replace(optim=dataclasses.replace(cfg.optim, **optim), seed=args.seed)
    fixed = [a for a in args.set if not a.strip().startswith("optim.")]
    if args.resume and fixed:
        raise TroupeError(f"--resume keeps the run's own model, loss and data settings; only optim.* may be set "
                          f"(got {fixed[0]})")
    cfg = override(cfg, args.set)
    result = train(args.data, args.out, cfg, resume=args.resume, overwrite=args.overwrite, init=args.init,
                   devices=args.devices,
                   num_nodes=args.num_nodes, strategy=args.strategy, accelerator=args.accelerator,
                   precision=args.precision, progress=not args.quiet)
    if not is_primary_process():  # DDP's extra processes finish the same run: one report is enough
        return
    s = result.summary
    print(f"trained {s['steps']} steps: val reconstruction {s['val_rec']:.4f}, joint error "
          f"{100 * s['val_joint_error_m']:.1f} cm, {s['active_channels']}/{s['phase_channels']} active phase channels")
    print(f"checkpoints in {result.run_dir / 'checkpoints'} (best.ckpt, last.ckpt); curves in "
          f"{result.run_dir / 'metrics.csv'}")


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe train``."""
    from troupe.config import PRESETS

    p = sub.add_parser("train", help="train PDVAE on a dataset (AIOZ-GDance layout)")
    p.add_argument("--data", required=True, help="dataset folder (train and val splits are used)")
    p.add_argument("--out", required=True, help="run folder for checkpoints, config and curves")
    p.add_argument("--preset", default="tiny", choices=PRESETS, help="model size (default tiny; paper = the paper's)")
    p.add_argument("--max-steps", type=positive_int, help="training steps (default: the preset's)")
    p.add_argument("--batch-size", type=positive_int, help="windows per batch per device (default: the preset's)")
    p.add_argument("--lr", type=positive_float, help="Adam learning rate (default: the preset's)")
    p.add_argument("--grad-clip", type=non_negative_float, metavar="NORM",
                   help="clip the gradient norm to NORM; 0 turns clipping off (default 1.0)")
    p.add_argument("--max-bad-steps", type=int, metavar="K",
                   help="stop when more than K steps had a NaN or inf loss (they are skipped; default 20)")
    p.add_argument("--val-every", type=positive_int, help="validate and checkpoint every K steps")
    p.add_argument("--workers", type=int, help="data-loading worker processes (default 0)")
    p.add_argument("--seed", type=seed, default=0, help="random seed (default 0)")
    p.add_argument("--resume", action="store_true", help="continue the run in --out from its last checkpoint")
    p.add_argument("--overwrite", action="store_true", help="start over in a run folder that holds a run")
    p.add_argument("--init", metavar="CKPT",
                   help="start from this checkpoint's weights and normalisers (fine-tuning; parts the preset adds "
                        "keep their initialisation); the optimizer and step count start afresh")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.FIELD=VALUE",
                   help="set any field of the run's configuration (sections model, loss, data, optim; see "
                        "troupe/config.py), e.g. --set loss.kl=5e-3; repeatable; applied after the options above")
    p.add_argument("--precision", default="32-true",
                   help="Lightning precision: 32-true (default), bf16-mixed, 16-mixed")
    p.add_argument("--accelerator", default="auto", help="Lightning accelerator: auto, cpu, gpu (default auto)")
    p.add_argument("--devices", type=_devices, default="auto", help="devices per node (default auto)")
    p.add_argument("--num-nodes", type=positive_int, default=1, help="nodes for multi-node DDP (default 1)")
    p.add_argument("--strategy", default="auto", help="Lightning strategy, e.g. ddp (default auto)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=cmd_train)
