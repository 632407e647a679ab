"""The ``troupe`` command line, and the one place that turns user errors into messages.

A :class:`troupe.errors.TroupeError` anywhere below ends the program with exit
status 2 and one line ``troupe: error: ...`` on stderr; argparse's own usage errors
do the same, and so does a path too long for any file system (ENAMETOOLONG, whichever reader
meets it). Any other exception is a bug and keeps its traceback.
"""

from __future__ import annotations

import argparse
import errno
import importlib
import logging
import sys
import threading
import time

from troupe import __version__
from troupe.errors import TroupeError

#: Modules that add subcommands: each has ``register(subparsers)``.
#: They import only what their arguments need; each command imports its own work when it runs.
COMMAND_MODULES: tuple[str, ...] = ("troupe.cli.generate", "troupe.cli.data", "troupe.cli.train",
                                     "troupe.cli.measure", "troupe.cli.outputs", "troupe.cli.serve")


def positive_int(text: str) -> int:
    """argparse type: a whole number >= 1."""
    value = whole_number(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def whole_number(text: str) -> int:
    """argparse type: any whole number; its range is checked where the value is used
    (:func:`troupe.generate.options.check_between`), in one wording for either end."""
    try:
        return int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None


def seed(text: str) -> int:
    """argparse type: a random seed, a whole number from 0 to :data:`troupe.constants.MAX_SEED`."""
    from troupe.constants import MAX_SEED

    value = whole_number(text)
    if not 0 <= value <= MAX_SEED:
        raise argparse.ArgumentTypeError(f"must be between 0 and {MAX_SEED}, got {value}")
    return value


def number(text: str) -> float:
    """argparse type: a finite number; its range is checked where the value is used, as :func:`whole_number`."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value != value or abs(value) == float("inf"):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text}")
    return value



def positive_float(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = number(text)
    if not value > 0:
        raise argparse.ArgumentTypeError(f"must be above 0, got {text}")
    return value


def unit_fraction(text: str) -> float:
    """argparse type: a finite number in [0, 1]."""
    value = number(text)
    if not 0 <= value <= 1:
        raise argparse.ArgumentTypeError(f"must be between 0 and 1, got {text}")
    return value


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    value = number(text)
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


def _innermost(parser: argparse.ArgumentParser, args: argparse.Namespace) -> argparse.ArgumentParser:
    """The deepest subcommand parser ``args`` went through (``troupe plot beats``'s for its options)."""
    while True:
        subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
        chosen = subs and subs[0].choices.get(getattr(args, subs[0].dest, None) or "")
        if not chosen:
            return parser
        parser = chosen


class Heartbeat(logging.Filter):
    """Says that a long stage is still running: when no message and no progress bar has been
    shown for ``every`` seconds, logs ``... still <the last stage> (N s)`` again.

    A filter on the logging handler, so it sees every stage message go by; a daemon thread
    does the waiting. :meth:`start` / :meth:`stop` bracket a command.
    """

    def __init__(self, every: float = 2.0):
        super().__init__()
        self.every = every
        self.last_message = ""
        self.since = self.last_time = time.monotonic()
        self._done = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def filter(self, record: logging.LogRecord) -> bool:
        if not getattr(record, "heartbeat", False):
            self.last_message = record.getMessage()
            self.since = time.monotonic()
        self.last_time = time.monotonic()
        return True

    def _bars_running(self) -> bool:
        tqdm = sys.modules.get("tqdm")
        return bool(tqdm is not None and any(not getattr(b, "disable", True) for b in list(tqdm.tqdm._instances)))

    def _run(self) -> None:
        while not self._done.wait(0.25):
            now = time.monotonic()
            if self.last_message and now - self.last_time >= self.every and not self._bars_running():
                logging.getLogger("troupe").info("... still %s (%.0f s)", self.last_message.rstrip("."),
                                                  now - self.since, extra={"heartbeat": True})

    def start(self, handler: logging.Handler) -> None:
        handler.addFilter(self)
        self._thread.start()

    def stop(self) -> None:
        self._done.set()


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args, extra = parser.parse_known_args(argv)
    if extra:  # name the (sub)command whose --help lists what it takes, not the top level's
        _innermost(parser, args).error(f"unrecognized arguments: {' '.join(extra)}")
    quiet = getattr(args, "quiet", False)
    logging.basicConfig(level=logging.INFO if not quiet else logging.WARNING, format="troupe: %(message)s")
    heartbeat = None
    if not quiet and sys.stderr.isatty() and logging.getLogger().handlers:  # on a terminal, never in a pipe
        heartbeat = Heartbeat()
        heartbeat.start(logging.getLogger().handlers[0])
    try:
        args.func(args)
    except TroupeError as exc:
        print(f"troupe: error: {exc}", file=sys.stderr)
        return 2
    except OSError as exc:
        if exc.errno != errno.ENAMETOOLONG:  # a path the user typed that no file system takes: any reader's
            raise
        print(f"troupe: error: cannot use {str(exc.filename)[:60]}...: the name is too long", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("troupe: interrupted", file=sys.stderr)
        return 130
    finally:
        if heartbeat is not None:
            heartbeat.stop()
    return 0


if __name__ == "__main__":
    sys.exit(main())
