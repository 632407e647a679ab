"""Travel by stepping: footfalls placed along a travelling (or turning) dancer's path.

Where a dancer's pelvis travels (its 1-s smoothed floor speed above :data:`TRAVEL_SPEED`: a walk
to a keyframe, a formation change, the global motion predictor's own travel) or, with the turn plan's turns,
it turns (faster than :data:`TURN_SPEED_DEG`: a pivot or a spin, :mod:`troupe.model.turn_plan`), foot locking does
not hold the generated feet: they slide with the body, since a hold is on a short leash
(:mod:`troupe.generate.footlock`), and travel reads as gliding. Instead the feet are placed, as the
synthetic data's walks place them (:mod:`troupe.synth.performer`):

- footfalls alternate left and right on the music's beats (on half beats where a step a beat
  long would be longer than :data:`MAX_STEP_M`; every other beat where beats come faster than
  :data:`MIN_STEP_S`);
- each foot is planted where the pelvis will be halfway through that foot's stance, plus the
  dancer's own offset of that foot from its pelvis (in the pelvis's heading frame, so stance
  width and turn-out are the dancer's), and stays there for the whole stance;
- between two plants it swings on an arc :data:`LIFT_M` high; both feet are down for
  :data:`DOUBLE_SUPPORT` of each step.

The result is ankle targets and weights for the foot locking's IK, eased in and out over
:data:`EASE_FRAMES` frames at the ends of a travel. Pure NumPy. Legend: ``n`` dancers, ``t``
frames; legs in the order of :data:`troupe.generate.footlock.LEGS` (left, right).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_closing, uniform_filter1d

#: A dancer travels where its 1-s smoothed floor speed is above this (m/s). The synthetic data's
#: dancing in place peaks at 0.2 (sways and side steps over a second), its walks at 0.5-1.3.
TRAVEL_SPEED = 0.3
#: A dancer also steps where it turns faster than this (degrees/s, over 1 s): its feet are planted around it at
#: the heading it has turned to, as the data's pivots and spins step round, instead of being held where the turn
#: left them. The synthetic data's turning moves turn at 68-164 degrees/s on average (pivot half, paddle turn).
TURN_SPEED_DEG = 60.0
#: Shortest travel (s) that is stepped; gaps shorter than :data:`MERGE_GAP_S` between two are closed.
MIN_TRAVEL_S = 0.5
MERGE_GAP_S = 0.5
#: Longest step (m, one foot's plant to the other's), the data's walks' limit.
MAX_STEP_M = 0.8
#: Steps are no quicker than this (s); faster beats step every other beat.
MIN_STEP_S = 0.25
#: Step period (s) without beats.
DEFAULT_STEP_S = 0.5
#: Height (m) of a swinging ankle's arc above its planted height.
LIFT_M = 0.08
#: Share of a step during which both feet are planted.
DOUBLE_SUPPORT = 0.3
#: Frames over which stepping eases in before a travel and out after it.
EASE_FRAMES = 8
#: Limits (m) on a foot's offset from its pelvis when planted: sideways (towards its own side), and forwards.
LATERAL_M = (0.04, 0.25)
FORWARD_M = 0.12


def smoothed_speed(root_xz: np.ndarray, fps: float) -> np.ndarray:
    """Speed (t,) m/s of a floor path (t, 2) m smoothed over 1 s."""
    smooth = uniform_filter1d(np.asarray(root_xz, np.float64), size=max(1, int(round(fps))), axis=0, mode="nearest")
    return np.linalg.norm(np.gradient(smooth, axis=0), axis=-1) * fps


def turn_rate(heading: np.ndarray, fps: float) -> np.ndarray:
    """Turning speed (t,) radians/s of an unwrapped heading (t,) radians, smoothed over 1 s."""
    smooth = uniform_filter1d(np.asarray(heading, np.float64), size=max(1, int(round(fps))), mode="nearest")
    return np.abs(np.gradient(smooth)) * fps if len(smooth) > 1 else np.zeros(len(smooth))


def travel_segments(root_xz: np.ndarray, fps: float, speed: np.ndarray | None = None,
                    heading: np.ndarray | None = None) -> list[tuple[int, int]]:
    """Frame ranges [a, b) where a floor path (t, 2) m travels, or where its dancer turns (``heading`` (t,)
    radians, unwrapped, faster than :data:`TURN_SPEED_DEG` over 1 s; module docstring); ``speed``: its
    :func:`smoothed_speed`, if already known."""
    if len(root_xz) < 3:
        return []
    moving = (smoothed_speed(root_xz, fps) if speed is None else speed) > TRAVEL_SPEED
    if heading is not None:
        moving |= turn_rate(heading, fps) > np.radians(TURN_SPEED_DEG)
    gap = int(round(MERGE_GAP_S * fps))
    if gap > 0:
        moving = binary_closing(np.concatenate(([False] * gap, moving, [False] * gap)),
                                structure=np.ones(gap + 1, bool))[gap:-gap]
    edges = np.flatnonzero(np.diff(np.concatenate(([0], moving.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2]) if b - a >= MIN_TRAVEL_S * fps]


def footfalls(a: int, b: int, beats: np.ndarray | None, top_speed: float, fps: float) -> np.ndarray:
    """Footfall frames (float, increasing) covering the travel [a, b): one before ``a`` and one after
    ``b``, alternate feet, on the beats (``beats``: frames, float; None or too few: a steady
    :data:`DEFAULT_STEP_S`), halved or doubled to keep a step under :data:`MAX_STEP_M` at
    ``top_speed`` (m/s) and no quicker than :data:`MIN_STEP_S`."""
    beats = None if beats is None or len(beats) < 2 else np.asarray(beats, np.float64)
    period = float(np.median(np.diff(beats))) if beats is not None else DEFAULT_STEP_S * fps  # frames
    per_beat = 1.0
    while top_speed * period * per_beat / fps > MAX_STEP_M and period * per_beat / 2 >= MIN_STEP_S * fps:
        per_beat /= 2
    while period * per_beat < MIN_STEP_S * fps:
        per_beat *= 2
    step = period * per_beat
    if beats is None:
        grid = np.arange(a - step, b + 2 * step, step)
    else:  # the beat grid, extended past its ends at its median period, subdivided or thinned
        lo, hi = a - 2 * step, b + 2 * step
        head = beats[0] - period * np.arange(int(np.ceil(max(0.0, beats[0] - lo) / period)), 0, -1)
        tail = beats[-1] + period * np.arange(1, int(np.ceil(max(0.0, hi - beats[-1]) / period)) + 1)
        grid = np.concatenate((head, beats, tail))
        if per_beat < 1:
            parts = int(round(1 / per_beat))
            grid = (grid[:-1, None] + np.diff(grid)[:, None] * np.arange(parts) / parts).ravel()
        elif per_beat > 1:
            grid = grid[::int(round(per_beat))]
    first = max(int(np.searchsorted(grid, a, side="right")) - 1, 0)
    last = min(int(np.searchsorted(grid, b, side="left")), len(grid) - 1)
    return grid[first:last + 1]


def _heading(root_rot: np.ndarray) -> np.ndarray:
    """Heading (t,) radians of root rotation matrices (t, 3, 3): the body's z axis's yaw."""
    return np.arctan2(root_rot[:, 0, 2], root_rot[:, 2, 2])


def _turn(xz: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Floor vectors (..., 2) as (x, z) turned about the vertical by ``angle`` (...) radians, as a root
    yaw of that angle turns the body: +z, (0, 1), goes to (sin, cos)."""
    c, s = np.cos(angle), np.sin(angle)
    return np.stack((c * xz[..., 0] + s * xz[..., 1], c * xz[..., 1] - s * xz[..., 0]), -1)


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def plan_steps(root: np.ndarray, root_rot: np.ndarray, ankles: np.ndarray, ankle_lift: np.ndarray,
               fps: float, beats: np.ndarray | None = None, turns: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Ankle targets and weights that make one dancer step wherever it travels.

    Args:
        root: pelvis positions (t, 3) m; root_rot: root rotation matrices (t, 3, 3);
        ankles: the generated ankles (t, 2, 3) m (their offsets from the pelvis keep the dancer's
            stance); ankle_lift: each ankle's height (t, 2) m above its leg's lowest foot joint (0
            where the toe is above the ankle), fixed by the foot's orientation, which the IK keeps:
            a planted ankle is put that high, so the leg's lowest joint is on the floor.
        beats: the music's beats in frames (float), or None.
        turns: also step wherever the dancer turns faster than :data:`TURN_SPEED_DEG` (generation asks for it
            when the turns are a turn plan's, :mod:`troupe.model.turn_plan`; a decoder's own heading wobbles, and
            stepping on its wobble cost the held-out FID_k 27.0 -> 32.4 and GMR 30.0 -> 35.9).
    Returns:
        targets (t, 2, 3) m and weights (t, 2) in [0, 1]: 1 during a travel, eased in and out
        over :data:`EASE_FRAMES`, 0 elsewhere (where the targets are the generated ankles).
    """
    t = len(root)
    targets = np.array(ankles, np.float64)
    weight = np.zeros((t, 2))
    xz = root[:, [0, 2]].astype(np.float64)
    heading = np.unwrap(_heading(root_rot))
    frames = np.arange(t, dtype=np.float64)
    speed = smoothed_speed(xz, fps)
    for a, b in travel_segments(xz, fps, speed, heading if turns else None):
        falls = footfalls(a, b, beats, float(speed[a:b].max()), fps)
        if len(falls) < 3:
            continue
        # each foot's offset from the pelvis in the heading frame, averaged over the travel, limited
        rel = _turn(ankles[a:b, :, [0, 2]] - xz[a:b, None], -heading[a:b, None]).mean(0)  # (2, 2): (x, z)
        side = np.array([1.0, -1.0])  # SMPL's left leg is on +x
        rel[:, 0] = side * np.clip(side * rel[:, 0], *LATERAL_M)
        rel[:, 1] = np.clip(rel[:, 1], -FORWARD_M, FORWARD_M)
        # the foot behind (along the travel) steps first
        direction = xz[min(b, t - 1)] - xz[a]
        along = (_turn(rel, heading[a]) * direction).sum(-1)
        first = int(np.argmin(along))
        step = float(np.median(np.diff(falls)))
        lo, hi = max(0, a - EASE_FRAMES), min(t, b + EASE_FRAMES)
        span = frames[lo:hi]
        for leg in (0, 1):
            mine = falls[(0 if leg == first else 1)::2]  # this foot's plant frames
            if len(mine) < 1:
                continue
            lift = mine + DOUBLE_SUPPORT * step + step  # it lifts when the other foot has landed and taken weight
            mid = np.clip((mine + lift) / 2, 0, t - 1)
            mid_heading = np.interp(mid, frames, heading)
            plant = np.stack((np.interp(mid, frames, xz[:, 0]), np.interp(mid, frames, xz[:, 1])), -1)
            plant = plant + _turn(np.broadcast_to(rel[leg], plant.shape), mid_heading)
            # per frame: the plant it stands on (the latest at or before the frame) and the next one
            k = np.clip(np.searchsorted(mine, span, side="right") - 1, 0, len(mine) - 1)
            nxt = np.minimum(k + 1, len(mine) - 1)
            swing_from, swing_to = lift[k], mine[nxt]
            u = np.where((span > swing_from) & (nxt > k), (span - swing_from) / np.maximum(swing_to - swing_from, 1e-6),
                         0.0)
            u = np.where(span < mine[0], 0.0, u)
            s = _smoothstep(u)[:, None]
            target_xz = plant[k] * (1 - s) + plant[nxt] * s
            height = ankle_lift[lo:hi, leg] + LIFT_M * np.sin(np.pi * np.clip(u, 0.0, 1.0))
            targets[lo:hi, leg, 0], targets[lo:hi, leg, 2] = target_xz[:, 0], target_xz[:, 1]
            targets[lo:hi, leg, 1] = height
        ease = np.minimum(_smoothstep((span - (a - EASE_FRAMES)) / EASE_FRAMES),
                          _smoothstep(((b + EASE_FRAMES) - span) / EASE_FRAMES))
        weight[lo:hi] = np.maximum(weight[lo:hi], ease[:, None])
    return targets.astype(np.float32), weight.astype(np.float32)
