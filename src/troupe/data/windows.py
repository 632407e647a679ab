"""Fixed-length training windows of groups, with dancer padding and masks.

A window is ``length`` frames of one group, at most ``max_dancers`` of its dancers
(a random subset per epoch when the group is larger; zero-padded with a mask when
smaller). Items are packed with :class:`troupe.motion.MotionLayout` on the fly, so
the dataset holds only the compact SMPL arrays in memory.

Batch shapes (legend: ``b`` batch, ``m`` dancer slots, ``w`` window frames,
``d`` frame size, ``f`` music features)::

    motion (b, m, w, d) float32 raw (not normalised)   music (b, w, f) float32
    mask   (b, m) bool, True for real dancers           group (b,) int64, start (b,) int64
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch.utils.data import Dataset

from troupe.data.gdance import GroupSequence
from troupe.motion import MotionLayout


@dataclass(frozen=True)
class WindowConfig:
    """Windowing parameters.

    ``length`` 240 frames (8 s at 30 fps) by default; the paper does not state its window,
    GCD used 150. ``stride`` defaults to half a window. ``max_dancers`` 5 as in GCD.
    """

    length: int = 240
    stride: int | None = None
    max_dancers: int = 5

    @property
    def step(self) -> int:
        return self.stride if self.stride else max(1, self.length // 2)


def window_starts(num_frames: int, cfg: WindowConfig) -> list[int]:
    """Start frames of the windows of a sequence; the last window ends at the sequence end."""
    if num_frames < cfg.length:
        return []
    starts = list(range(0, num_frames - cfg.length + 1, cfg.step))
    if starts[-1] != num_frames - cfg.length:
        starts.append(num_frames - cfg.length)
    return starts


class GroupWindowDataset(Dataset):
    """Windows over a list of :class:`GroupSequence` (see the module docstring for item shapes)."""

    def __init__(self, sequences: list[GroupSequence], cfg: WindowConfig = WindowConfig(),
                 layout: MotionLayout | None = None, seed: int = 0):
        self.sequences = sequences
        self.cfg = cfg
        self.layout = layout or MotionLayout(fps=sequences[0].fps if sequences else 30)
        self.seed = seed
        self.epoch = 0
        self.index = [(g, s) for g, seq in enumerate(sequences) for s in window_starts(seq.num_frames, cfg)]
        self.skipped = sum(1 for seq in sequences if seq.num_frames < cfg.length)

    def set_epoch(self, epoch: int) -> None:
        """Change which dancers are drawn from groups larger than ``max_dancers``."""
        self.epoch = epoch

    def __len__(self) -> int:
        return len(self.index)

    def dancer_subset(self, item: int) -> np.ndarray:
        """Indices of the dancers used for ``item`` this epoch (deterministic per seed, item, epoch)."""
        g, _ = self.index[item]
        n = self.sequences[g].num_dancers
        if n <= self.cfg.max_dancers:
            return np.arange(n)
        rng = np.random.default_rng((self.seed, item, self.epoch))
        return np.sort(rng.choice(n, self.cfg.max_dancers, replace=False))

    def __getitem__(self, item: int) -> dict[str, torch.Tensor]:
        g, start = self.index[item]
        seq = self.sequences[g]
        stop = start + self.cfg.length
        who = self.dancer_subset(item)
        poses = torch.from_numpy(seq.smpl_poses[who, start:stop])
        trans = torch.from_numpy(seq.root_trans[who, start:stop])
        with torch.no_grad():
            packed = self.layout.pack(poses, trans)  # (k, w, d)
        m = self.cfg.max_dancers
        motion = torch.zeros(m, self.cfg.length, self.layout.dim)
        motion[: len(who)] = packed
        mask = torch.zeros(m, dtype=torch.bool)
        mask[: len(who)] = True
        return {
            "motion": motion,
            "music": torch.from_numpy(np.ascontiguousarray(seq.music.features[start:stop], dtype=np.float32)),
            "mask": mask,
            "group": torch.tensor(g, dtype=torch.long),
            "start": torch.tensor(start, dtype=torch.long),
        }


def collate(items: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    """Stack items into a batch (shapes in the module docstring)."""
    return {key: torch.stack([it[key] for it in items]) for key in items[0]}
