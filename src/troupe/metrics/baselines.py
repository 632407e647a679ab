"""The two baselines anyone would try first, for any music: random training clips and retrieval.

- ``random`` -- a random training group's dance (its dancers, repeated if too few);
- ``retrieval`` -- the training group whose music features (mean and spread over time) are
  nearest to the music's, after scaling each feature by its spread over the training set.

Either is looped to the music's length and moved so its dancers start at the given floor
positions. Used by ``benchmarks/quality.py`` (the synthetic test split) and ``benchmarks/songs.py``
(any audio file). Legend: ``n`` dancers, ``t`` frames.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from troupe import skeleton
from troupe.data import gdance
from troupe.music.audio import MusicFeatures

KINDS: tuple[str, ...] = ("random", "retrieval")


def placed(seq: gdance.GroupSequence, starts: np.ndarray, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Joints (n, frames, 24, 3), metres, of ``seq``'s dancers looped to ``frames`` and moved to start at
    ``starts`` (n, 2) (x, z); dancers are drawn with replacement when ``seq`` has fewer than n."""
    n = len(starts)
    who = np.arange(seq.num_dancers) if seq.num_dancers >= n else rng.integers(0, seq.num_dancers, n)
    who = who[:n]
    idx = np.arange(frames) % seq.num_frames
    poses, trans = seq.smpl_poses[who][:, idx], seq.root_trans[who][:, idx].copy()
    trans[..., [0, 2]] += (starts - trans[:, 0, [0, 2]])[:, None, :]
    return skeleton.smpl_to_joints(poses, trans)


def music_signature(music: MusicFeatures) -> np.ndarray:
    """Per-feature mean and standard deviation over time: (2 f,)."""
    f = music.features
    return np.concatenate((f.mean(0), f.std(0)))


class Baselines:
    """Baseline dances drawn from a training split (a list of :class:`~troupe.data.gdance.GroupSequence`)."""

    def __init__(self, train: Sequence[gdance.GroupSequence]):
        if not train:
            raise ValueError("the baselines need at least one training group")
        self.train = list(train)
        sigs = np.stack([music_signature(s.music) for s in self.train])
        self._mu, self._sd = sigs.mean(0), sigs.std(0) + 1e-6
        self._sigs = (sigs - self._mu) / self._sd

    def source(self, kind: str, music: MusicFeatures, rng: np.random.Generator) -> gdance.GroupSequence:
        """The training group a baseline of ``kind`` dances for ``music``."""
        if kind == "random":
            return self.train[int(rng.integers(len(self.train)))]
        if kind == "retrieval":
            d = ((self._sigs - (music_signature(music) - self._mu) / self._sd) ** 2).sum(1)
            return self.train[int(np.argmin(d))]
        raise ValueError(f"unknown baseline {kind!r}; choose from {', '.join(KINDS)}")

    def dance(self, kind: str, music: MusicFeatures, starts: np.ndarray, frames: int,
              rng: np.random.Generator) -> np.ndarray:
        """Joints (n, frames, 24, 3) of the ``kind`` baseline for ``music``, starting at ``starts`` (n, 2)."""
        return placed(self.source(kind, music, rng), np.asarray(starts, dtype=np.float64), frames, rng)
