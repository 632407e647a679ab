"""How generation cuts a track into model windows and schedules the dancers in them.

Pure functions of frame counts and positions: the window starts (hop half a window), the
cross-fade weights of overlapping windows, and the colouring of the dancers' k-nearest-neighbour
graph that orders the global motion predictor's passes (:mod:`troupe.generate.generator`).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def window_starts(total: int, window: int) -> list[int]:
    """Window start frames: hop half a window, the last window ends at ``total`` (total >= window)."""
    hop = max(1, window // 2)
    starts = list(range(0, total - window + 1, hop))
    if starts[-1] != total - window:
        starts.append(total - window)
    return starts


def blend_weights(starts: list[int], window: int) -> list[np.ndarray]:
    """Per-window frame weights (window,) that cross-fade linearly and sum to 1 on every frame.

    Each window ramps up over its overlap with the previous one and down over its overlap
    with the next; the ramps are then normalised by their per-frame sum (the last window
    may overlap two others).
    """
    raw = []
    for i, s in enumerate(starts):
        w = np.ones(window)
        if i > 0:
            overlap = starts[i - 1] + window - s
            w[:overlap] = np.minimum(w[:overlap], (np.arange(overlap) + 0.5) / overlap)
        if i + 1 < len(starts):
            overlap = s + window - starts[i + 1]
            w[window - overlap:] = np.minimum(w[window - overlap:], 1 - (np.arange(overlap) + 0.5) / overlap)
        raw.append(w)
    total = np.zeros(starts[-1] + window)
    for s, w in zip(starts, raw):
        total[s:s + window] += w
    return [(w / total[s:s + window]).astype(np.float32) for s, w in zip(starts, raw)]


def colour_graph(pos: np.ndarray, k: int) -> np.ndarray:
    """Greedy colouring (largest degree first) of the symmetric k-NN graph of points (n, 2) -> (n,) ints."""
    n = len(pos)
    if n == 1:
        return np.zeros(1, dtype=np.int64)
    kk = min(k, n - 1)
    _, idx = cKDTree(pos).query(pos, kk + 1)
    nbrs = [set() for _ in range(n)]
    for i, row in enumerate(np.atleast_2d(idx)):
        for j in row[1:]:
            nbrs[i].add(int(j))
            nbrs[int(j)].add(i)
    colour = np.full(n, -1, dtype=np.int64)
    for i in sorted(range(n), key=lambda v: -len(nbrs[v])):
        used = {colour[j] for j in nbrs[i]}
        c = 0
        while c in used:
            c += 1
        colour[i] = c
    return colour
