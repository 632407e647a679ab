"""Directed paths: where each dancer is at given times (keyframes), and how to get there.

Dimension legend: ``k`` keyframes, ``n`` dancers, ``t`` frames. Positions are floor
coordinates [x, z] in metres, facing is degrees about the vertical (0 = facing +z, 90 = +x).

The file format (``--keyframes FILE.json``)::

    {"keyframes": [{"time": 0, "positions": [[x, z], ...]},
                   {"time": 12.5, "positions": [[x, z], ...], "facing": [deg, ...]}, ...]}

one entry per dancer in every ``positions`` (and ``facing``, which is optional), times in
seconds, increasing. Dancers may swap places: entry i is always dancer i. The first keyframe's
positions are where the dancers start. A keyframe that would need a dancer to travel faster
than :data:`troupe.constants.MAX_TRAVEL_SPEED` (straight-line distance over the time since the
previous keyframe) is refused, and so is one after the end of the dance.

How the dancers follow them (:func:`follow_paths`): the global motion predictor generates
each dancer's own travel as usual; then a correction c_i(t) is added to dancer i's floor
path so that it equals the keyframe position at every keyframe time. Between two keyframes
c_i moves from one value to the next with a smoothstep in time (so dancers ease out of a
keyframe and into the next), and it is held before the first; the last keyframe's position
is also where each dancer ends (the dance holds the last formation). The
model's own steps and sways stay on top of the travel. The generator's collision pass then
keeps dancers clear of each other on the way (it moves pelvises closer than 0.7 m apart,
smoothly), and the capsule pass removes any remaining body overlap.

:func:`formation_keyframes` builds keyframes from named formations for users who do not
write JSON: each formation is held, then the group moves to the next one over
``transition_s`` with the assignment of dancers to places that minimises the summed squared
distance (synchronous straight moves under that assignment never cross). :func:`formation_times` says when
they change (every so many seconds, or at the music's section changes from :func:`section_times`)
and refuses or warns where they cannot.
"""

from __future__ import annotations

import json
import logging
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.optimize import linear_sum_assignment

from troupe.constants import FORMATION_SPEED, MAX_TRAVEL_SPEED, SECTION_S
from troupe.errors import TroupeError
from troupe.start_positions import FORMATIONS, check_spacing, formation

log = logging.getLogger(__name__)

#: Largest |x| or |z| accepted in a keyframe file (metres).
MAX_COORD_M = 10_000.0
#: Most keyframes in one file.
MAX_KEYFRAMES = 10_000


@dataclass(frozen=True)
class Keyframes:
    """``times`` (k,) seconds, increasing; ``positions`` (k, n, 2) metres; ``facing`` (k, n) degrees or
    None, with NaN where a keyframe gives no facing."""

    times: np.ndarray
    positions: np.ndarray
    facing: np.ndarray | None = None
    #: Where they came from, for error messages: the file, or the option that built them.
    source: str = field(default="keyframes", compare=False)

    @property
    def num_dancers(self) -> int:
        return int(self.positions.shape[1])

    def subset(self, dancers) -> "Keyframes":
        """The keyframes of some dancers (an index or slice along the dancer axis)."""
        return Keyframes(self.times, self.positions[:, dancers],
                         None if self.facing is None else self.facing[:, dancers], self.source)

    def to_json(self) -> dict:
        out = []
        for i, t in enumerate(self.times):
            entry = {"time": float(t), "positions": self.positions[i].round(4).tolist()}
            if self.facing is not None and np.isfinite(self.facing[i]).all():
                entry["facing"] = self.facing[i].round(2).tolist()
            out.append(entry)
        return {"keyframes": out}


