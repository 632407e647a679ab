"""Group metrics of GDanceR / GCD: GMR (group motion realism) and GMC (group motion correlation).

Dimension legend: ``g`` groups, ``n`` dancers, ``t`` frames, ``j`` joints (24), ``c`` channels (72).

GMR: the Frechet distance (:func:`troupe.metrics.frechet.fid`) between the group-level kinetic
features (:func:`troupe.metrics.kinetic.group_kinetic_features`, one 72-vector per group) of the
generated groups and of the real groups. Lower is better.

GMC: for each pair of dancers of a group, their per-frame kinetic features
(:func:`troupe.metrics.kinetic.frame_kinetic_features`, ``log(1 + 1.5 x)``, 72 per frame) are
aligned in time by dynamic time warping and their per-frame similarity is averaged along the
warping path; pairs are averaged within the group, groups over the set. Higher is better.
Choices, documented (measured on the synthetic data: dancers of one group, of different groups,
and a partner with shuffled frames, DTW band 2 s):

* Scale (``mode``). GCD's released code averages the *raw* dot product of the two feature vectors
  (``mode="raw"``): it has no upper bound (a more energetic partner scores higher than an
  identical one) and grows with the motion's energy. The cosine of the vectors times 100
  (``mode="cosine"``) makes identical dancers the maximum, 100, but hardly separates anything:
  every body moves its wrists more than its pelvis, so all vectors point alike (98.7 same group,
  92.7 different groups, 91.8 shuffled). The default, ``mode="centred"``, takes the cosine of the
  *deviations* of each dancer's features from that dancer's own mean over time, times 100: do the
  two dancers speed up and slow down, joint by joint, at the same moments? Identical dancers score
  100, the maximum; unrelated ones score near 0 (81 same group, 46 different groups, 22 shuffled;
  DTW's freedom to pick matching frames is what lifts unrelated pairs above 0). Range [-100, 100].
  Two zero vectors count as identical (1), a zero vector against another as 0.
* Alignment. GCD warps on world joint positions, so where the dancers stand and which way they face
  steers the path. We warp on the vectors that are compared (unit-normalised; squared Euclidean
  cost, i.e. ``2 - 2 cos``), so the score has the invariances of the kinetic features, with
  dtaidistance's C implementation, in a Sakoe-Chiba band of :data:`GMC_WINDOW_S` seconds: dancers
  of one group dance to the same music, so a delay or canon of up to a couple of seconds is
  matched, while an unconstrained path could pair a move with one ten seconds later (and costs
  t^2 instead of t x window). ``window_s=None`` removes the band.
"""

from __future__ import annotations

import itertools
from typing import Literal

import numpy as np
from dtaidistance import dtw_ndim

from troupe.metrics.frechet import fid
from troupe.metrics.kinetic import frame_kinetic_features

#: Half-width of the DTW band for GMC, in seconds (module docstring).
GMC_WINDOW_S = 2.0
GMC_SCALE = 100.0
GmcMode = Literal["centred", "cosine", "raw"]
GMC_MODES: tuple[str, ...] = ("centred", "cosine", "raw")


def gmr(generated_groups: np.ndarray, reference_groups: np.ndarray) -> float:
    """GMR: Frechet distance of group-level kinetic features, normalised by the reference set.

    Args:
        generated_groups: (g, 72) features of :func:`group_kinetic_features`, g >= 2.
        reference_groups: (g', 72) the same for the real groups, g' >= 2.

    Returns:
        The distance (float >= 0); NaN if either set has fewer than 2 groups.
    """
    return fid(generated_groups, reference_groups)


def subset_gmr(generated: dict[str, np.ndarray], reference: np.ndarray, size: int, draws: int = 200,
               seed: int = 0) -> dict[str, np.ndarray]:
    """GMR on random subsets of groups the size of a small test split: how far one such split's figure
    can be trusted.

    Args:
        generated: method name -> (g, 72) group features (:func:`troupe.metrics.kinetic.group_kinetic_features`), row i danced
            to the track of ``reference``'s row i.
        reference: (g, 72) the real groups' features.
        size: groups per subset, 2 <= size and 2 * size <= g.
        draws: how many subsets.
        seed: seed of the draws.

    Returns:
        method name -> (draws,) GMR of that method's groups on a subset against the real groups of the
        same subset, the same subsets for every method; and ``"real"``: the real groups of a second,
        disjoint subset against the first, what real dances of other tracks score.
    """
    g = reference.shape[0]
    if size < 2 or 2 * size > g:
        raise ValueError(f"subsets of {size} groups need 2 <= size and 2 * size <= {g} groups")
    for name, feats in generated.items():
        if feats.shape != reference.shape:
            raise ValueError(f"{name}: features {feats.shape} do not match the reference's {reference.shape}")
    rng = np.random.default_rng(seed)
    out = {name: np.empty(draws) for name in ("real", *generated)}
    for i in range(draws):
        order = rng.permutation(g)
        ref, other = order[:size], order[size:2 * size]
        out["real"][i] = gmr(reference[other], reference[ref])
        for name, feats in generated.items():
            out[name][i] = gmr(feats[ref], reference[ref])
    return out


