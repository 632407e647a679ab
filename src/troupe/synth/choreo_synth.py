"""The synthetic choreographer: group dances made of named moves, on the music's phrases.

The stand-in for real group-dance data. A group of dancers gets, for a
:class:`troupe.synth.music_synth.Track`:

* **moves** from the step vocabulary of :mod:`troupe.synth.moves`, picked by the
  track's style and each section's energy, scaled (step length, bounce, arm height)
  and mirrored so that no two groups look alike;
* **musical structure**: moves start on the downbeats of 8-count phrases that follow
  the track's bars and sections; steps, claps and hits land on beats (the beat clock is
  the track's own beat times, so tempo comes from the music); a new section brings a
  new move and often a new formation;
* **group devices**, one per section: unison, mirror (the two halves of the group
  left-right mirrored), canon (a ripple, each dancer a count after the last), call and
  response (the halves of the group in turn) and a soloist in front;
* **formation changes** walked on the beat (steps of at most :data:`MAX_STRIDE`), the
  dancers facing where they go, on straight synchronous paths of an optimal
  assignment, so they never collide (:data:`SLOT_DISTANCE`).

Each dancer's placements are then realised by :mod:`troupe.synth.performer`: the feet are
planted where the moves put them, the pelvis follows the weight between them (and flies
ballistic arcs in jumps), and the legs are solved by analytic IK, so a planted foot never
slides and never goes below the floor; torso, head and arms are layered on top. Every frame
is labelled with the move it belongs to (:data:`troupe.synth.moves.MOVE_NAMES`).

Joint rotation axes follow SMPL's rest pose (T-pose facing +z, y up, the left side
on +x). Dimension legend: ``n`` dancers, ``t`` frames, ``j`` joints (24).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.spatial.transform import Rotation

from troupe import skeleton
from troupe.constants import FPS
from troupe.synth import moves as mv
from troupe.synth import music_synth
from troupe.synth.performer import BeatClock, Placement, realise, score

J = skeleton.JOINT_INDEX
FORMATIONS: tuple[str, ...] = ("line", "circle", "grid", "wedge")
STYLES: tuple[str, ...] = music_synth.STYLES  # every style the music has, the choreographer dances

#: Minimum distance between two dancers' formation slots (m). With straight-line
#: transitions under an optimal (sum of squared distances) assignment, dancers stay
#: at least slot_distance / (2 sqrt 2) apart (Turpin et al., CAPT), i.e. > 0.5 m.
SLOT_DISTANCE = 1.5
#: Longest distance (m) a foot travels in one walking step of a formation change.
MAX_STRIDE = 0.8
#: The group devices a section can use.
DEVICES: tuple[str, ...] = ("unison", "mirror", "canon", "call_response", "soloist")


def formation_slots(name: str, n: int, spacing: float = SLOT_DISTANCE) -> np.ndarray:
    """Centred floor positions (n, 2) = (x, z) metres of a named formation, >= spacing apart."""
    i = np.arange(n, dtype=np.float64)
    if name == "line":
        pts = np.stack((i - (n - 1) / 2, np.zeros(n)), 1) * spacing
    elif name == "circle":
        radius = max(spacing / (2 * np.sin(np.pi / n)), spacing) if n > 1 else 0.0
        ang = 2 * np.pi * i / max(n, 1)
        pts = np.stack((radius * np.sin(ang), radius * np.cos(ang)), 1)
    elif name == "grid":
        cols = int(np.ceil(np.sqrt(n)))
        pts = np.stack((i % cols - (cols - 1) / 2, -(i // cols)), 1) * spacing
    elif name == "wedge":
        # a V pointing at the audience (+z): the leader in front, the others behind in pairs
        rank = (i + 1) // 2
        side = np.where(i % 2 == 1, -1.0, 1.0) * (i > 0)
        pts = np.stack((side * rank * 0.8, -rank * 0.8), 1) * spacing
    else:
        raise ValueError(f"unknown formation {name!r}; choose from {', '.join(FORMATIONS)}")
    return pts - pts.mean(0, keepdims=True)


def groove(counts: float) -> mv.Move:
    """The groove in place for ``counts`` counts: a dancer waiting in time."""
    k = max(int(round(counts)), 1)
    base = mv.GROOVE_MOVE
    nods = tuple((c / 2, (8.0 if c % 2 == 0 else 0.0, 0.0, 0.0)) for c in range(2 * k + 1))
    left = tuple(mv.Plant(c, mv.STANCE_X, 0.0) for c in range(1, k + 1, 2))
    right = tuple(mv.Plant(c, -mv.STANCE_X, 0.0) for c in range(2, k + 1, 2))
    return replace(base, counts=k, left=left, right=right, bounce=mv.beat_bounce(k, 0.05, 0.01), head=nods,
                   arms=mv.alternate(k, ("relaxed", "bent"), ("bent", "relaxed")))


def walk(target: np.ndarray, heading: float, counts: int) -> tuple[mv.Move, tuple[float, float]]:
    """A walk on the beat to ``target`` (x, z) of the dancer's frame, ending facing the front.

    Steps on every count, at most :data:`MAX_STRIDE` per foot; the dancer faces the way it
    walks when that is not behind it, and turns back to the nearest front (a heading that
    is a multiple of 360 degrees from ``heading``'s front) on the last two counts.
    Returns the move and its ``end``.
    """
    tx, tz = float(target[0]), float(target[1])
    dist = float(np.hypot(tx, tz))
    travel = counts - 2
    final = -heading + 360.0 * round(heading / 360.0)  # the turn that faces the front again
    ahead = np.rad2deg(np.arctan2(tx, tz)) if dist > 1e-6 else 0.0
    face = ahead if dist > 0.6 and abs(ahead) <= 120.0 else 0.0
    left, right = [], []
    for j in range(1, travel + 1):
        cx, cz = tx * j / travel, tz * j / travel
        side = mv.STANCE_X if j % 2 == 1 else -mv.STANCE_X
        ox, oz = mv.turned(face, side, 0.0)
        (left if j % 2 == 1 else right).append(mv.Plant(j, cx + ox, cz + oz, yaw=face))
    for j, side, feet in ((counts - 1, mv.STANCE_X, left), (counts, -mv.STANCE_X, right)):
        ox, oz = mv.turned(final, side, 0.0)
        feet.append(mv.Plant(j, tx + ox, tz + oz, yaw=final))
    yaw = ((0, 0.0), (1, face), (travel, face), (counts, final))
    move = mv.Move(mv.WALK, STYLES, counts, "a formation change walked on the beat", 1,
                   left=tuple(left), right=tuple(right), turn=final, yaw=yaw,
                   bounce=mv.beat_bounce(counts, 0.03, 0.0), lift=0.07,
                   arms=mv.alternate(counts, ("swing_back", "swing_fwd"), ("swing_fwd", "swing_back")),
                   scalable=False)
    return move, (tx, tz)


@dataclass
class GroupPlan:
    """Every dancer's placements, the formation names per section and the slots per dancer."""

    placements: list[list[Placement]]
    formations: list[str]
    devices: list[str]


def _section_counts(track, clock: BeatClock) -> list[tuple[int, int, float]]:
    """(first count, count length, energy) of each section, on whole counts."""
    out = []
    for s in track.sections:
        c0 = int(round(float(clock.count(s.start_s))))
        c1 = int(round(float(clock.count(s.end_s))))
        if c1 > c0:
            out.append((c0, c1 - c0, float(s.energy)))
    return out


def _pick(rng: np.random.Generator, pool: list[mv.Move], level: int, used: dict[str, float], last: str) -> mv.Move:
    """A move for a section of energy ``level`` (0-2): near its energy, to the group's taste
    (``used["taste:<name>"]``), rarely the last one, seldom one the group already danced; big
    sections favour jumps and turns."""
    def weight(m: mv.Move) -> float:
        w = np.exp(-0.9 * abs(m.energy - level)) * used.get("taste:" + m.name, 1.0) * 0.35 ** used.get(m.name, 0) * (0.05 if m.name == last else 1.0)
        turned = any(mv.BY_NAME[name].turning for name in used if name in mv.BY_NAME and used[name] >= 1)
        return w * (3.0 if level == 2 and m.airborne else 2.0 if level == 2 and m.turning else 1.0) * (3.0 if m.turning and not turned else 1.0)
    weights = np.array([weight(m) for m in pool])
    return pool[int(rng.choice(len(pool), p=weights / weights.sum()))]


def plan_group(track, num_dancers: int, rng: np.random.Generator) -> GroupPlan:
    """Choose the group's moves, devices and formations for ``track`` (see the module docstring)."""
    clock = BeatClock(np.asarray(track.beat_times, dtype=np.float64), float(track.tempo_bpm))
    pool = list(mv.style_moves(track.style))
    n = num_dancers
    placements: list[list[Placement]] = [[] for _ in range(n)]
    formation = str(rng.choice(FORMATIONS))
    slots = formation_slots(formation, n)
    formations, devices = [formation], []
    heading = 0.0  # the group's heading, degrees
    # the choreographer's taste: how much this group likes each move
    used: dict[str, float] = {"taste:" + m.name: float(rng.lognormal(0.0, 0.8)) for m in mv.MOVES}
    last = ""
    dancer_amp = rng.uniform(0.85, 1.15, n)
    group_scale = rng.uniform(0.85, 1.15)
    sections = _section_counts(track, clock)
    for k, (c0, length, energy) in enumerate(sections):
        level = 0 if energy < 0.35 else (1 if energy < 0.7 else 2)
        amp = (0.55 + 0.6 * energy) * dancer_amp
        arm_lift = rng.normal(0.0, 8.0) + 12.0 * (energy - 0.5)
        cursor = c0
        end = c0 + length
        # a formation change walked at the start of the section
        if k > 0 and length >= 8 and n > 1 and rng.random() < 0.4:
            name = str(rng.choice([f for f in FORMATIONS if f != formation]))
            target = formation_slots(name, n)
            cost = ((slots[:, None, :] - target[None, :, :]) ** 2).sum(-1)
            _, cols = linear_sum_assignment(cost)
            target = target[cols]
            far = float(np.linalg.norm(target - slots, axis=1).max())
            # a foot's stride is twice the pelvis's step, plus the stance width when the dancer turns
            reach = lambda c: (MAX_STRIDE - 2 * mv.STANCE_X) * (c - 2) / 2  # noqa: E731
            counts = 8 if far <= reach(8) else 16
            if far <= reach(counts) and counts <= length:
                for i in range(n):
                    local = np.array(mv.turned(-heading, *(target[i] - slots[i])))
                    move, shift = walk(local, heading, counts)
                    placements[i].append(Placement(cursor, move, end=shift))
                heading = 360.0 * round(heading / 360.0)
                slots, formation = target, name
                formations.append(name)
                cursor += counts
        if len(formations) < k + 1:
            formations.append(formation)
        device = _device(rng, n, formation)
        devices.append(device)
        order = np.argsort(slots[:, 0] + 1e-3 * slots[:, 1])  # left to right, as the audience sees them
        rank = np.empty(n, dtype=int)
        rank[order] = np.arange(n)
        mirrored_half = slots[:, 0] > np.median(slots[:, 0]) + 1e-6
        front = int(np.argmax(slots[:, 1] - 1e-3 * np.abs(slots[:, 0])))
        while cursor < end:
            room = end - cursor
            span = 8 if room >= 8 else room
            if span < 4:
                for i in range(n):
                    placements[i].append(Placement(cursor, groove(span), amp=amp[i]))
                cursor += span
                continue
            facing_back = abs(((heading + 180.0) % 360.0) - 180.0) > 90.0
            choices = [m for m in pool if m.counts <= span]
            if device in ("mirror", "canon", "call_response", "soloist"):
                choices = [m for m in choices if m.travel <= 0.45 and m.counts == 4
                           and (device != "soloist" or m.turn % 360 == 0)] or [mv.BY_NAME["step_touch"]]
            if facing_back:
                turning = [m for m in choices if m.turn % 360 == 180]
                choices = turning or choices
            move = _pick(rng, choices, level, used, last)
            used[move.name] = used.get(move.name, 0) + 1
            last = move.name
            scale = float(np.clip(group_scale * rng.uniform(0.9, 1.1), 0.8, 1.25))
            lift = arm_lift + rng.normal(0.0, 4.0, n)

            def put(i: int, start: float, m: mv.Move, mirror: bool = False) -> None:
                placements[i].append(Placement(start, m, mirror, scale * rng.uniform(0.95, 1.05), float(amp[i]),
                                               float(lift[i])))

            turn = move.turn
            if device in ("unison", "mirror"):
                twice = span >= 2 * move.counts
                second, other_side = move, True
                if twice and rng.random() < 0.85:  # a second move instead of the other side
                    later = [m for m in choices if m.counts == move.counts and m.name != move.name]
                    if later:
                        second, other_side = _pick(rng, later, level, used, last), False
                        used[second.name] = used.get(second.name, 0) + 1
                        last = second.name
                for i in range(n):
                    flip = device == "mirror" and bool(mirrored_half[i])
                    put(i, cursor, move, flip)
                    if twice:
                        put(i, cursor + move.counts, second, flip != other_side)
                if twice:
                    turn += -second.turn if other_side else second.turn
                taken = 2 * move.counts if twice else move.counts
            elif device == "canon":
                for i in range(n):
                    delay = int(rank[i] % 4) if span >= 8 else 0
                    if delay:
                        placements[i].append(Placement(cursor, groove(delay), amp=amp[i]))
                    put(i, cursor + delay, move)
                    if span - delay - 4 > 0:
                        placements[i].append(Placement(cursor + delay + 4, groove(span - delay - 4), amp=amp[i]))
                taken = span
            elif device == "call_response":
                first = rank < (n + 1) // 2
                answers = [m for m in choices if m.name != move.name and (m.turn - move.turn) % 360 == 0]
                answer = move
                if answers and span >= 8:
                    answer = _pick(rng, answers, level, used, last)
                    used[answer.name] = used.get(answer.name, 0) + 1
                for i in range(n):
                    if first[i] or span < 8:
                        put(i, cursor, move)
                        if span >= 8:
                            placements[i].append(Placement(cursor + 4, groove(4), amp=amp[i]))
                    else:
                        placements[i].append(Placement(cursor, groove(4), amp=amp[i]))
                        put(i, cursor + 4, answer, mirror=answer is move)
                taken = 8 if span >= 8 else 4
            else:  # soloist
                big = [m for m in pool if m.counts == 4 and m.turn % 360 == 0 and m.energy == 2] or [move]
                solo = big[int(rng.integers(len(big)))]
                for i in range(n):
                    if i == front:
                        put(i, cursor, solo)
                        if span >= 8:
                            put(i, cursor + 4, solo, mirror=True)
                    else:
                        placements[i].append(Placement(cursor, groove(min(span, 8)), amp=amp[i]))
                taken = 8 if span >= 8 else 4
            heading += turn if device != "soloist" else 0.0
            cursor += taken
    return GroupPlan(placements, formations, devices)


def _device(rng: np.random.Generator, n: int, formation: str) -> str:
    if n == 1:
        return "unison"
    p = {"unison": 0.34, "mirror": 0.16, "canon": 0.2, "call_response": 0.15,
         "soloist": 0.15 if formation != "line" else 0.0}
    names = list(p)
    w = np.array([p[k] for k in names])
    return names[int(rng.choice(len(names), p=w / w.sum()))]


# ----------------------------------------------------------------------------- the group
@dataclass(frozen=True)
class GroupDance:
    """One synthetic group: ``smpl_poses`` (n, t, 72) axis-angle, ``root_trans`` (n, t, 3) m,
    the formation names per section, and ``move_ids`` (n, t) int16 indices of
    :data:`troupe.synth.moves.MOVE_NAMES` (-1 for none)."""

    smpl_poses: np.ndarray
    root_trans: np.ndarray
    formations: tuple[str, ...]
    move_ids: np.ndarray
    devices: tuple[str, ...] = ()

    @property
    def move_names(self) -> tuple[str, ...]:
        """The names the ``move_ids`` index."""
        return mv.MOVE_NAMES


def dance_for_track(track, num_dancers: int, seed: int, fps: int = FPS) -> GroupDance:
    """Choreograph ``num_dancers`` to a :class:`troupe.synth.music_synth.Track`.

    Deterministic for (track, num_dancers, seed). Returns poses on the SMPL skeleton
    with the dancers facing +z at the start and the planted feet on the floor (y = 0).
    """
    rng = np.random.default_rng(seed)
    n_frames = int(round(len(track.wave) / track.sr * fps))
    clock = BeatClock(np.asarray(track.beat_times, dtype=np.float64), float(track.tempo_bpm))
    plan = plan_group(track, num_dancers, rng)
    start = formation_slots(plan.formations[0], num_dancers)
    poses = np.zeros((num_dancers, n_frames, skeleton.NUM_JOINTS * 3), dtype=np.float32)
    root = np.zeros((num_dancers, n_frames, 3), dtype=np.float32)
    labels = np.full((num_dancers, n_frames), -1, dtype=np.int16)
    for i in range(num_dancers):
        lag = float(np.clip(rng.normal(0.0, 1.0), -2.5, 2.5)) / fps
        reach = float(rng.uniform(0.775, 0.795))
        dancer = realise(score(plan.placements[i], clock, start[i], lag), n_frames, fps, knee_reach=reach)
        rotvec = Rotation.from_matrix(dancer.rotations.reshape(-1, 3, 3)).as_rotvec()
        poses[i] = rotvec.reshape(n_frames, -1)
        root[i] = dancer.root
        labels[i] = dancer.move_ids
    return GroupDance(poses, root, tuple(plan.formations), labels, tuple(plan.devices))