def parse_keyframes(data, dancers: int | None = None, source: str = "keyframes") -> Keyframes:
    """Check and convert the JSON structure (module docstring); TroupeError naming ``source``."""
    if not isinstance(data, dict) or not isinstance(data.get("keyframes"), list) or not data["keyframes"]:
        raise TroupeError(f'{source}: expected {{"keyframes": [{{"time": s, "positions": [[x, z], ...]}}, ...]}}')
    entries = data["keyframes"]
    if len(entries) > MAX_KEYFRAMES:
        raise TroupeError(f"{source}: at most {MAX_KEYFRAMES} keyframes, got {len(entries)}")
    times, positions, facing = [], [], []
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or "time" not in e or "positions" not in e:
            raise TroupeError(f"{source}: keyframe {i} needs a time and positions")
        t = e["time"]
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t) or t < 0:
            raise TroupeError(f"{source}: keyframe {i}: time must be a number of seconds >= 0, got {t!r}")
        try:
            pos = np.asarray(e["positions"], dtype=np.float64)
        except (TypeError, ValueError):
            raise TroupeError(f"{source}: keyframe {i}: positions must be a list of [x, z] numbers") from None
        if pos.ndim != 2 or pos.shape[1] != 2 or len(pos) < 1:
            raise TroupeError(f"{source}: keyframe {i}: positions must be [[x, z], ...], got shape {pos.shape}")
        if not np.isfinite(pos).all() or np.abs(pos).max() > MAX_COORD_M:
            raise TroupeError(f"{source}: keyframe {i}: positions must be finite metres (|x|, |z| <= {MAX_COORD_M:g})")
        face = e.get("facing")
        if face is None:
            face_arr = np.full(len(pos), np.nan)
        else:
            try:
                face_arr = np.asarray(face, dtype=np.float64)
            except (TypeError, ValueError):
                raise TroupeError(f"{source}: keyframe {i}: facing must be a list of degrees") from None
            if face_arr.shape != (len(pos),) or not np.isfinite(face_arr).all():
                raise TroupeError(f"{source}: keyframe {i}: facing must give one finite angle per dancer")
        times.append(float(t))
        positions.append(pos)
        facing.append(face_arr)
    counts = {len(p) for p in positions}
    if len(counts) != 1:
        raise TroupeError(f"{source}: every keyframe must list the same number of dancers, got {sorted(counts)}")
    n = counts.pop()
    if dancers is not None and n != dancers:
        raise TroupeError(f"{source} lists {n} dancers but --dancers is {dancers}")
    if any(b <= a for a, b in zip(times, times[1:])):
        raise TroupeError(f"{source}: keyframe times must increase")
    for i, pos in enumerate(positions):
        try:
            check_spacing(pos.astype(np.float32))
        except TroupeError as exc:
            raise TroupeError(f"{source}: keyframe {i}: {exc}") from None
    face = np.stack(facing)
    keys = Keyframes(np.asarray(times), np.stack(positions).astype(np.float32),
                     None if np.isnan(face).all() else face, source)
    check_speed(keys)
    return keys


def check_speed(keys: Keyframes) -> None:
    """Refuse keyframes that need a dancer to travel faster than a human can (MAX_TRAVEL_SPEED).

    The speed is the straight-line distance from one keyframe's position to the next over the
    time between them; the first is the start, so nothing comes before it. TroupeError names the
    first keyframe that needs too much, its fastest dancer and the speed.
    """
    dist = np.linalg.norm(np.diff(keys.positions.astype(np.float64), axis=0), axis=-1)  # (k - 1, n)
    speed = dist / np.diff(keys.times)[:, None]
    too_fast = np.flatnonzero((speed > MAX_TRAVEL_SPEED).any(axis=1))
    source = keys.source
    if len(too_fast):
        k = int(too_fast[0])
        i = int(np.argmax(speed[k]))
        gap = keys.times[k + 1] - keys.times[k]
        raise TroupeError(f"{source}: dancer {i} would need {speed[k, i]:.1f} m/s to reach keyframe {k + 1} "
                          f"(at {keys.times[k + 1]:g} s): {dist[k, i]:.1f} m in {gap:g} s from keyframe {k}; a "
                          f"dancer travels at most {MAX_TRAVEL_SPEED:g} m/s, so give it more time or a nearer place")


def check_within(keys: Keyframes, seconds: float) -> None:
    """Refuse keyframes after the end of a dance ``seconds`` long (the music's, or ``--duration``)."""
    late = np.flatnonzero(keys.times > seconds + 1e-6)
    if len(late):
        k = int(late[0])
        raise TroupeError(f"{keys.source}: keyframe {k} is at {keys.times[k]:g} s, after the end of the dance "
                          f"({seconds:.1f} s long: the music, or --duration); keyframes must fall within it")


