"""Frechet distance between feature sets (FID_k, FID_g, GMR) and diversity (Div_k, Div_g).

Dimension legend: ``n`` samples (dancers or groups), ``c`` feature channels.

Both sets are first normalised with the *reference* (real) set's per-channel mean and standard
deviation (population std), as Bailando's and GCD's evaluation code do. Those divide by
``std + 1e-10``; on a channel that never varies in the reference (e.g. a geometric relation that
never fires) that turns any difference into ~1e10 and the distance into ~1e20. Here such channels
(std below :data:`MIN_STD`) are only centred, not scaled; every other channel is treated exactly as
in the published code.
"""

from __future__ import annotations

import warnings

import numpy as np
from scipy import linalg
from scipy.spatial.distance import pdist

#: Channels whose reference std is below this are centred but not scaled (module docstring).
MIN_STD = 1e-8
#: Diagonal offset added to both covariances when the matrix square root is not finite or the
#: product of the covariances is (near) singular, as in pytorch-fid / Bailando.
COV_EPS = 1e-6
#: Largest imaginary part (relative to the largest real entry) discarded as round-off.
IMAG_TOL = 1e-3
#: Fewest samples in a set for a covariance (FID, GMR) or a pairwise distance (Div); fewer give NaN.
MIN_SAMPLES = 2


def normalise_by_reference(reference: np.ndarray, *others: np.ndarray) -> tuple[np.ndarray, ...]:
    """Standardise ``reference`` (n, c) and each of ``others`` (m, c) with the reference's per-channel
    mean and population std. Returns new float64 arrays, reference first; inputs are not modified."""
    ref = np.asarray(reference, dtype=np.float64)
    mean = ref.mean(axis=0)
    std = ref.std(axis=0)
    scale = np.where(std < MIN_STD, 1.0, std)
    return tuple((np.asarray(x, dtype=np.float64) - mean) / scale for x in (ref, *others))


def _sqrtm_trace(product: np.ndarray) -> tuple[float, bool]:
    """(trace of sqrtm(product), ok) where ok is False if the root is unreliable."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", linalg.LinAlgWarning)
        warnings.simplefilter("ignore", RuntimeWarning)
        root = linalg.sqrtm(product)
    if not np.all(np.isfinite(root)):
        return float("nan"), False
    if np.iscomplexobj(root):
        scale = max(float(np.max(np.abs(root.real))), 1e-12)
        if float(np.max(np.abs(root.imag))) > IMAG_TOL * scale:
            return float(np.trace(root.real)), False
        root = root.real
    residual = np.linalg.norm(root @ root - product) / max(np.linalg.norm(product), 1e-12)
    return float(np.trace(root)), bool(residual < 1e-4)


def frechet_distance(mu1: np.ndarray, sigma1: np.ndarray, mu2: np.ndarray, sigma2: np.ndarray,
                     eps: float = COV_EPS) -> float:
    """Frechet distance between Gaussians N(mu1, sigma1) and N(mu2, sigma2):
    ``|mu1 - mu2|^2 + tr(sigma1 + sigma2 - 2 sqrtm(sigma1 sigma2))``.

    ``scipy.linalg.sqrtm`` of the product; if that is not finite, has a non-negligible imaginary
    part or does not square back to the product (a singular or near-singular product), it is
    recomputed with ``eps * I`` added to both covariances. Small imaginary parts are discarded.
    Round-off can make the result slightly negative for identical inputs; it is clamped at 0.

    Args:
        mu1, mu2: means (c,). sigma1, sigma2: covariances (c, c).

    Returns:
        The distance (a float >= 0), in squared feature units.
    """
    mu1, mu2 = np.atleast_1d(np.asarray(mu1, np.float64)), np.atleast_1d(np.asarray(mu2, np.float64))
    s1, s2 = np.atleast_2d(np.asarray(sigma1, np.float64)), np.atleast_2d(np.asarray(sigma2, np.float64))
    if mu1.shape != mu2.shape or s1.shape != s2.shape or s1.shape != (mu1.size, mu1.size):
        raise ValueError(f"shape mismatch: mu {mu1.shape} / {mu2.shape}, sigma {s1.shape} / {s2.shape}")
    tr_covmean, ok = _sqrtm_trace(s1 @ s2)
    if not ok:
        offset = np.eye(s1.shape[0]) * eps
        tr_covmean, _ = _sqrtm_trace((s1 + offset) @ (s2 + offset))
    diff = mu1 - mu2
    value = float(diff @ diff + np.trace(s1) + np.trace(s2) - 2.0 * tr_covmean)
    return max(value, 0.0)


def fid(generated: np.ndarray, reference: np.ndarray) -> float:
    """Frechet distance between two feature sets after normalising both by the reference.

    Args:
        generated: features (n, c) of the generated samples, n >= 2.
        reference: features (m, c) of the real samples, m >= 2.

    Returns:
        The distance (float >= 0); NaN if either set has fewer than :data:`MIN_SAMPLES` samples.
        With n <= c samples the covariance has rank at most n - 1 < c: it is singular, and the
        distance then depends on n as much as on the samples (``troupe.metrics.evaluate`` notes it).
    """
    gen, ref = np.asarray(generated, np.float64), np.asarray(reference, np.float64)
    if gen.ndim != 2 or ref.ndim != 2 or gen.shape[1] != ref.shape[1]:
        raise ValueError(f"features must be (n, c) with the same c, got {gen.shape} and {ref.shape}")
    if gen.shape[0] < MIN_SAMPLES or ref.shape[0] < MIN_SAMPLES:
        return float("nan")
    ref_n, gen_n = normalise_by_reference(ref, gen)
    return frechet_distance(gen_n.mean(axis=0), np.cov(gen_n, rowvar=False),
                            ref_n.mean(axis=0), np.cov(ref_n, rowvar=False))


def diversity(generated: np.ndarray, reference: np.ndarray) -> float:
    """Div: mean Euclidean distance over all unordered pairs of generated samples, after
    normalising them by the reference set's statistics (Bailando's ``calculate_avg_distance``).

    Args:
        generated: features (n, c), n >= 2. reference: features (m, c) that set the normalisation.

    Returns:
        The mean pairwise distance (float); NaN if fewer than 2 generated samples.
    """
    gen, ref = np.asarray(generated, np.float64), np.asarray(reference, np.float64)
    if gen.ndim != 2 or ref.ndim != 2 or gen.shape[1] != ref.shape[1]:
        raise ValueError(f"features must be (n, c) with the same c, got {gen.shape} and {ref.shape}")
    if gen.shape[0] < MIN_SAMPLES:
        return float("nan")
    _, gen_n = normalise_by_reference(ref, gen)
    return float(pdist(gen_n).mean())

