"""Benchmark: what the dances look like, measured: feet, steps, turns, knees, travel.

The statistics of :mod:`troupe.metrics.motion` (the definitions the project's issues use) for

- the training data: ``troupe data synth --groups 10`` (built in a temporary folder, seed
  ``--data-seed``), every group a clip; and the test split of ``--data`` if given;
- the model (``--checkpoint``, default the shipped one) on real songs as ``troupe generate``
  dances them with its defaults: each song at every ``--dancers`` count for ``--duration``
  seconds, and the first song whole (``--whole``);

then each model figure as a ratio of the training data's, which is what the issues' targets
name (body speed, knees, yaw range, steps). Songs default to the three MP3s of Debian's
``asc-music`` package when present, else three synthetic tracks. Writes JSON and a markdown
table. Usage:

    python benchmarks/motion.py [SONG ...] [--checkpoint CKPT] [--dancers 8 16] [--duration 60]
        [--whole | --no-whole] [--data data/synth] [--seed 0]
        --out benchmarks/results/motion.json --markdown benchmarks/results/motion.md
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import numpy as np

from troupe import __version__, skeleton
from troupe.data import gdance
from troupe.generate import bench
from troupe.generate.generator import DanceGenerator
from troupe.metrics import motion
from troupe.music.audio import music_features
from troupe.synth import music_synth
from troupe.synth.dataset import SynthConfig, split_file, write_dataset

ASC_MUSIC = Path("/usr/share/games/asc/music")
COLUMNS = ("local_speed", "knee95_deg", "yaw_range_deg", "turning_frac", "facing_back_frac", "steps_per_min",
           "skate_cm", "airborne_frac", "float_frac", "below_frac", "lowest_foot_m", "longest_flight_s", "max_1s_speed",
           "from_place_m", "centroid_drift_m")
#: Figures the issues hold as a share of the data's, and the share they ask for.
TARGETS = {"local_speed": 0.8, "knee95_deg": 0.8, "yaw_range_deg": 0.5, "steps_per_min": 0.7}


def clip_of(smpl_poses: np.ndarray, root_trans: np.ndarray, joints: np.ndarray | None, fps: float) -> dict:
    """:func:`troupe.metrics.motion.clip_stats` of one group's SMPL motion."""
    if joints is None:
        joints = skeleton.smpl_to_joints(smpl_poses, root_trans)
    return motion.clip_stats(joints, motion.root_rotations(smpl_poses), root_trans, fps)


def dataset_clips(root: Path, split: str | None) -> list[dict]:
    """Clips of every sequence of ``split`` of a dataset folder (``None``: every motion file)."""
    folder = root / "motions_smpl"
    names = split_file(root, split).read_text().split() if split else sorted(p.stem for p in folder.glob("*.pkl"))
    clips = []
    for name in names:
        poses, trans, meta = gdance.read_motion(folder / f"{name}.pkl")
        clips.append(clip_of(poses, trans, None, float(meta.get("fps", 30))))
    return clips


def default_songs(tmp: Path) -> list[Path]:
    """asc-music's songs if installed, else three synthetic tracks at 96, 120 and 140 BPM."""
    if ASC_MUSIC.is_dir() and sorted(ASC_MUSIC.glob("*.mp3")):
        return sorted(ASC_MUSIC.glob("*.mp3"))
    songs = []
    for style, bpm in (("hiphop", 96.0), ("house", 120.0), ("rock", 140.0)):
        path = tmp / f"{style}_{int(bpm)}.wav"
        music_synth.write_wav(music_synth.synthesize(style, 90.0, seed=1, tempo_bpm=bpm), path)
        songs.append(path)
    return songs


def markdown(result: dict) -> str:
    """The result as a markdown table: one row per set of clips, then the model's ratios."""
    head = "| clips | " + " | ".join(COLUMNS) + " |\n|---|" + "---|" * len(COLUMNS) + "\n"
    rows = []
    for name, row in result["rows"].items():
        rows.append(f"| {name} | " + " | ".join(f"{row[c]:.3g}" for c in COLUMNS) + " |")
    ratio = ["", "Model figures as a share of the training data's (the issues' targets in brackets):", "",
             "| clips | " + " | ".join(f"{c} (>= {t})" for c, t in TARGETS.items()) + " |",
             "|---|" + "---|" * len(TARGETS)]
    for name, row in result["ratios"].items():
        ratio.append(f"| {name} | " + " | ".join(f"{row[c]:.2f}" for c in TARGETS) + " |")
    return head + "\n".join(rows) + "\n" + "\n".join(ratio) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("songs", nargs="*", type=Path)
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--dancers", type=int, nargs="+", default=[8, 16])
    parser.add_argument("--duration", type=float, default=60.0)
    parser.add_argument("--whole", action=argparse.BooleanOptionalAction, default=True,
                        help="also dance the first song whole (8 dancers)")
    parser.add_argument("--data", type=Path, default=None, help="a dataset whose test split is also measured")
    parser.add_argument("--data-seed", type=int, default=0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/motion.json")
    parser.add_argument("--markdown", default="benchmarks/results/motion.md")
    args = parser.parse_args()
    start = time.perf_counter()
    rows: dict[str, dict] = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = write_dataset(tmp / "synth10", SynthConfig(groups=10, seed=args.data_seed), progress=False)
        rows["training data (synth --groups 10)"] = motion.summary(dataset_clips(data, None))
        if args.data is not None:
            rows[f"test split of {args.data}"] = motion.summary(dataset_clips(args.data, "test"))
        songs = args.songs or default_songs(tmp)
        gen = DanceGenerator.from_checkpoint(args.checkpoint)
        per_song = {}
        for dancers in args.dancers:
            clips = []
            for song in songs:
                feats = music_features(song, fps=gen.cfg.fps)
                dance = gen.generate(feats, dancers=dancers, seed=args.seed, duration=args.duration)
                clip = clip_of(dance.smpl_poses, dance.root_trans, dance.joints, dance.fps)
                per_song[f"{song.name}, {dancers} dancers x {args.duration:g} s"] = clip
                clips.append(clip)
                print(f"{song.name}: {dancers} dancers: " + ", ".join(f"{k} {clip[k]:.3g}" for k in COLUMNS),
                      flush=True)
            rows[f"model, {dancers} dancers x {args.duration:g} s ({len(songs)} songs)"] = motion.summary(clips)
        if args.whole:
            feats = music_features(songs[0], fps=gen.cfg.fps)
            dance = gen.generate(feats, dancers=8, seed=args.seed)
            clip = clip_of(dance.smpl_poses, dance.root_trans, dance.joints, dance.fps)
            name = f"model, 8 dancers, all of {songs[0].name} ({clip['seconds']:.0f} s)"
            per_song[name] = clip
            rows[name] = motion.summary([clip])
    data_row = rows["training data (synth --groups 10)"]
    ratios = {name: {c: row[c] / data_row[c] if data_row[c] else float("nan") for c in TARGETS}
              for name, row in rows.items() if name.startswith("model")}
    result = {"benchmark": "motion", "troupe_version": __version__, "machine": bench.machine_info(),
              "checkpoint": args.checkpoint or "shipped", "songs": [str(s) for s in songs], "seed": args.seed,
              "rows": rows, "ratios": ratios, "per_song": per_song, "targets": TARGETS,
              "wall_s": round(time.perf_counter() - start, 1)}
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(result, indent=2) + "\n")
    Path(args.markdown).write_text(markdown(result))
    print(markdown(result))


if __name__ == "__main__":
    main()
