"""Benchmark: the shipped model on real songs (any audio file) against random training clips.

What a user gets from ``troupe generate SONG --dancers 12``: for each audio file, the model's dance
(its default formation and start positions, seeds 0..``--seeds``-1) and two baselines on the same
music, with the same dancer count and start positions (``troupe.metrics.baselines``, training split of
``--data``): random training clips (``--draws`` different draws) and music-nearest retrieval, each
also beat-snapped as the generator snaps its dances (:func:`troupe.generate.beat_snap.snap_joints`), so
that what snapping adds is not counted as the model's. Scores
per dance: BAS (beat alignment against the song's own beats), MMC, PFC, foot skate and TIF (body
intersections). Writes JSON and a markdown table. Default songs: the three MP3s of Debian's
``asc-music`` package (``apt-get install asc-music``) if present, else three tracks synthesised by
``troupe.synth.music_synth`` at 96, 120 and 140 bpm. Usage:

    python benchmarks/songs.py [SONG ...] [--dancers 12] [--seeds 2] [--draws 5] [--duration S]
        [--checkpoint CKPT] [--data data/synth] --out benchmarks/results/songs.json
        --markdown benchmarks/results/songs.md
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__
from troupe.data import gdance
from troupe.generate import beat_snap, bench
from troupe.generate.generator import DanceGenerator
from troupe.metrics.baselines import Baselines
from troupe.metrics.evaluate import Group, set_features, single_torch_thread
from troupe.music.audio import music_features

ASC_MUSIC = Path("/usr/share/games/asc/music")
SCORES = ("bas", "mmc", "pfc", "skate", "tif")
METHODS = ("troupe", "random clips", "random clips, beat-snapped", "retrieval", "retrieval, beat-snapped")


def default_songs(tmp: Path) -> list[Path]:
    """The asc-music MP3s, or three synthesised tracks written to ``tmp``."""
    songs = sorted(ASC_MUSIC.glob("*.mp3")) if ASC_MUSIC.is_dir() else []
    if songs:
        return songs
    from troupe.synth import music_synth

    return [music_synth.write_wav(music_synth.synthesize(style, 60.0, seed=100 + i, tempo_bpm=bpm),
                                  tmp / f"synth_{style}_{int(bpm)}bpm.wav")
            for i, (style, bpm) in enumerate(zip(music_synth.STYLES, (96.0, 120.0, 140.0)))]


def scores_of(name: str, joints: np.ndarray, fps: int, beats: np.ndarray) -> dict[str, float]:
    feats = set_features([Group(name, joints, fps, beats)], progress=False)
    return {k: float(feats.scores[k][0]) for k in SCORES}


def mean_scores(rows: list[dict]) -> dict[str, float]:
    return {k: float(np.nanmean([r[k] for r in rows])) for k in SCORES}


def markdown(songs: list[dict]) -> str:
    head = "| song | length | method | " + " | ".join(k.upper() if k != "skate" else "Skate" for k in SCORES) + " |"
    lines = [head, "|" + "---|" * (len(SCORES) + 3)]
    for song in songs:
        for method in METHODS:
            s = song["mean"][method]
            cells = " | ".join(f"{s[k]:.3f}" for k in SCORES)
            lines.append(f"| {song['song']} | {song['seconds']:.0f} s | {method} | {cells} |")
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("songs", nargs="*", help="audio files (default: asc-music's MP3s, else synthesised tracks)")
    parser.add_argument("--dancers", type=int, default=12)
    parser.add_argument("--seeds", type=int, default=2, help="model dances per song (seeds 0..K-1)")
    parser.add_argument("--draws", type=int, default=5, help="random-clip dances per song")
    parser.add_argument("--duration", type=float, default=None, help="use only the first S seconds of each song")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped model")
    parser.add_argument("--data", default="data/synth", help="dataset whose train split the baselines draw from")
    parser.add_argument("--out", default="benchmarks/results/songs.json")
    parser.add_argument("--markdown", default="benchmarks/results/songs.md")
    args = parser.parse_args()

    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    base = Baselines(gdance.load_split(args.data, "train", progress=False))
    with tempfile.TemporaryDirectory() as tmp:
        paths = [Path(p) for p in args.songs] or default_songs(Path(tmp))
        results = []
        for path in paths:
            t0 = time.perf_counter()
            music = music_features(path, duration=args.duration)
            per = {method: [] for method in METHODS}
            starts = None
            for seed in range(args.seeds):
                dance = gen.generate(music, dancers=args.dancers, seed=seed)
                starts = dance.root_trans[:, 0][:, [0, 2]] if starts is None else starts
                with single_torch_thread():
                    per["troupe"].append(scores_of(path.stem, dance.joints, dance.fps, music.beat_frames))
            frames = len(music.features)
            rng = np.random.default_rng(0)
            with single_torch_thread():
                for kind in ["random"] * args.draws + ["retrieval"]:
                    joints = base.dance(kind, music, starts, frames, rng)
                    name = "random clips" if kind == "random" else kind
                    per[name].append(scores_of(path.stem, joints, music.fps, music.beat_frames))
                    snapped = beat_snap.snap_joints(joints, music.beat_frames, music.fps)
                    per[f"{name}, beat-snapped"].append(scores_of(path.stem, snapped, music.fps, music.beat_frames))
            results.append({"song": path.name, "seconds": frames / music.fps, "tempo_bpm": music.tempo_bpm,
                            "beats": int(len(music.beat_frames)), "runs": per,
                            "mean": {k: mean_scores(v) for k, v in per.items()},
                            "wall_s": round(time.perf_counter() - t0, 1)})
            m = results[-1]["mean"]
            print(f"{path.name}: BAS troupe {m['troupe']['bas']:.3f}, random clips {m['random clips']['bas']:.3f}, "
                  f"retrieval {m['retrieval']['bas']:.3f}; TIF troupe {m['troupe']['tif']:.3f}", flush=True)
    result = {"benchmark": "songs", "troupe_version": __version__, "checkpoint": gen.checkpoint_name,
              "dancers": args.dancers, "seeds": args.seeds, "draws": args.draws, "data": args.data,
              "songs": results}
    table = f"## Real songs, {args.dancers} dancers\n\n" + markdown(results)
    bench.write_json(args.out, result)
    bench.write_text(args.markdown, table)
    print(table)


if __name__ == "__main__":
    main()
