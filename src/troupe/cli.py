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

from troupe import __version__
from troupe.errors import TroupeError

#: Modules that add subcommands: each has ``register(subparsers)``.
#: They import only what their arguments need; each command imports its own work when it runs.
COMMAND_MODULES: tuple[str, ...] = ("troupe.generate_commands", "troupe.data.commands", "troupe.train_commands",
                                     "troupe.measure_commands", "troupe.output_commands", "troupe.serve.commands")


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def _finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value != value or abs(value) == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value


def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = _finite_float(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def unit_fraction(text: str) -> float:
    """argparse type: a finite number in [0, 1]."""
    value = _finite_float(text)
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = _finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"must be 0 or more, got {text}")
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


# ----------------------------------------------------------------------------- parser
class Parser(argparse.ArgumentParser):
    """An ArgumentParser whose usage errors are one line, like every other troupe error:
    ``troupe: error: MESSAGE (see 'troupe SUBCOMMAND --help')``, exit status 2."""

    def error(self, message: str):
        self.exit(2, f"troupe: error: {message} (see '{self.prog} --help')\n")


def build_parser() -> argparse.ArgumentParser:
    """The whole command line. Command modules import only what their arguments need (no torch,
    scipy, librosa, matplotlib): ``--help`` and usage errors answer at once."""
    parser = Parser(prog="troupe", description="Music to 3D group dance for any number of dancers.")
    parser.add_argument("--version", action="version", version=f"troupe {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND", parser_class=Parser)

    for module in COMMAND_MODULES:
        importlib.import_module(module).register(sub)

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
