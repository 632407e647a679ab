"""The ``troupe`` command line, and the one place that turns user errors into messages.

A :class:`troupe.errors.TroupeError` anywhere below ends the program with exit
status 2 and one line ``troupe: error: ...`` on stderr; argparse's own usage errors
do the same. Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from pathlib import Path

from troupe import __version__
from troupe.errors import TroupeError

#: Modules that add subcommands: each has ``register(subparsers)``.
COMMAND_MODULES: tuple[str, ...] = ("troupe.data.commands",)


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def seconds(text: str) -> float:
    """argparse type: a finite positive number of seconds."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected seconds, got {text!r}") from None
    if not value > 0 or value != value or value == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a positive number of seconds, got {text}")
    return value


# ----------------------------------------------------------------------------- render
def _motion_to_render(path: Path, sequence: str | None, split: str):
    """Resolve what ``troupe render`` was given -> (joints (n, t, 24, 3), fps, default music path)."""
    from troupe import skeleton
    from troupe.choreography import Choreography
    from troupe.data import gdance

    if path.is_dir():
        name = sequence or gdance.read_split(path, split)[0]
        poses, trans, meta = gdance.read_motion(path / "motions_smpl" / f"{name}.pkl")
        return skeleton.smpl_to_joints(poses, trans), int(meta.get("fps", 30)), gdance.find_music(path, name)
    if sequence:
        raise TroupeError("--sequence applies only when rendering a dataset folder")
    if path.suffix == ".pkl":
        poses, trans, meta = gdance.read_motion(path)
        try:
            music = gdance.find_music(path.parent.parent, path.stem)
        except TroupeError:
            music = None
        return skeleton.smpl_to_joints(poses, trans), int(meta.get("fps", 30)), music
    chor = Choreography.load(path)
    music = None
    if chor.meta.get("music"):
        candidate = Path(chor.meta["music"])
        music = candidate if candidate.is_file() else None
    return chor.joints, chor.fps, music


def cmd_render(args: argparse.Namespace) -> None:
    from troupe.render import render_video

    path = Path(args.input)
    if not path.exists():
        raise TroupeError(f"{path} not found")
    joints, fps, music = _motion_to_render(path, args.sequence, args.split)
    if args.music:
        music = Path(args.music)
    if args.duration:
        joints = joints[:, : max(1, int(round(args.duration * fps)))]
    out = render_video(joints, args.out, fps=fps, music_path=str(music) if music and not args.no_music else None,
                       camera=args.camera, width=args.width, height=args.height, progress=not args.quiet,
                       overwrite=args.overwrite)
    print(f"wrote {out} ({joints.shape[0]} dancers, {joints.shape[1] / fps:.1f} s)")


# ----------------------------------------------------------------------------- parser
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="troupe", description="Music to 3D group dance for any number of dancers.")
    parser.add_argument("--version", action="version", version=f"troupe {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    for module in COMMAND_MODULES:
        importlib.import_module(module).register(sub)

    render = sub.add_parser("render", help="render a dance to an .mp4 video with its music")
    render.add_argument("input", metavar="INPUT",
                        help="a choreography .npz, an AIOZ-GDance motion .pkl, or a dataset folder")
    render.add_argument("--out", required=True, help="video file to write (.mp4)")
    render.add_argument("--music", help="audio to mux in (default: the dance's own music, if known)")
    render.add_argument("--no-music", action="store_true", help="write a silent video")
    render.add_argument("--sequence", help="with a dataset folder: the sequence to render (default: first of --split)")
    render.add_argument("--split", default="test", choices=("train", "val", "test"),
                        help="with a dataset folder: the split whose first sequence is rendered (default test)")
    render.add_argument("--duration", type=seconds, help="render only the first SECONDS")
    render.add_argument("--camera", default="front", choices=("front", "top"), help="camera (default front)")
    render.add_argument("--width", type=positive_int, default=960, help="pixels (default 960)")
    render.add_argument("--height", type=positive_int, default=540, help="pixels (default 540)")
    render.add_argument("--overwrite", action="store_true", help="replace an existing video")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.set_defaults(func=cmd_render)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.INFO if not getattr(args, "quiet", False) else logging.WARNING,
                        format="troupe: %(message)s")
    try:
        args.func(args)
    except TroupeError as exc:
        print(f"troupe: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("troupe: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
