"""CLI fuzz run: every ``troupe`` command with random values for every option, with a tally.

Each run picks a command (in turn, so every command gets its share) and gives each of its options, with
even odds, a random value: whole numbers in and out of range, huge and negative ones, numbers such as nan
and 1e9, strings, missing files, files of the wrong kind (a text file named .mp3, half a second of music,
silence), bad suffixes, existing folders given as files, files given as folders, paths under /proc and
/sys. Every other round of the commands is mostly valid instead (three options in ten, each nine times in
ten with a value the command takes, cheap to act on), so that runs get past the first check. The command runs
in-process (``troupe.cli.main.main``) under a per-run timeout; what would start long
work is stopped where it starts (a checkpoint load, Lightning's fit, uvicorn, the bench timings) and counted
as "work reached". Each run must end in exit status 0 or 2 (or reach work), with one ``troupe: error:``
line on stderr when it is 2, and leave no output behind when it is refused; anything else is a failure
and is listed with its argv. Writes the counts as JSON:

    python benchmarks/cli_fuzz.py --runs 300 --out benchmarks/results/cli_fuzz.json
"""

from __future__ import annotations

import argparse
import contextlib
import io
import os
import shutil
import signal
import sys
import tempfile
import time
import traceback
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np
import soundfile as sf

#: What a valid output of each command is named like (a folder: "").
OUT_SUFFIXES = {"generate": (".npz", ".mp4", ".html", ".glb", ".bvh"), "render": (".mp4",), "view": (".html",),
                "export": (".bvh", ".glb", ".pkl", ""), "plot phase": (".png",), "plot curves": (".png",),
                "plot beats": (".png",), "evaluate": (".json",), "bench": (".json",), "data index": (".npz",),
                "data synth": ("",), "data build": ("",), "train": ("",), "demo": ("",), "serve": ("",)}
#: Options that name something to write (the rest of the path-like options name inputs).
OUTPUT_DESTS = {"out", "out_dir", "folder"}
INPUT_DESTS = {"music", "input", "generated", "reference", "data", "motion", "checkpoint", "database", "start",
               "keyframes", "run_dir", "dataset", "init"}
NUMBERS = ["0", "1", "2", "3", "-1", "-7", "0.5", "1.5", "2.5", "3.5", "99999999999999999999", "1e9", "-1e9", "nan",
           "inf", "-inf", "1e-9", "4098", "abc", "", " ", "0x10", "1_000", "3,5"]
STRINGS = ["abc", "", "--", "-x", "../..", "/", "ü", "a" * 300, "{i}", "%s", "x=y", "model.width=8", "optim.lr=abc",
           "nope.field=1", "loss.kl=1e-3"]


class RunTimeout(BaseException):
    """Raised by the per-run alarm (a BaseException: no ``except Exception`` in troupe swallows it)."""


class WorkReached(BaseException):
    """Raised where a command would start long work: every check before it passed."""


def _stop(*args, **kwargs):
    raise WorkReached()


