"""Beat snapping: nudge each generated dancer in time so its kinematic beats land on the music's.

A dance's kinematic beats are the moments its body is slowest (local minima of the mean joint
speed); in real dancing many of them fall on the music's beats. Snapping finds them as the field's
beat alignment score defines a motion beat (Bailando: the speed smoothed by a Gaussian of 83 ms,
:data:`troupe.metrics.beat.BAILANDO_SMOOTH_S`), to a fraction of a frame
(:func:`kinematic_beat_times`), so that a beat moved onto the music is where the score looks for it.

The model places kinematic beats near the music's beats but not on them. Snapping re-times each
dancer separately with a monotone time warp through anchors (music beat,
kinematic beat): every music beat with a kinematic beat within ``max_shift_s`` is paired with the
nearest one (each kinematic beat used once), and pairs are kept in time order while the playback
rate between consecutive anchors stays within ``1 +- max_rate_change``. The warp through the anchors
is a monotone cubic (:func:`warp_times`), so the playback rate changes smoothly: a rate that jumps
at an anchor would move the body's slowest moment off it. The warp keeps the first and last
frames, so the dance still starts and ends with the music. Nothing is added or removed:
the same motion plays slightly faster or slower between beats. A speed minimum is where a rate
change is least visible.

Legend: ``n`` dancers, ``t`` frames; times in frames at ``fps`` unless a name says seconds.
"""

from __future__ import annotations

import numpy as np
import torch
from scipy.interpolate import PchipInterpolator

from troupe import skeleton, spill
from troupe.constants import MAX_SHIFT_S
from troupe.motion import MIN_BEAT_GAP_S, mean_joint_speed, speed_minima
from troupe.metrics.beat import BAILANDO_SMOOTH_S

#: The playback rate between anchors stays within 1 +- this.
MAX_RATE_CHANGE = 0.35


def kinematic_beat_times(joints: np.ndarray, fps: float, smooth_s: float = BAILANDO_SMOOTH_S) -> np.ndarray:
    """Kinematic beats of one dancer from world joints (t, 24, 3), m, to a fraction of a frame:
    times (k,) float64 in frames, increasing, at least MIN_BEAT_GAP_S apart.

    The mean joint speed between frames i and i + 1 belongs to time i + 0.5; it is smoothed by a
    Gaussian of ``smooth_s`` seconds, and each local minimum is refined by the parabola through
    it and its two neighbours (at most half a frame either way).
    """
    if len(joints) < 4:
        return np.zeros(0)
    speed, k = speed_minima(mean_joint_speed(joints, fps).astype(np.float64), smooth_s * fps, fps)
    k = k[(k > 0) & (k < len(speed) - 1)]
    before, at, after = speed[k - 1], speed[k], speed[k + 1]
    curve = before - 2.0 * at + after
    delta = np.where(curve > 0, 0.5 * (before - after) / np.where(curve > 0, curve, 1.0), 0.0)
    return k + 0.5 + np.clip(delta, -0.5, 0.5)


def snap_anchors(kinematic: np.ndarray, music: np.ndarray, frames: int, fps: float,
                 max_shift_s: float = MAX_SHIFT_S, max_rate_change: float = MAX_RATE_CHANGE) -> np.ndarray:
    """The warp's anchors (a, 2) float: rows (output frame, source frame), first (0, 0), last
    (frames - 1, frames - 1), both columns strictly increasing.

    ``kinematic`` (k,) and ``music`` (m,) are beat frames in [0, frames).
    """
    last = float(frames - 1)
    anchors = [(0.0, 0.0)]
    kin = np.unique(np.asarray(kinematic, dtype=np.float64))
    beats = np.unique(np.asarray(music, dtype=np.float64))
    beats = beats[(beats > 0) & (beats < last)]
    if frames < 3 or kin.size == 0 or beats.size == 0:
        return np.array([(0.0, 0.0), (last, last)])
    idx = np.clip(np.searchsorted(kin, beats), 1, max(kin.size - 1, 1))
    left, right = kin[idx - 1], kin[np.minimum(idx, kin.size - 1)]
    nearest = np.where(np.abs(beats - left) <= np.abs(beats - right), left, right)
    gap = np.abs(nearest - beats)
    ok = gap <= max_shift_s * fps
    # each kinematic beat pairs with the nearest music beat only
    order = np.argsort(gap, kind="stable")
    used: set[float] = set()
    for i in order:
        if ok[i] and nearest[i] in used:
            ok[i] = False
        elif ok[i]:
            used.add(float(nearest[i]))
    lo, hi = 1.0 - max_rate_change, 1.0 + max_rate_change
    for b, k in zip(beats[ok], nearest[ok]):
        b0, k0 = anchors[-1]
        if not (b > b0 and k > k0 and k < last and lo <= (k - k0) / (b - b0) <= hi
                and lo <= (last - k) / (last - b) <= hi):
            continue
        anchors.append((float(b), float(k)))
    anchors.append((last, last))
    return np.array(anchors)


