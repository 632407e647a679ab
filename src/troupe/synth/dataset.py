"""``troupe data synth``: a synthetic group-dance dataset in the AIOZ-GDance layout.

Layout written (the same one :mod:`troupe.data.gdance` reads for the real data)::

    DATASET/
      motions_smpl/<seq>.pkl   {"smpl_poses": (n, t, 72) float32 axis-angle,
                                "root_trans": (n, t, 3) float32 m,
                                "meta": {"orig_start", "orig_end", "fps", "style", ...}}
      music/<seq>.wav          the group's track
      train_split_sequence_names.txt, val_..., test_...   one sequence name a line
      synth_info.json          the generator's parameters

Sequence names end ``_<start>_<end>`` (frames) like the real ones.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from troupe import __version__
from troupe.constants import FPS, MAX_GROUPS
from troupe.errors import TroupeError
from troupe.fileio import atomic_folder
from troupe.generate.options import check_between
from troupe.synth import choreo_synth, music_synth

SPLITS: tuple[str, ...] = ("train", "val", "test")


def split_file(root: Path, split: str) -> Path:
    """Path of the split file listing the sequences of ``split``."""
    return Path(root) / f"{split}_split_sequence_names.txt"


@dataclass(frozen=True)
class SynthConfig:
    """Parameters of a synthetic dataset. Fractions give the val / test share of groups."""

    groups: int = 100
    seed: int = 0
    duration_s: float = 20.0
    min_dancers: int = 2
    max_dancers: int = 8
    fps: int = FPS
    sample_rate: int = 22050
    val_fraction: float = 0.1
    test_fraction: float = 0.1

    def validate(self) -> None:
        """Raise TroupeError for settings that cannot make a dataset."""
        check_between("--groups", self.groups, 1, MAX_GROUPS, whole=True)
        if not 1 <= self.min_dancers <= self.max_dancers:
            raise TroupeError(f"need 1 <= min dancers <= max dancers, got {self.min_dancers} and {self.max_dancers}")
        if self.max_dancers > 64:
            raise TroupeError(f"at most 64 dancers per synthetic group, got {self.max_dancers}")
        if not 2.0 <= self.duration_s <= 600.0:
            raise TroupeError(f"--duration must be between 2 and 600 seconds, got {self.duration_s}")


def assign_splits(names: list[str], cfg: SynthConfig) -> dict[str, list[str]]:
    """Deterministic train / val / test split of sequence names (every split non-empty when possible)."""
    order = np.random.default_rng(cfg.seed + 1).permutation(len(names))
    n_val = int(round(cfg.val_fraction * len(names)))
    n_test = int(round(cfg.test_fraction * len(names)))
    if len(names) >= 3:
        n_val, n_test = max(n_val, 1), max(n_test, 1)
    picked = [names[i] for i in order]
    return {
        "test": sorted(picked[:n_test]),
        "val": sorted(picked[n_test:n_test + n_val]),
        "train": sorted(picked[n_test + n_val:]) or sorted(picked),
    }


def make_group(index: int, cfg: SynthConfig) -> tuple[str, music_synth.Track, choreo_synth.GroupDance]:
    """Synthesise group ``index``: its sequence name, track and dance (pure in (index, cfg))."""
    seed = int(np.random.default_rng((cfg.seed, index)).integers(2**31))
    rng = np.random.default_rng(seed)
    track = music_synth.random_track(cfg.duration_s, seed=seed, sr=cfg.sample_rate)
    dancers = int(rng.integers(cfg.min_dancers, cfg.max_dancers + 1))
    dance = choreo_synth.dance_for_track(track, dancers, seed=seed + 1, fps=cfg.fps)
    frames = dance.root_trans.shape[1]
    return f"synth_{track.style}_g{index:05d}_0_{frames}", track, dance


def write_dataset(out: str | Path, cfg: SynthConfig, overwrite: bool = False, progress: bool = True) -> Path:
    """Write a synthetic dataset to folder ``out`` and return its path.

    The dataset is built in a temporary folder beside ``out`` and moved into place at
    the end, so an interrupted run leaves nothing half-written. An existing non-empty
    ``out`` is replaced only when ``overwrite`` is True.
    """
    cfg.validate()
    out = Path(out)
    with atomic_folder(out, overwrite) as tmp:
        (tmp / "motions_smpl").mkdir()
        (tmp / "music").mkdir()
        names = []
        for index in tqdm(range(cfg.groups), desc="synth groups", unit="group", disable=not progress):
            name, track, dance = make_group(index, cfg)
            motion = {
                "smpl_poses": dance.smpl_poses,
                "root_trans": dance.root_trans,
                "move_names": list(dance.move_names),
                "move_ids": dance.move_ids,
                "meta": {
                    "orig_start": 0,
                    "orig_end": int(dance.root_trans.shape[1]),
                    "fps": cfg.fps,
                    "style": track.style,
                    "tempo_bpm": float(track.tempo_bpm),
                    "formations": list(dance.formations),
                    "devices": list(dance.devices),
                    "synthetic": True,
                },
            }
            with open(tmp / "motions_smpl" / f"{name}.pkl", "wb") as fh:
                pickle.dump(motion, fh, protocol=4)
            music_synth.write_wav(track, tmp / "music" / f"{name}.wav")
            names.append(name)
        for split, members in assign_splits(names, cfg).items():
            split_file(tmp, split).write_text("".join(f"{m}\n" for m in members))
        info = {"generator": "troupe data synth", "troupe_version": __version__, **asdict(cfg)}
        (tmp / "synth_info.json").write_text(json.dumps(info, indent=2) + "\n")
    return out
