"""Where the dancers start: named formations, a user's JSON file, or a Gaussian mixture fitted
to the training data (saved in the checkpoint as plain arrays).

Positions are floor coordinates (n, 2) = (x, z) in metres, y up, the audience at +z.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from troupe.errors import TroupeError

#: Two dancers' pelvises closer than this (m) would put their bodies inside each other.
BODY_WIDTH = 0.5
#: Default distance between neighbours in the named formations (m): the training data's (data/synth400's
#: groups start with their nearest neighbours 1.5-1.76 m apart, median 1.5).
FORMATION_SPACING = 1.5
FORMATIONS: tuple[str, ...] = ("line", "circle", "grid", "random", "rows")
#: Above this many dancers the default start is :func:`crowd_rows`, not the training data's mixture: the
#: training groups had 2-8 dancers, and the mixture widened for hundreds stretches its line component
#: (weight 0.31, 2.4 m by 3 cm) into single files trailing out to the sides (300 dancers: 87 m wide).
CROWD_DANCERS = 10
#: Columns over rows of :func:`crowd_rows` (with rows sqrt(3)/2 spacing apart, the block is about 4:3 in
#: metres, which a camera 30-40 degrees up fills in a 16:9 frame).
CROWD_ASPECT = 1.15


def formation(name: str, n: int, spacing: float = FORMATION_SPACING, seed: int = 0) -> np.ndarray:
    """Centred start positions (n, 2) of a named formation, neighbours ``spacing`` apart."""
    if n < 1:
        raise TroupeError(f"need at least one dancer, got {n}")
    i = np.arange(n, dtype=np.float64)
    if name == "line":
        pts = np.stack(((i - (n - 1) / 2) * spacing, np.zeros(n)), 1)
    elif name == "circle":
        radius = spacing / (2 * math.sin(math.pi / n)) if n > 1 else 0.0
        ang = 2 * math.pi * i / n
        pts = np.stack((radius * np.sin(ang), radius * np.cos(ang)), 1)
    elif name == "grid":
        cols = int(math.ceil(math.sqrt(n)))
        pts = np.stack((i % cols, -(i // cols)), 1) * spacing
    elif name == "rows":
        pts = crowd_rows(n, spacing)
    elif name == "random":
        pts = _dart_throw(lambda rng, k: rng.uniform(-0.5, 0.5, (k, 2)) * math.sqrt(n) * spacing * 1.6,
                          n, spacing * 0.8, np.random.default_rng(seed))
    else:
        raise TroupeError(f"unknown formation {name!r}; choose from {', '.join(FORMATIONS)}")
    return (pts - pts.mean(0, keepdims=True)).astype(np.float32)


def crowd_rows(n: int, spacing: float = FORMATION_SPACING) -> np.ndarray:
    """Positions (n, 2) m of a crowd in staggered rows, front row at +z: a triangular lattice, every
    neighbour ``spacing`` apart, each row shifted half a spacing against the one in front, so that a
    dancer stands in the gap between two in front of it, and a raised camera sees every dancer (at
    32 degrees up none is hidden at 100-1000 dancers). About :data:`CROWD_ASPECT` times as many
    columns as rows; the last row, if short, in the middle (on the lattice). Not centred: :func:`formation`
    centres it.
    """
    row_gap = spacing * math.sqrt(3) / 2
    rows = max(1, round(math.sqrt(n / CROWD_ASPECT)))
    cols = math.ceil(n / rows)
    rows = math.ceil(n / cols)
    r, c = np.divmod(np.arange(n), cols)
    shift = np.where(r == rows - 1, (cols - (n - (rows - 1) * cols)) // 2, 0)  # the short last row's first column
    x = (c + shift + 0.5 * (r % 2)) * spacing
    return np.stack((x, -r * row_gap), 1)


def _dart_throw(draw, n: int, min_dist: float, rng: np.random.Generator, max_tries: int = 200_000) -> np.ndarray:
    """Accept candidates from ``draw(rng, k) -> (k, 2)`` at least ``min_dist`` from all accepted ones.

    After many rejections in a row the candidates are spread wider (so any n fits).
    """
    placed = np.zeros((0, 2))
    scale, misses, tries = 1.0, 0, 0
    while len(placed) < n:
        cand = draw(rng, 64) * scale
        for c in cand:
            tries += 1
            if len(placed) == 0 or np.min(np.sum((placed - c) ** 2, axis=1)) >= min_dist ** 2:
                placed = np.vstack((placed, c))
                misses = 0
                if len(placed) == n:
                    break
            else:
                misses += 1
        if misses > 256:
            scale, misses = scale * 1.25, 0
        if tries > max_tries:
            raise TroupeError(f"could not place {n} dancers {min_dist} m apart")
    return placed


def check_spacing(pos: np.ndarray, min_dist: float = BODY_WIDTH) -> None:
    """Raise TroupeError naming the first pair of dancers closer than ``min_dist`` (m)."""
    from scipy.spatial import cKDTree

    pairs = cKDTree(pos).query_pairs(min_dist, output_type="ndarray")
    if len(pairs):
        i, j = sorted(pairs[0])
        d = float(np.linalg.norm(pos[i] - pos[j]))
        raise TroupeError(f"dancers {i} and {j} start {d:.2f} m apart, closer than a body width ({min_dist} m); "
                          "spread the start positions out")


def load_start_file(path: str | Path, dancers: int | None = None) -> np.ndarray:
    """Read a JSON list of [x, z] pairs (metres) -> (n, 2); checks count, values and spacing."""
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise TroupeError(f"start file {path} not found") from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise TroupeError(f"{path}: not a JSON list of [x, z] positions ({type(exc).__name__})") from None
    try:
        pos = np.asarray(data, dtype=np.float64)
    except (TypeError, ValueError):
        raise TroupeError(f"{path}: expected a list of [x, z] pairs of numbers") from None
    if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) == 0:
        raise TroupeError(f"{path}: expected a non-empty list of [x, z] pairs, got shape {pos.shape}")
    if not np.isfinite(pos).all() or np.abs(pos).max() > 1e4:
        raise TroupeError(f"{path}: positions must be finite numbers of metres (|x|, |z| <= 10000)")
    if dancers is not None and len(pos) != dancers:
        raise TroupeError(f"{path} lists {len(pos)} positions but --dancers is {dancers}")
    check_spacing(pos)
    return pos.astype(np.float32)


def fit_start_mixture(groups: list[np.ndarray], max_components: int = 8, seed: int = 0) -> dict:
    """Fit a Gaussian mixture to start positions relative to their group's centre.

    Args:
        groups: one (n_i, 2) array of start positions (m) per training group.
    Returns:
        plain data (lists) for a checkpoint: weights (c,), means (c, 2), covariances (c, 2, 2),
        and the typical group spread ``median_dancers``.
    """
    from sklearn.mixture import GaussianMixture

    rel = np.concatenate([g - g.mean(0, keepdims=True) for g in groups])
    k = int(max(1, min(max_components, len(rel) // 10)))
    gmm = GaussianMixture(k, covariance_type="full", random_state=seed, reg_covar=1e-3).fit(rel)
    return {"weights": gmm.weights_.tolist(), "means": gmm.means_.tolist(),
            "covariances": gmm.covariances_.tolist(),
            "median_dancers": float(np.median([len(g) for g in groups]))}


def sample_start_positions(mixture: dict, n: int, seed: int = 0, min_dist: float = 1.0) -> np.ndarray:
    """Draw n start positions (n, 2) from a fitted mixture, at least ``min_dist`` m apart.

    For more dancers than the training groups had, the mixture is widened by
    sqrt(n / median group size), so the crowd keeps the training density.
    """
    weights = np.asarray(mixture["weights"], dtype=np.float64)
    means = np.asarray(mixture["means"], dtype=np.float64)
    chol = np.linalg.cholesky(np.asarray(mixture["covariances"], dtype=np.float64))
    spread = math.sqrt(max(1.0, n / max(mixture.get("median_dancers", 1.0), 1.0)))

    def draw(rng, k):
        comp = rng.choice(len(weights), size=k, p=weights / weights.sum())
        eps = rng.standard_normal((k, 2))
        return (means[comp] + np.einsum("kab,kb->ka", chol[comp], eps)) * spread

    pts = _dart_throw(draw, n, min_dist, np.random.default_rng(seed))
    return (pts - pts.mean(0, keepdims=True)).astype(np.float32)


def default_start(n: int, mixture: dict | None, seed: int = 0) -> np.ndarray:
    """Where n dancers start when nothing is asked for (n, 2) m: up to :data:`CROWD_DANCERS`, drawn from
    the checkpoint's start ``mixture`` (:func:`sample_start_positions`; a grid without one); a crowd
    beyond that, in :func:`crowd_rows` at the data's spacing."""
    if n > CROWD_DANCERS:
        return formation("rows", n)
    if mixture:
        return sample_start_positions(mixture, n, seed=seed)
    return formation("grid", n, seed=seed)