def warp_times(anchors: np.ndarray, frames: int, max_rate_change: float = MAX_RATE_CHANGE) -> np.ndarray:
    """The warp through ``anchors`` (a, 2) (rows output frame, source frame, both increasing, from
    (0, 0) to (frames - 1, frames - 1)) read at every output frame: (frames,) float64.

    A monotone cubic (PCHIP) through the anchors, so the rate has no jumps; between two anchors
    where the cubic's frame-to-frame rate would leave ``1 +- max_rate_change`` (a short gap
    between two different rates), the straight line is used instead, whose rate is within the
    limit by :func:`snap_anchors`' choice.
    """
    out = np.arange(frames, dtype=np.float64)
    if len(anchors) < 3:
        return np.interp(out, anchors[:, 0], anchors[:, 1])
    smooth = PchipInterpolator(anchors[:, 0], anchors[:, 1])(out)
    straight = np.interp(out, anchors[:, 0], anchors[:, 1])
    segment = np.clip(np.searchsorted(anchors[:, 0], out, side="right") - 1, 0, len(anchors) - 2)
    rate = np.diff(smooth, prepend=smooth[0] - 1.0)
    bad = np.abs(rate - 1.0) > max_rate_change
    # a frame's rate spans the step from the frame before: a bad step condemns both segments
    worst = np.zeros(len(anchors) - 1, dtype=bool)
    worst[segment[bad]] = True
    worst[np.clip(segment[bad] - 1, 0, None)] = True
    return np.where(worst[segment], straight, smooth)


def snap_times(kinematic: np.ndarray, music: np.ndarray, frames: int, fps: float, **limits) -> np.ndarray:
    """The source frame (fractional) to show at each output frame: (frames,) float64, increasing,
    from 0 to frames - 1. ``limits``: ``max_shift_s`` / ``max_rate_change`` of :func:`snap_anchors`."""
    a = snap_anchors(kinematic, music, frames, fps, **limits)
    return warp_times(a, frames, limits.get("max_rate_change", MAX_RATE_CHANGE))


def resample(x: np.ndarray, times: np.ndarray) -> np.ndarray:
    """``x`` (t, ...) read at fractional frames ``times`` (u,) by linear interpolation: (u, ...)."""
    x = np.asarray(x)
    i0 = np.clip(np.floor(times).astype(np.int64), 0, len(x) - 1)
    i1 = np.minimum(i0 + 1, len(x) - 1)
    w = (times - i0).reshape(-1, *([1] * (x.ndim - 1))).astype(np.float32 if x.dtype == np.float32 else np.float64)
    return ((1.0 - w) * x[i0] + w * x[i1]).astype(x.dtype, copy=False)


def dancer_times(joints: np.ndarray, music: np.ndarray, fps: float, **limits) -> np.ndarray:
    """:func:`snap_times` for one dancer's world joints (t, 24, 3), m: (t,) source frames."""
    return snap_times(kinematic_beat_times(joints, fps), music, len(joints), fps, **limits)


def snap_joints(joints: np.ndarray, music: np.ndarray, fps: float, **limits) -> np.ndarray:
    """Beat snapping of finished dances given as world joints (n, t, 24, 3), m (each dancer
    re-timed on its own, joints interpolated linearly): a new array of the same shape. ``music``:
    beat frames; ``limits`` as in :func:`snap_anchors`. Used to snap the baselines too, so that a
    comparison can separate what snapping adds from what the model does."""
    j = np.asarray(joints)
    return np.stack([resample(d, dancer_times(d, music, fps, **limits)) for d in j]) if len(j) else j.copy()


def snap_dance(rot6d: np.ndarray, contacts: np.ndarray, height: np.ndarray, root_xz: np.ndarray,
               music: np.ndarray, frames: int, fps: float, chunks: list[slice]) -> None:
    """Beat snapping of a dance while it is generated, in place on its first ``frames`` frames:
    6D rotations (n, >= frames, 144), contacts (n, >= frames, 4), root height (n, >= frames) m and
    floor path (n, frames, 2) m. Joints come from forward kinematics one dancer chunk of ``chunks``
    at a time (the arrays may be scratch files: :mod:`troupe.spill`)."""
    for part in chunks:
        d6 = np.asarray(rot6d[part, :frames])
        root = np.stack((root_xz[part, :, 0], height[part, :frames], root_xz[part, :, 1]), axis=-1)
        mats = skeleton.sixd_to_matrix(torch.from_numpy(d6).reshape(*d6.shape[:2], skeleton.NUM_JOINTS, 6))
        joints = skeleton.forward_kinematics(mats, torch.from_numpy(root)).numpy()
        for i, d in enumerate(range(part.start, part.stop)):
            times = dancer_times(joints[i], music, fps)
            rot6d[d, :frames] = resample(d6[i], times)
            contacts[d, :frames] = resample(np.asarray(contacts[d, :frames]), times)
            height[d, :frames] = resample(height[d, :frames], times)
            root_xz[d] = resample(root_xz[d], times)
        spill.release(rot6d, contacts)