def make_inputs(folder: Path, dataset: bool = True) -> dict[str, str]:
    """The files the fuzz (and ``tests/cli/test_bad_inputs.py``) draws from, under ``folder``: name -> path.
    ``song.wav`` 3 s of clicks, ``short.wav`` 0.5 s of them, ``silent.wav``, ``text.mp3`` (text), ``dance.npz``
    (two dancers, 2 s at 30 fps, its music song.wav), ``plain`` (a file without a suffix), ``old.glb`` (an
    earlier output), folders ``empty`` and ``folder.npz``, JSON files; with ``dataset`` a 3-group
    ``dataset``."""
    from troupe.cli.main import main
    from troupe.constants import FPS
    from troupe.outputs.choreography import Choreography

    sr = 22050
    clicks = np.zeros(3 * sr, np.float32)
    for start in range(0, 3 * sr, sr // 2):
        clicks[start:start + 200] = 0.8 * np.hanning(200)
    sf.write(folder / "song.wav", clicks, sr)
    sf.write(folder / "short.wav", clicks[: sr // 2], sr)
    sf.write(folder / "silent.wav", np.zeros(2 * sr, np.float32), sr)
    (folder / "text.mp3").write_text("not music\n" * 50)
    (folder / "notes.txt").write_text("plain text")
    (folder / "start.json").write_text("[[0, 0], [1, 0]]")
    (folder / "bad.json").write_text("{[")
    (folder / "keys.json").write_text('{"keyframes": [{"time": 0, "positions": [[0, 0], [1, 0]]}]}')
    (folder / "plain").write_text("a file without a suffix")
    (folder / "old.glb").write_text("an earlier export")
    (folder / "empty").mkdir()
    (folder / "folder.npz").mkdir()
    rng = np.random.default_rng(0)
    poses = (0.1 * rng.standard_normal((2, 2 * FPS, 72))).astype(np.float32)
    trans = np.tile(np.array([[[-0.8, 0.95, 0.0]], [[0.8, 0.95, 0.0]]], np.float32), (1, 2 * FPS, 1))
    Choreography.from_smpl(poses, trans, fps=FPS, music=str(folder / "song.wav")).save(folder / "dance.npz")
    with contextlib.redirect_stdout(io.StringIO()):
        assert not dataset or main(["data", "synth", "--out", str(folder / "dataset"), "--groups", "3", "--duration", "3",
                     "--max-dancers", "3", "--quiet"]) == 0
    names = {p.name: str(p) for p in folder.iterdir()}
    names["missing"] = str(folder / "missing.wav")
    names["file as folder"] = str(folder / "song.wav" / "x.npz")
    return names


def commands(parser: argparse.ArgumentParser, prefix: tuple[str, ...] = ()):
    """(command words, its parser) for every leaf command of ``parser``."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if not subs:
        yield prefix, parser
        return
    for name, sub in subs[0].choices.items():
        yield from commands(sub, prefix + (name,))


def path_value(rng: np.random.Generator, inputs: dict[str, str], work: Path, output: bool, command: str) -> str:
    """A path: for an output mostly a fresh name under ``work`` (right or wrong suffix) or a bad place; for an
    input mostly one of ``inputs``."""
    if output:
        good = OUT_SUFFIXES.get(command, ("",))
        choices = [str(work / f"out{good[int(rng.integers(len(good)))]}"),
                   str(work / f"out{good[int(rng.integers(len(good)))]}"),
                   str(work / "out.txt"), str(work / "out.webm"), str(work / "out.gif"), str(work / "missing" / "x.npz"),
                   "/proc/x" + good[0], "/sys/x" + good[0], inputs["file as folder"], inputs["song.wav"],
                   inputs["empty"], inputs["dataset"], str(work / ("n" * 250 + good[0]))]
    else:
        choices = list(inputs.values()) + [str(work), "/proc/self/status", "/sys", "x" * 300]
    return choices[int(rng.integers(len(choices)))]


#: A valid input for each input option, by its dest (names of :func:`make_inputs`' files).
VALID_INPUTS = {"music": "song.wav", "input": "dance.npz", "generated": "dataset", "reference": "dataset",
                "data": "dataset", "motion": "empty", "checkpoint": "dance.npz", "database": "dance.npz",
                "start": "start.json", "keyframes": "keys.json", "run_dir": "dataset", "dataset": "dataset",
                "init": "dance.npz"}
#: Small valid numbers (cheap work) for numeric options, by dest; others get 1 or 2.
VALID_NUMBERS = {"width": ["64", "32"], "height": ["64", "32"], "start": ["0", "0.5"], "port": ["7999"],
                 "duration": ["2", "1.5"], "seconds": ["2"], "temperature": ["0.5", "1"], "unison": ["0", "0.5"],
                 "every": ["1", "sections"], "max_seconds": ["30"], "max_dancers": ["8"], "lr": ["0.001"],
                 "groups": ["1", "2"]}
#: Options whose defaults mean long work (``data synth``'s 100 groups x 20 s): always set, small in a valid run.
COSTLY = {"groups", "duration", "seconds"}


def valid_value(rng: np.random.Generator, action: argparse.Action, inputs: dict[str, str], work: Path,
                command: str) -> str:
    """A value of ``action`` that its command should take, cheap to act on."""
    pick = lambda values: values[int(rng.integers(len(values)))]  # noqa: E731
    if action.dest in OUTPUT_DESTS:
        return str(work / f"out{pick(OUT_SUFFIXES.get(command, ('',)))}")
    if action.dest in INPUT_DESTS:
        if command in ("render", "view", "export", "plot beats") and action.dest == "input":
            return inputs[pick(["dance.npz", "dataset"])]
        return inputs[VALID_INPUTS[action.dest]]
    if action.choices:
        return str(pick(list(action.choices)))
    return pick(VALID_NUMBERS.get(action.dest, ["1", "2"]))


def random_argv(rng: np.random.Generator, words: tuple[str, ...], parser: argparse.ArgumentParser,
                inputs: dict[str, str], work: Path, valid: bool = False) -> list[str]:
    """``troupe WORDS ...`` with every option present with even odds, each with a random value; ``valid``:
    fewer options (three in ten), each nine times in ten with a value the command should take."""
    command = " ".join(words)
    argv, positionals = list(words), []
    for action in parser._actions:
        if isinstance(action, argparse._HelpAction):
            continue
        flag = action.option_strings[-1] if action.option_strings else None
        costly = action.dest in COSTLY  # a default that means minutes of work: always set (small when valid)
        if flag is not None and not action.required and not costly and rng.random() < (0.7 if valid else 0.5):
            continue
        if action.nargs == 0:  # store_true
            argv.append(flag)
            continue
        count = int(rng.integers(1, 4)) if action.nargs in ("+", "*") else 1
        values = []
        for _ in range(count):
            if valid and (costly or rng.random() < 0.9):
                values.append(valid_value(rng, action, inputs, work, command))
            elif action.dest in OUTPUT_DESTS or action.dest in INPUT_DESTS:
                values.append(path_value(rng, inputs, work, action.dest in OUTPUT_DESTS, command))
            elif action.choices and rng.random() < 0.85:
                choices = list(action.choices)
                values.append(str(choices[int(rng.integers(len(choices)))]))
            elif action.type is not None and action.type is not str:
                values.append(NUMBERS[int(rng.integers(len(NUMBERS)))])
            else:
                values.append(STRINGS[int(rng.integers(len(STRINGS)))])
        if flag is None:
            positionals += values
        else:
            argv += [flag, *values] if not any(v.startswith("-") for v in values) else [f"{flag}={values[0]}"]
    return argv + positionals


def stop_long_work() -> None:
    """Make every start of long work raise :class:`WorkReached` (in this process only)."""
    import lightning
    import uvicorn

    import troupe.generate.bench
    import troupe.train.checkpoint

    troupe.train.checkpoint.load_checkpoint = _stop
    troupe.generate.bench.run = _stop
    lightning.Trainer.fit = _stop
    uvicorn.run = _stop


def run_once(argv: list[str], timeout_s: float) -> tuple[str, int | None, str]:
    """Run ``troupe argv`` in-process -> (outcome, exit status or None, stderr or the traceback)."""
    from troupe.cli.main import main

    out, err = io.StringIO(), io.StringIO()

    def alarm(*_):
        raise RunTimeout()

    old = signal.signal(signal.SIGALRM, alarm)
    signal.setitimer(signal.ITIMER_REAL, timeout_s)
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                code = main(argv)
            except SystemExit as stop:
                code = stop.code
        return "exit", code, err.getvalue()
    except WorkReached:
        return "work reached", None, err.getvalue()
    except RunTimeout:
        return "timeout", None, err.getvalue()
    except Exception:  # noqa: BLE001 - a traceback is what the fuzz run looks for
        return "traceback", 1, traceback.format_exc(limit=6)[-1500:]
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--runs", type=int, default=300, help="command runs (default 300)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--timeout", type=float, default=20.0, help="seconds per run before it counts as a timeout")
    parser.add_argument("--out", default="benchmarks/results/cli_fuzz.json")
    args = parser.parse_args()

    import logging

    import torch

    from troupe.cli.main import build_parser
    from troupe.generate.bench import machine_info, write_json

    torch.set_num_threads(1)
    logging.disable(logging.WARNING)  # the commands' stage lines; their errors are what is tallied
    stop_long_work()
    leaves = list(commands(build_parser()))
    rng = np.random.default_rng(args.seed)
    per_command: dict[str, Counter] = defaultdict(Counter)
    failures, slowest, t_all = [], (0.0, ""), time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="troupe-cli-fuzz-") as tmp:
        (Path(tmp) / "inputs").mkdir()
        inputs = make_inputs(Path(tmp) / "inputs")
        work = Path(tmp) / "work"
        cwd = os.getcwd()
        os.chdir(tmp)  # relative names land here, not in the repository
        try:
            for run in range(args.runs):
                words, sub = leaves[run % len(leaves)]
                command = " ".join(words)
                shutil.rmtree(work, ignore_errors=True)
                work.mkdir()
                argv = random_argv(rng, words, sub, inputs, work, valid=bool(run // len(leaves) % 2))
                t0 = time.perf_counter()
                outcome, code, text = run_once(argv, args.timeout)
                took = time.perf_counter() - t0
                slowest = max(slowest, (round(took, 2), " ".join(argv)[:300]))
                lines = [line for line in text.splitlines() if line.strip().startswith("troupe: error:")]
                left = sorted(p.name for p in work.iterdir()) if code == 2 else []
                label = outcome if outcome != "exit" else f"exit {code}"
                if outcome == "exit" and code == 2 and (len(lines) != 1 or "Traceback" in text):
                    label = "exit 2, not one line"
                per_command[command][label] += 1
                if label not in ("exit 0", "exit 2", "work reached") or left:
                    failures.append({"command": command, "outcome": label, "argv": argv, "left_behind": left,
                                     "stderr": text[-1500:]})
                    print(f"run {run}: {label} {' '.join(argv)[:200]}\n{text[-600:]}", file=sys.stderr)
        finally:
            os.chdir(cwd)
    totals = Counter()
    for counts in per_command.values():
        totals.update(counts)
    result = {"benchmark": "cli_fuzz", "machine": machine_info(), "seed": args.seed, "runs": args.runs,
              "timeout_s": args.timeout, "outcomes": dict(totals),
              "tracebacks": totals.get("traceback", 0), "failures": len(failures),
              "per_command": {k: {"runs": sum(v.values()), **dict(v)} for k, v in sorted(per_command.items())},
              "failed_runs": failures[:50], "slowest_run_s": slowest[0], "slowest_run": slowest[1],
              "wall_s": round(time.perf_counter() - t_all, 1)}
    write_json(args.out, result)
    print(f"{args.runs} runs: {dict(totals)}; tracebacks {result['tracebacks']}, failures {len(failures)}; "
          f"{result['wall_s']} s -> {args.out}")


if __name__ == "__main__":
    main()