def load_keyframes(path: str | Path, dancers: int | None = None) -> Keyframes:
    """Read a keyframe JSON file (module docstring)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise TroupeError(f"keyframe file {path} not found") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise TroupeError(f"cannot read keyframe file {path} ({type(exc).__name__})") from None
    try:
        data = json.loads(text)
    except ValueError:
        raise TroupeError(f"{path}: not JSON") from None
    return parse_keyframes(data, dancers, str(path))


def formation_keyframes(names: list[str], dancers: int, times: list[float], duration: float,
                        transition_s: float = 3.0, spacing: float | None = None) -> Keyframes:
    """Keyframes that hold formation ``names[i % len(names)]`` from ``times[i]`` and move to the next.

    Each move ends at its change time and takes at most ``transition_s`` and half the time since
    the previous change, but never less than the farthest dancer needs at
    :data:`~troupe.constants.FORMATION_SPEED` (so that no dancer outruns a brisk walk: the easing
    peaks at 1.5 times that mean speed). A move that cannot be done in time starts as soon as the
    previous one has arrived and arrives late, and the changes after it wait; those that would
    arrive after the end of the dance are dropped (both are logged).

    Args:
        names: formation names (:data:`troupe.start_positions.FORMATIONS`), used in turn, cycling.
        dancers: n.
        times: increasing change times in seconds, the first normally 0.
        duration: length of the dance (s); changes at or after it are dropped.
        transition_s: the longest a short move takes (s).
    """
    unknown = [f for f in names if f not in FORMATIONS]
    if not names or unknown:
        raise TroupeError(f"unknown formation {unknown[0] if unknown else ''!r}; choose from {', '.join(FORMATIONS)}")
    starts = sorted({float(t) for t in times if 0 <= t < duration} | {0.0})
    kw = {} if spacing is None else {"spacing": spacing}
    slots = formation(names[0], dancers, **kw)
    key_t, key_p = [0.0], [slots]
    arrived, late = 0.0, []
    for i, t in enumerate(starts[1:], start=1):
        target = formation(names[i % len(names)], dancers, seed=i, **kw)
        cost = ((slots[:, None, :] - target[None, :, :]) ** 2).sum(-1)
        _, cols = linear_sum_assignment(cost)
        farthest = float(np.sqrt(cost[np.arange(dancers), cols].max()))
        move = max(min(transition_s, 0.5 * (t - starts[i - 1])), farthest / FORMATION_SPEED)
        begin = max(t - move, arrived)
        if begin + move > duration:
            log.warning("--formations: the move to %s at %.1f s would arrive after the end of the dance "
                        "(%.1f m at most %.1f m/s on average); it and the later changes are left out",
                        names[i % len(names)], t, farthest, FORMATION_SPEED)
            break
        if begin > key_t[-1] + 1e-6:
            key_t.append(begin)  # still in the old formation ...
            key_p.append(slots)
        slots = target[cols]
        arrived = begin + move
        if arrived > t + 1e-6:
            late.append(f"{names[i % len(names)]} at {arrived:.1f} s instead of {t:.1f} s")
        key_t.append(arrived)  # ... and in the new one when the walk there is done
        key_p.append(slots)
    if late:
        log.info("--formations: some moves are too far to walk in time, so they arrive late: %s", "; ".join(late))
    return Keyframes(np.asarray(key_t), np.stack(key_p).astype(np.float32), source="--formations")


def section_times(features: np.ndarray, fps: int, every_s: float = SECTION_S) -> list[float]:
    """Section changes of the music (s), about one per ``every_s`` seconds.

    Agglomerative segmentation (librosa.segment.agglomerative: neighbouring frames merged
    bottom-up) of the MFCC and chroma columns of troupe's music features (T, FEATURE_DIM),
    averaged over half-second blocks and standardised.
    """
    import librosa

    from troupe.music.audio import FEATURE_SLICES

    cols = np.concatenate([features[:, FEATURE_SLICES["mfcc"]], features[:, FEATURE_SLICES["chroma_cens"]]], 1)
    block = max(1, fps // 2)
    m = len(cols) // block
    if m < 4:
        return [0.0]
    x = cols[: m * block].reshape(m, block, -1).mean(1)
    x = (x - x.mean(0)) / (x.std(0) + 1e-6)
    k = int(np.clip(round(len(features) / fps / every_s), 1, m // 2))
    if k < 2:
        return [0.0]
    bounds = librosa.segment.agglomerative(x.T, k)
    return [float(b * block / fps) for b in bounds]


def formation_times(names: tuple[str, ...], every: float | str, features: np.ndarray, fps: int,
                    dancers: int) -> list[float]:
    """When formations ``names`` (used in turn) change in a dance to music features (T, FEATURE_DIM) at
    ``fps``: seconds, the first 0, then every ``every`` seconds or, for ``"sections"``, at the music's section
    changes (:func:`section_times`); logged as one stage line naming each formation.

    Raises TroupeError where the music has no section change; warns (one line) where the changes change
    nothing (one dancer, or one formation other than random). An ``every`` in seconds that is not shorter
    than the dance is :meth:`troupe.generate.options.GenerateOptions.check_changes`' to refuse.
    """
    dance_s = len(features) / fps
    if every == "sections":
        times = section_times(features, fps)
        if len(times) < 2:
            raise TroupeError(f"--every sections: no section change found in the {dance_s:.1f}-s dance (they are "
                              f"looked for about every {SECTION_S:g} s); give --every SECONDS instead")
        how = "at the music's section changes"
    else:
        times = [float(t) for t in np.arange(0.0, dance_s, float(every))]
        how = f"every {every:g} s"
    if dancers == 1:
        log.warning("--formations with one dancer: every formation is the same spot, so the changes change nothing")
    elif len(set(names)) == 1 and names[0] != "random":
        log.warning("--formations %s names one formation, so the changes change nothing; name two or more, "
                    "e.g. --formations %s,circle", names[0], names[0] if names[0] != "circle" else "line")
    log.info("formations %s: %s", how, ", ".join(f"{names[i % len(names)]} at {t:.1f} s" for i, t in enumerate(times)))
    return times


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def keyframe_frames(keys: Keyframes, fps: int, frames: int) -> np.ndarray:
    """Frame index (k,) of each keyframe time, clipped to the dance."""
    return np.clip(np.round(keys.times * fps).astype(np.int64), 0, frames - 1)


def _interpolate(values: np.ndarray, frames_at: np.ndarray, t: int) -> np.ndarray:
    """Per-frame values (n, t, ...) through ``values`` (k, n, ...) at ``frames_at`` (k,), smoothstep
    between neighbours, held before the first and after the last."""
    idx = np.arange(t)
    seg = np.clip(np.searchsorted(frames_at, idx, side="right") - 1, 0, len(frames_at) - 1)
    nxt = np.minimum(seg + 1, len(frames_at) - 1)
    span = np.maximum(frames_at[nxt] - frames_at[seg], 1)
    w = np.where(nxt > seg, _smoothstep((idx - frames_at[seg]) / span), 0.0)
    w = np.where(idx < frames_at[0], 0.0, w)
    shape = (-1,) + (1,) * (values.ndim - 1)
    out = values[seg] * (1 - w).reshape(shape) + values[nxt] * w.reshape(shape)  # (t, n, ...)
    return np.moveaxis(out, 0, 1)


def follow_paths(root_xz: np.ndarray, keys: Keyframes, fps: int) -> np.ndarray:
    """Floor paths (n, t, 2) corrected to pass through every keyframe (module docstring)."""
    n, t, _ = root_xz.shape
    if keys.num_dancers != n:
        raise TroupeError(f"the keyframes list {keys.num_dancers} dancers, the dance has {n}")
    check_within(keys, t / fps)
    at = keyframe_frames(keys, fps, t)
    positions = keys.positions
    if at[-1] < t - 1:  # the last keyframe is held to the end (the model's own travel would drift off)
        at, positions = np.append(at, t - 1), np.concatenate((positions, positions[-1:]))
    correction = positions - np.moveaxis(root_xz[:, at], 1, 0)  # (k, n, 2)
    return (root_xz + _interpolate(correction, at, t)).astype(root_xz.dtype)


def facing_degrees(global_orient: np.ndarray) -> np.ndarray:
    """Facing (...,) in degrees of SMPL global orientations (..., 3) axis-angle: the body's +z in the floor plane."""
    import torch

    from troupe import skeleton

    mat = skeleton.axis_angle_to_matrix(torch.as_tensor(np.asarray(global_orient, np.float32))).numpy()
    forward = mat[..., :, 2]
    return np.degrees(np.arctan2(forward[..., 0], forward[..., 2]))


def follow_facing(smpl_poses: np.ndarray, keys: Keyframes, fps: int) -> np.ndarray:
    """Poses (n, t, 72) turned about the vertical so each dancer faces its keyframe facing at every
    keyframe that gives one; the turn eases between keyframes like the paths."""
    if keys.facing is None:
        return smpl_poses
    from troupe.model.turn_plan import turn

    n, t, _ = smpl_poses.shape
    at = keyframe_frames(keys, fps, t)
    current = facing_degrees(smpl_poses[:, at, :3])  # (n, k)
    want = keys.facing.T  # (n, k)
    delta = np.where(np.isfinite(want), (want - current + 180.0) % 360.0 - 180.0, np.nan)
    # a keyframe without facing keeps the turn of the previous one (or none)
    for k in range(delta.shape[1]):
        fill = delta[:, k - 1] if k else 0.0
        delta[:, k] = np.where(np.isnan(delta[:, k]), fill, delta[:, k])
    delta = np.unwrap(np.radians(delta), axis=1)  # shortest turns between keyframes
    return turn(smpl_poses, _interpolate(delta.T[..., None], at, t)[..., 0])  # turned by (n, t) radians