def _prepare(features: np.ndarray, mode: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per-frame features (t, c) -> (compared vectors, their unit rows, which rows are non-zero)."""
    if mode not in GMC_MODES:
        raise ValueError(f"mode must be one of {GMC_MODES}, got {mode!r}")
    f = np.asarray(features, dtype=np.float64)
    if mode == "centred":
        f = f - f.mean(axis=0)
    norm = np.sqrt(np.einsum("tc,tc->t", f, f))[:, None]
    unit = np.divide(f, norm, out=np.zeros_like(f), where=norm > 0)
    return f, unit, norm[:, 0] > 0


def _prepared_pair(a: tuple, b: tuple, window: int | None, mode: str) -> float:
    (fa, ua, nonzero_a), (fb, ub, nonzero_b) = a, b
    path = np.asarray(dtw_ndim.warping_path(ua, ub, window=window, use_c=True), dtype=np.int64)  # (p, 2)
    ia, ib = path[:, 0], path[:, 1]
    if mode == "raw":
        return float(np.einsum("pc,pc->p", fa[ia], fb[ib]).mean())
    cos = np.einsum("pc,pc->p", ua[ia], ub[ib]) + (~nonzero_a[ia] & ~nonzero_b[ib])
    return GMC_SCALE * float(cos.mean())


def _window_frames(window_s: float | None, fps: int) -> int | None:
    return None if window_s is None else max(1, int(round(window_s * fps)))


def pair_correlation(features_a: np.ndarray, features_b: np.ndarray, fps: int,
                     window_s: float | None = GMC_WINDOW_S, mode: GmcMode = "centred") -> float:
    """GMC of one pair of dancers from their per-frame features (module docstring).

    Args:
        features_a, features_b: per-frame features (t, 72) and (t', 72) of the two dancers.
        fps: frames per second (turns ``window_s`` into frames).
        window_s: half-width of the DTW band in seconds; None for unconstrained warping.
        mode: "centred" (default), "cosine" or "raw" (GCD's dot product).

    Returns:
        The mean similarity along the warping path (float; in [-100, 100] for "centred",
        [0, 100] for "cosine" of non-negative features, unbounded for "raw").
    """
    return _prepared_pair(_prepare(features_a, mode), _prepare(features_b, mode), _window_frames(window_s, fps),
                          mode)


def gmc_from_features(frame_features: np.ndarray, fps: int, window_s: float | None = GMC_WINDOW_S,
                      mode: GmcMode = "centred") -> float:
    """GMC of one group from its dancers' per-frame features (n, t, 72): the mean of
    :func:`pair_correlation` over all pairs; NaN for a single dancer (no pair)."""
    prepared = [_prepare(f, mode) for f in frame_features]
    pairs = list(itertools.combinations(range(len(prepared)), 2))
    if not pairs:
        return float("nan")
    window = _window_frames(window_s, fps)
    return float(np.mean([_prepared_pair(prepared[a], prepared[b], window, mode) for a, b in pairs]))


def gmc(joints: np.ndarray, fps: int, window_s: float | None = GMC_WINDOW_S, mode: GmcMode = "centred",
        published_bug: bool = False) -> float:
    """GMC of one group: the mean of :func:`pair_correlation` over all pairs of its dancers.

    Args:
        joints: world joint positions (n, t, 24, 3), metres, t >= 3.
        fps: frames per second.
        window_s: half-width of the DTW band in seconds; None for unconstrained warping.
        mode: "centred" (default), "cosine" or "raw" (see :func:`pair_correlation`).
        published_bug: per-frame features with the AIST++ acceleration bug.

    Returns:
        The group's GMC (float); NaN for a single dancer (no pair).
    """
    return gmc_from_features(frame_kinetic_features(joints, fps, published_bug), fps, window_s, mode)
