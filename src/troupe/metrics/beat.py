"""Beat alignment between dance and music: the FACT, Bailando and GCD ("MMC") variants.

Dimension legend: ``n`` dancers, ``t`` frames, ``j`` joints (24), ``b`` music beats.

All three score motion beats (local minima of joint speed, no smoothing unless stated) against
music beats (frame indices, e.g. :attr:`troupe.music.audio.MusicFeatures.beat_frames`) with a Gaussian
``exp(-d^2 / (2 sigma^2))`` of the distance ``d`` in frames to the nearest beat of the other kind.
Their published parameters are in frames at the rate each was published for; here they are
stored in seconds and converted with the data's ``fps``, so a 30 fps dance is scored like the
same dance at 60 fps:

* FACT: motion beats are strict minima of ``sum_j |p_t - p_{t-1}|`` within +-10 frames at
  60 fps (1/6 s); sigma 3 frames at 60 fps (50 ms); mean over motion beats.
* GCD ("MMC" in the AIOZ-GDance tables): FACT's motion beats (its code: +-5 frames at 30 fps);
  sigma 2.12 frames at 30 fps (70.7 ms); mean over motion beats, then over dancers.
* Bailando: motion beats are minima (+-1 frame) of ``mean_j |p_{k+1} - p_k|`` after a Gaussian
  filter of sigma 5 frames at 60 fps (83 ms); sigma 3 frames at 60 fps; mean over music beats.

Index conventions follow each source: FACT/GCD put the speed between frames t-1 and t at frame t
(speed 0 at frame 0), Bailando puts the speed between k and k+1 at frame k. A set of dancers is
scored per dancer; the functions return one score per dancer (the caller averages).

Music beats are whole frames at the dance's frame rate, as every definition has them: the
published evaluation code reads them from the beat one-hot column of its music features, which it
fills with librosa's ``beat_track`` on the onset envelope at the feature frame rate. troupe's
feature column holds the frame nearest each beat of :mod:`troupe.music.beat_tracker` instead
(:attr:`troupe.music.audio.MusicFeatures.beat_frames`), and ``troupe evaluate`` passes those: the same
definition on the same tracker as beat snapping, whose beats sit on the music's onsets where
librosa's at 30 fps drift with a tempo rounded to whole frames (``benchmarks/beats.py``). The float
beat times are not used here, since the motion beats are whole frames too; so scores are not
comparable digit for digit with tables computed on librosa's beats.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from troupe import skeleton

#: FACT: sigma 3 frames and a +-10-frame minimum window at 60 fps.
FACT_SIGMA_S = 3.0 / 60.0
FACT_ORDER_S = 10.0 / 60.0
#: GCD (AIOZ-GDance "MMC"): sigma 2.12 frames at 30 fps; motion beats as FACT (order 5 at 30 fps).
GCD_SIGMA_S = 2.12 / 30.0
#: Bailando: sigma 3 frames and a Gaussian speed filter of 5 frames, both at 60 fps.
BAILANDO_SIGMA_S = 3.0 / 60.0
BAILANDO_SMOOTH_S = 5.0 / 60.0


def _check(joints: np.ndarray) -> np.ndarray:
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim == 3:
        p = p[None]
    if p.ndim != 4 or p.shape[-2:] != (skeleton.NUM_JOINTS, 3) or p.shape[1] < 3:
        raise ValueError(f"joints must be (n, t >= 3, 24, 3) or (t, 24, 3), got {np.shape(joints)}")
    return p


def _frames(seconds: float, fps: int) -> float:
    return seconds * float(fps)


def fact_motion_beats(joints: np.ndarray, fps: int) -> list[np.ndarray]:
    """FACT's motion beats: strict local minima of the summed joint speed within +-order frames.

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres.
        fps: frames per second; the window is 10 frames at 60 fps, ``round(fps / 6)`` frames here.

    Returns:
        For each dancer, int64 frame indices (increasing). Speed at frame t is
        ``sum_j |p_t - p_{t-1}|`` (metres per frame), 0 at frame 0.
    """
    p = _check(joints)
    envelope = np.zeros(p.shape[:2])
    envelope[:, 1:] = np.linalg.norm(p[:, 1:] - p[:, :-1], axis=-1).sum(axis=-1)
    order = max(1, int(round(_frames(FACT_ORDER_S, fps))))
    rows, cols = argrelextrema(envelope, np.less, axis=1, order=order)
    return [cols[rows == i].astype(np.int64) for i in range(p.shape[0])]


def bailando_motion_beats(joints: np.ndarray, fps: int) -> list[np.ndarray]:
    """Bailando's motion beats: local minima of the mean joint speed after Gaussian smoothing.

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres.
        fps: frames per second; the filter's sigma is 5 frames at 60 fps (``fps / 12`` frames).

    Returns:
        For each dancer, int64 frame indices k: the speed between frames k and k+1 is a minimum.
    """
    p = _check(joints)
    speed = np.linalg.norm(p[:, 1:] - p[:, :-1], axis=-1).mean(axis=-1)  # (n, t-1)
    speed = gaussian_filter1d(speed, _frames(BAILANDO_SMOOTH_S, fps), axis=1)
    rows, cols = argrelextrema(speed, np.less, axis=1)
    return [cols[rows == i].astype(np.int64) for i in range(p.shape[0])]


def _nearest_distance(points: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """Distance (frames) from each of ``points`` to the nearest of the sorted ``targets``."""
    idx = np.searchsorted(targets, points)
    left = targets[np.clip(idx - 1, 0, targets.size - 1)]
    right = targets[np.clip(idx, 0, targets.size - 1)]
    return np.minimum(np.abs(points - left), np.abs(points - right)).astype(np.float64)


def _gaussian_score(points: np.ndarray, targets: np.ndarray, sigma: float) -> float:
    d = _nearest_distance(points, targets)
    return float(np.mean(np.exp(-(d ** 2) / (2.0 * sigma ** 2))))


def _music_beats(music_beats: np.ndarray, num_frames: int) -> np.ndarray:
    beats = np.unique(np.asarray(music_beats, dtype=np.int64).reshape(-1))
    return beats[(beats >= 0) & (beats < num_frames)]


def beat_align_fact(joints: np.ndarray, music_beats: np.ndarray, fps: int) -> np.ndarray:
    """FACT's beat alignment score per dancer: mean over motion beats of exp(-d^2 / (2 sigma^2)),
    d the distance to the nearest music beat, sigma = 3 frames at 60 fps (0.05 s).

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres.
        music_beats: music beat frame indices (b,) at ``fps``.
        fps: frames per second.

    Returns:
        float64 (n,) in [0, 1]: 0 for a dancer without motion beats; NaN if there is no music beat.
    """
    return _motion_side(fact_motion_beats(joints, fps), music_beats, _check(joints).shape[1],
                        _frames(FACT_SIGMA_S, fps))


def beat_align_gcd(joints: np.ndarray, music_beats: np.ndarray, fps: int) -> np.ndarray:
    """GCD's beat alignment per dancer (reported as MMC on AIOZ-GDance; average it over dancers):
    FACT's motion beats and averaging, sigma = 2.12 frames at 30 fps (0.0707 s).

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres.
        music_beats: music beat frame indices (b,) at ``fps``.
        fps: frames per second.

    Returns:
        float64 (n,) in [0, 1]: 0 for a dancer without motion beats; NaN if there is no music beat.
    """
    return _motion_side(fact_motion_beats(joints, fps), music_beats, _check(joints).shape[1],
                        _frames(GCD_SIGMA_S, fps))


def _motion_side(motion: list[np.ndarray], music_beats: np.ndarray, num_frames: int, sigma: float) -> np.ndarray:
    music = _music_beats(music_beats, num_frames)
    if music.size == 0:
        return np.full(len(motion), np.nan)
    return np.array([_gaussian_score(m, music, sigma) if m.size else 0.0 for m in motion])


def beat_align_bailando(joints: np.ndarray, music_beats: np.ndarray, fps: int) -> np.ndarray:
    """Bailando's beat alignment score per dancer: mean over music beats of exp(-d^2 / (2 sigma^2)),
    d the distance to the nearest motion beat (:func:`bailando_motion_beats`), sigma = 3 frames at
    60 fps (0.05 s).

    Args:
        joints: world joint positions (n, t, 24, 3) or (t, 24, 3), metres.
        music_beats: music beat frame indices (b,) at ``fps``.
        fps: frames per second.

    Returns:
        float64 (n,) in [0, 1]: 0 for a dancer without motion beats; NaN if there is no music beat.
    """
    motion = bailando_motion_beats(joints, fps)
    music = _music_beats(music_beats, _check(joints).shape[1])
    if music.size == 0:
        return np.full(len(motion), np.nan)
    sigma = _frames(BAILANDO_SIGMA_S, fps)
    return np.array([_gaussian_score(music, m, sigma) if m.size else 0.0 for m in motion])
