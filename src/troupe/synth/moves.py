"""The synthetic choreographer's step vocabulary: named dance moves as data.

A move is written in counts (beats) from its first downbeat, count 0, to its length
``counts``, in its own frame: the dancer stands at the origin facing +z, the left side
on +x, and starts and ends in the stance (toes at x = +-0.1 m, z = 0). Its layers:

* ``left`` / ``right``: where each foot's toe joint is planted, from count ``on`` to
  ``off`` (by default until half a count before the foot's next plant, when it
  lifts), with its heading, heel lift and whether it bears weight (a touch does not).
  A foot lands on its ``on`` count, so steps are accents on the beat. Between two
  plants the foot swings, through the ``vias`` waypoints if any (kicks, knee lifts).
  A move's last plants are the stance, turned by its ``turn``.
* ``jumps``: (takeoff, landing) counts during which no foot touches the floor; the
  pelvis flies a ballistic arc between them.
* ``weight``: the left foot's share of the weight at counts, while both feet are down
  (by default the foot that landed last takes most of it).
* ``yaw``: the pelvis heading (degrees, positive turns left) at counts; turns are
  pivots on the balls of the feet, steps, or in the air.
* ``bounce``: how far (m) the pelvis sinks below its standing height, at counts.
* ``torso`` (bend forward, twist left, side bend right, degrees; 3 for the whole spine
  or 9 for spine1, spine2, spine3), ``head`` (nod, turn, tilt), ``hips`` (roll, twist),
  and ``arms``: keys at counts, eased in and out, so every key is a kinematic beat.

:data:`ARM_POSES` names arm poses of the left arm (the right one is its mirror). Moves
are parametric: the choreographer scales their steps, bounce and arm height, and
mirrors them (see :mod:`troupe.synth.choreo_synth`). Dimensions: metres, degrees, counts.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

#: Toe-joint x of the left foot in the stance (the right one is at -STANCE_X), metres.
STANCE_X = 0.1
#: Swing time (counts) of a step whose plant does not say when its foot lifts.
SWING = 0.5


@dataclass(frozen=True)
class Plant:
    """A foot on the floor: toe at (x, z) of the move frame from count ``on`` to ``off``.

    ``yaw`` is the foot's heading (degrees) when it lands; ``pivot`` turns the planted foot
    with the pelvis, on its ball (the toe stays put); ``heel`` lifts the heel (degrees);
    ``weight`` False is a touch that bears no weight. ``swing`` (counts) and ``lift`` (m)
    shape the swing that brings the foot here (defaults: the move's).
    A plant at count 0 is the foot already standing there: it only sets ``off``,
    ``pivot`` and ``heel`` of the stance the move starts from.
    """

    on: float
    x: float
    z: float
    off: float | None = None
    yaw: float = 0.0
    pivot: bool = False
    heel: float = 0.0
    weight: bool = True
    swing: float | None = None
    lift: float | None = None


@dataclass(frozen=True)
class Via:
    """A swinging foot's waypoint at count ``at``: toe at (x, y, z) metres and pitch (degrees,
    positive points the toe down), relative to the pelvis's floor point and heading."""

    at: float
    x: float
    y: float
    z: float
    pitch: float = 20.0


@dataclass(frozen=True)
class Move:
    """One named move; see the module docstring for its layers."""

    name: str
    styles: tuple[str, ...]
    counts: int
    exercises: str
    energy: int = 1  # 0 calm, 1 medium, 2 big: which sections pick it
    left: tuple[Plant, ...] = ()
    right: tuple[Plant, ...] = ()
    vias_left: tuple[Via, ...] = ()
    vias_right: tuple[Via, ...] = ()
    jumps: tuple[tuple[float, float], ...] = ()
    turn: float = 0.0
    yaw: tuple[tuple[float, float], ...] = ()
    bounce: tuple[tuple[float, float], ...] | None = None
    torso: tuple[tuple[float, tuple[float, ...]], ...] = ()
    head: tuple[tuple[float, tuple[float, float, float]], ...] = ()
    hips: tuple[tuple[float, tuple[float, float]], ...] = ()
    arms: tuple[tuple[float, str, str], ...] = ()
    weight: tuple[tuple[float, float], ...] = ()  # share of the weight on the left foot while both are down
    lift: float = 0.08  # swing height of the toe (m)
    swing: float = SWING  # swing time of a step (counts)
    scalable: bool = True  # steps may be scaled
    tags: frozenset[str] = field(default_factory=frozenset)

    @property
    def airborne(self) -> bool:
        """Whether the move leaves the floor (jumps, hops, leaps)."""
        return bool(self.jumps)

    @property
    def turning(self) -> bool:
        """Whether the move turns the dancer round (pivots, spins, turns in the air)."""
        return any(abs(deg) >= 170.0 for _, deg in self.yaw)

    @property
    def travel(self) -> float:
        """Largest distance (m) of a planted toe from its stance position."""
        far = [abs(p.x - STANCE_X) + abs(p.z) for p in self.left] + [abs(p.x + STANCE_X) + abs(p.z) for p in self.right]
        return max(far, default=0.0)


#: Arm poses of the left arm: (forward swing, elevation, twist, elbow flexion) in degrees.
#: The shoulder's local rotation is ``Ry(-forward) Rz(elevation) Rx(twist)`` from the
#: T-pose (elevation -90 hangs the arm down, +90 raises it overhead); the elbow's is
#: ``Ry(-flexion)``. The angles were fitted to elbow and wrist positions a dance
#: teacher would name (hands together in front of the chest for a clap, on the waist
#: for "hips", ...), within 5 cm.
ARM_POSES: dict[str, tuple[float, float, float, float]] = {
    "down": (17.0, -83.0, 12.0, 8.0),
    "relaxed": (24.0, -78.0, -8.0, 39.0),
    "bent": (-19.0, -77.0, 28.0, 86.0),
    "swing_fwd": (74.0, -48.0, -55.0, 44.0),
    "swing_back": (-69.0, -65.0, 15.0, 0.0),
    "hips": (-10.0, -55.0, 89.0, 79.0),
    "chest": (71.0, -54.0, -28.0, 90.0),
    "chamber": (-70.0, -54.0, 72.0, 125.0),
    "clap_open": (58.0, -30.0, -26.0, 51.0),
    "clap": (84.0, -23.0, -5.0, 72.0),
    "punch": (94.0, -1.0, 6.0, 0.0),
    "punch_up": (49.0, 83.0, 2.0, 2.0),
    "forward": (94.0, -10.0, -1.0, 0.0),
    "side": (3.0, 1.0, -4.0, 0.0),
    "side_low": (11.0, -34.0, 2.0, 0.0),
    "up": (29.0, 82.0, 7.0, 2.0),
    "v_up": (15.0, 50.0, -1.0, 0.0),
    "pump_low": (34.0, 17.0, -70.0, 79.0),
    "pump_high": (51.0, 75.0, -8.0, 3.0),
    "point_up": (52.0, 40.0, -1.0, 0.0),
    "point_across": (102.0, -23.0, 28.0, 37.0),
    "wave_up": (-4.0, 20.0, -73.0, 32.0),
    "wave_down": (1.0, -29.0, 80.0, 16.0),
    "reach_up": (54.0, 68.0, -4.0, 0.0),
    "hug": (73.0, -8.0, 2.0, 80.0),
    "cabbage_in": (72.0, -49.0, -18.0, 100.0),
    "cabbage_out": (66.0, -21.0, -36.0, 71.0),
    "fist_side": (-16.0, -57.0, 14.0, 104.0),
}

S = STANCE_X


def turned(yaw_deg, x, z=0.0):
    """(x, z) turned by ``yaw_deg`` about the vertical (positive turns +z toward +x, the dancer's left);
    numbers or arrays of one shape."""
    a = np.deg2rad(yaw_deg)
    return np.cos(a) * x + np.sin(a) * z, -np.sin(a) * x + np.cos(a) * z


def paddle_turn(counts: int = 4) -> tuple[tuple[Plant, ...], tuple[Plant, ...], tuple[tuple[float, float], ...]]:
    """Plants (left, right) and yaw keys of a whole turn to the right in ``counts`` steps on the spot,
    each foot pivoting on its ball while the other steps round."""
    left, right = [Plant(0, S, 0.0, pivot=True)], []
    for c in range(1, counts + 1):
        deg = -360.0 * c / counts
        side = -S if c % 2 == 1 else S
        (right if c % 2 == 1 else left).append(Plant(c, *turned(deg, side), yaw=deg, pivot=c < counts - 1))
    if counts % 2 == 1:
        raise ValueError("a paddle turn needs an even number of counts")
    return tuple(left), tuple(right), tuple((c, -360.0 * c / counts) for c in range(counts + 1))


_PADDLE = paddle_turn(4)


def beat_bounce(counts: int, down: float = 0.05, up: float = 0.0, every: float = 1.0) -> tuple[tuple[float, float], ...]:
    """Pelvis sinking ``down`` m on each beat (or every ``every`` counts) and rising to ``up`` between."""
    n = int(round(counts / every))
    keys = [(k * every, down) for k in range(n + 1)] + [((k + 0.5) * every, up) for k in range(n)]
    return tuple(sorted(keys))


def alternate(counts: int, a: tuple[str, str], b: tuple[str, str], every: float = 1.0,
              start: float = 0.0) -> tuple[tuple[float, str, str], ...]:
    """Arm keys switching between pose pairs ``a`` and ``b`` (left, right) every ``every`` counts."""
    n = int(round((counts - start) / every))
    return tuple((start + k * every, *(a if k % 2 == 0 else b)) for k in range(n + 1))


MOVES: tuple[Move, ...] = (
    Move("step_touch", ("house", "latin", "ballad", "hiphop", "rock"), 4,
         "weight transfer, a step out and a touch beside it", 0,
         left=(Plant(1, 0.45, 0.0), Plant(4, S, 0.0)),
         right=(Plant(2, 0.26, 0.0, weight=False, off=2.5), Plant(3, -S, 0.0)),
         bounce=beat_bounce(4, 0.06),
         arms=alternate(4, ("swing_fwd", "swing_back"), ("swing_back", "swing_fwd"))),
    Move("box_step", ("latin", "house", "ballad"), 4, "the jazz box: cross, back, side, forward", 1,
         left=(Plant(2, 0.15, -0.25), Plant(4, S, 0.0)),
         right=(Plant(1, 0.12, 0.3), Plant(3, -S, 0.0)),
         yaw=((0, 0.0), (1, -15.0), (2, 10.0), (3, -5.0), (4, 0.0)),
         bounce=beat_bounce(4, 0.07),
         torso=((0, (0.0, 0.0, 0.0)), (1, (4.0, -10.0, 0.0)), (2, (0.0, 8.0, 0.0)), (4, (0.0, 0.0, 0.0))),
         arms=((0, "bent", "bent"), (1, "clap_open", "swing_fwd"), (2, "swing_fwd", "clap_open"),
               (3, "side_low", "side_low"), (4, "bent", "bent"))),
    Move("grapevine", ("latin", "house", "ballad", "rock"), 8,
         "travel: side, behind, side, touch, and back the other way", 1,
         left=(Plant(2, -0.55, -0.12), Plant(4, -0.7, 0.0, weight=False, off=4.5), Plant(5, -0.35, 0.0),
               Plant(7, S, 0.0)),
         right=(Plant(1, -0.45, 0.0), Plant(3, -0.9, 0.0), Plant(6, -0.25, -0.12), Plant(8, -S, 0.0)),
         bounce=beat_bounce(8, 0.05),
         arms=((0, "relaxed", "relaxed"), (3, "side_low", "side"), (4, "clap", "clap"),
               (7, "side", "side_low"), (8, "clap", "clap"))),
    Move("kick_ball_change", ("hiphop", "rock", "house"), 4, "a front kick, the ball of the foot behind, a change", 1,
         right=(Plant(0, -S, 0.0, off=0.5), Plant(1.5, -S, -0.14, heel=25.0), Plant(3, -S, 0.0)),
         left=(Plant(0, S, 0.0, off=1.6), Plant(2, S, 0.0)),
         vias_right=(Via(1.0, -0.1, 0.42, 0.5, 35.0),),
         bounce=((0, 0.03), (1, 0.0), (1.5, 0.06), (2, 0.08), (3, 0.04), (4, 0.06)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (-6.0, 0.0, 0.0)), (2, (6.0, 0.0, 0.0)), (4, (0.0, 0.0, 0.0))),
         arms=((0, "bent", "bent"), (1, "side_low", "side_low"), (2, "chest", "chest"), (3, "punch", "chamber"),
               (4, "bent", "bent"))),
    Move("shuffle", ("house", "latin", "rock"), 4, "triple steps in place: 1-and-2, 3-and-4", 1,
         left=(Plant(1, 0.14, 0.06), Plant(2, S, 0.0), Plant(3.5, S, 0.0)),
         right=(Plant(1.5, -0.08, -0.03), Plant(3, -0.14, 0.06), Plant(4, -S, 0.0)),
         lift=0.07, swing=0.4,
         bounce=((0, 0.05), (1, 0.07), (1.5, 0.04), (2, 0.07), (3, 0.07), (3.5, 0.04), (4, 0.07)),
         hips=((0, (0.0, 0.0)), (1, (4.0, 8.0)), (3, (-4.0, -8.0)), (4, (0.0, 0.0))),
         arms=alternate(4, ("swing_back", "swing_fwd"), ("swing_fwd", "swing_back"), start=0)),
    Move("march", ("rock", "hiphop", "house"), 4, "high knees on every count, arms swinging", 1,
         left=(Plant(1, S, 0.0), Plant(3, S, 0.0)),
         right=(Plant(2, -S, 0.0), Plant(4, -S, 0.0)),
         lift=0.2,
         bounce=beat_bounce(4, 0.04, 0.0),
         arms=alternate(4, ("swing_back", "swing_fwd"), ("swing_fwd", "swing_back"), start=0)),
    Move("slide", ("ballad", "house", "latin"), 8, "a wide step and the other foot drawn in low along the floor", 1,
         right=(Plant(1, -0.55, 0.0), Plant(7, -S, 0.0, swing=1.5, lift=0.045)),
         left=(Plant(3, -0.35, 0.0, swing=1.5, lift=0.045), Plant(5, S, 0.0)),
         bounce=((0, 0.04), (1, 0.16), (3, 0.06), (5, 0.16), (7, 0.06), (8, 0.04)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (5.0, 0.0, 8.0)), (3, (0.0, 0.0, 0.0)), (5, (5.0, 0.0, -8.0)),
                (7, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "side", "side_low"), (3, "down", "down"), (5, "side_low", "side"),
               (7, "down", "down"), (8, "relaxed", "relaxed"))),
    Move("lunge", ("ballad", "hiphop", "rock"), 4, "a deep forward lunge and back, reaching forward", 2,
         right=(Plant(1, -0.16, 0.58), Plant(3, -S, 0.0)),
         bounce=((0, 0.04), (1, 0.1), (1.5, 0.2), (2, 0.2), (3, 0.06), (4, 0.05)),
         torso=((0, (0.0, 0.0, 0.0)), (1.5, (15.0, -10.0, 0.0)), (2, (15.0, -10.0, 0.0)), (3, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1.5, "swing_back", "forward"), (2, "swing_back", "forward"),
               (3, "relaxed", "relaxed"))),
    Move("squat_bounce", ("hiphop", "house", "rock"), 4, "a wide stance and deep bounces, knees past 40 degrees", 1,
         left=(Plant(1, 0.3, 0.0), Plant(4, S, 0.0)),
         bounce=((0, 0.05), (1, 0.12), (1.5, 0.06), (2, 0.2), (2.5, 0.08), (3, 0.2), (3.5, 0.08), (4, 0.06)),
         torso=((0, (0.0, 0.0, 0.0)), (2, (14.0, 0.0, 0.0)), (3, (14.0, 0.0, 0.0)), (4, (0.0, 0.0, 0.0))),
         head=((0, (0.0, 0.0, 0.0)), (2, (15.0, 0.0, 0.0)), (2.5, (0.0, 0.0, 0.0)), (3, (15.0, 0.0, 0.0)),
               (4, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "fist_side", "fist_side"), (2, "chest", "chest"),
               (3, "fist_side", "fist_side"), (4, "relaxed", "relaxed"))),
    Move("hip_sway", ("latin", "ballad", "house"), 4, "weight side to side with the hips rolling over it", 0,
         left=(Plant(1, 0.25, 0.0), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.06, 0.02),
         weight=((1, 0.85), (2, 0.15), (3, 0.85), (4, 0.5)),
         hips=((0, (0.0, 0.0)), (1, (9.0, 10.0)), (2, (-9.0, -10.0)), (3, (9.0, 10.0)), (4, (0.0, 0.0))),
         torso=((0, (0.0, 0.0, 0.0)), (1, (0.0, -6.0, -6.0)), (2, (0.0, 6.0, 6.0)), (3, (0.0, -6.0, -6.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "hips", "hips"), (3.5, "hips", "hips"), (4, "relaxed", "relaxed"))),
    Move("body_wave", ("hiphop", "ballad", "house"), 4, "a wave rolling down the spine from the head to the knees", 1,
         bounce=((0, 0.04), (1, 0.04), (1.5, 0.14), (2, 0.05), (3, 0.04), (3.5, 0.14), (4, 0.05)),
         torso=((0, (0.0,) * 9), (0.5, (-4.0, 0, 0, -8.0, 0, 0, 18.0, 0, 0)), (1, (8.0, 0, 0, 16.0, 0, 0, -10.0, 0, 0)),
                (1.5, (16.0, 0, 0, -6.0, 0, 0, -8.0, 0, 0)), (2, (0.0,) * 9),
                (2.5, (-4.0, 0, 0, -8.0, 0, 0, 18.0, 0, 0)), (3, (8.0, 0, 0, 16.0, 0, 0, -10.0, 0, 0)),
                (3.5, (16.0, 0, 0, -6.0, 0, 0, -8.0, 0, 0)), (4, (0.0,) * 9)),
         head=((0, (0.0, 0.0, 0.0)), (0.5, (20.0, 0.0, 0.0)), (1, (-10.0, 0.0, 0.0)), (2, (0.0, 0.0, 0.0)),
               (2.5, (20.0, 0.0, 0.0)), (3, (-10.0, 0.0, 0.0)), (4, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (0.5, "wave_up", "wave_up"), (1, "side_low", "side_low"),
               (1.5, "wave_down", "wave_down"), (2, "relaxed", "relaxed"), (2.5, "wave_up", "wave_up"),
               (3, "side_low", "side_low"), (3.5, "wave_down", "wave_down"), (4, "relaxed", "relaxed"))),
    Move("body_roll", ("latin", "ballad", "hiphop"), 4, "the chest circling: forward, side, back, side", 0,
         left=(Plant(1, 0.22, 0.0), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.07, 0.03),
         torso=((0, (0.0, 0.0, 0.0)), (1, (12.0, 0.0, 0.0)), (2, (0.0, 0.0, 12.0)), (3, (-8.0, 0.0, 0.0)),
                (3.5, (0.0, 0.0, -12.0)), (4, (0.0, 0.0, 0.0))),
         hips=((0, (0.0, 0.0)), (2, (-6.0, 0.0)), (3.5, (6.0, 0.0)), (4, (0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "hug", "hug"), (2, "side_low", "v_up"), (3, "side", "side"),
               (3.5, "v_up", "side_low"), (4, "relaxed", "relaxed"))),
    Move("pivot_half", ("latin", "house", "hiphop", "ballad"), 4,
         "step forward and pivot a half turn on the balls of both feet", 1,
         right=(Plant(1, 0.05, 0.34, pivot=True, heel=15.0), Plant(4, S, 0.0, yaw=180.0)),
         left=(Plant(0, S, 0.0, pivot=True, heel=15.0), Plant(3, -S, 0.0, yaw=180.0)),
         turn=180.0,
         yaw=((0, 0.0), (1, 0.0), (1.2, 0.0), (2, 180.0), (4, 180.0)),
         bounce=((0, 0.04), (1, 0.08), (1.2, 0.02), (2, 0.03), (3, 0.07), (4, 0.05)),
         arms=((0, "relaxed", "relaxed"), (1, "forward", "swing_back"), (2, "side_low", "side_low"),
               (3, "bent", "bent"), (4, "relaxed", "relaxed")), scalable=False),
    Move("pivot_full", ("latin", "house", "ballad"), 8, "two pivot half turns: a whole turn on the spot", 2,
         right=(Plant(1, 0.05, 0.34, pivot=True, heel=15.0), Plant(4, S, 0.0, yaw=180.0),
                Plant(5, -0.05, -0.34, yaw=180.0, pivot=True, heel=15.0), Plant(8, -S, 0.0, yaw=360.0)),
         left=(Plant(0, S, 0.0, pivot=True, heel=15.0), Plant(3, -S, 0.0, yaw=180.0, pivot=True, heel=15.0),
               Plant(7, S, 0.0, yaw=360.0)),
         turn=360.0,
         yaw=((0, 0.0), (1.2, 0.0), (2, 180.0), (5.2, 180.0), (6, 360.0), (8, 360.0)),
         bounce=((0, 0.04), (1, 0.08), (1.2, 0.02), (2, 0.03), (3, 0.07), (5, 0.08), (5.2, 0.02), (6, 0.03),
                 (7, 0.07), (8, 0.05)),
         arms=((0, "relaxed", "relaxed"), (1, "forward", "swing_back"), (2, "side", "side"), (3, "bent", "bent"),
               (5, "swing_back", "forward"), (6, "side", "side"), (7, "bent", "bent"), (8, "relaxed", "relaxed")),
         scalable=False),
    Move("spin", ("house", "latin", "ballad", "hiphop"), 4, "a whole turn on the ball of one foot, the other knee up", 2,
         left=(Plant(0, S, 0.0, pivot=True, heel=25.0),),
         right=(Plant(0, -S, 0.0, off=1.0), Plant(3.5, -S, 0.0, yaw=360.0)),
         vias_right=(Via(1.5, 0.02, 0.3, 0.12, 30.0), Via(2.8, 0.02, 0.3, 0.12, 30.0)),
         turn=360.0,
         yaw=((0, 0.0), (1.2, 0.0), (3.0, 360.0), (4, 360.0)),
         bounce=((0, 0.04), (1, 0.1), (1.2, -0.03), (2.8, -0.03), (3.5, 0.07), (4, 0.05)),
         arms=((0, "relaxed", "relaxed"), (1, "side", "side"), (1.3, "hug", "hug"), (2.8, "hug", "hug"),
               (3.5, "side", "side"), (4, "relaxed", "relaxed")), scalable=False),
    Move("hop", ("rock", "hiphop", "house", "latin"), 4, "two hops on one foot, the other knee lifted", 2,
         left=(Plant(0, S, 0.0, off=1.55), Plant(2, S, 0.0, off=2.55), Plant(3, S, 0.0)),
         right=(Plant(0, -S, 0.0, off=0.6), Plant(4, -S, 0.0)),
         vias_right=(Via(1.0, -0.12, 0.35, 0.2, 30.0), Via(3.2, -0.12, 0.35, 0.2, 30.0)),
         jumps=((1.55, 2.0), (2.55, 3.0)),
         bounce=((0, 0.04), (1, 0.09), (1.55, 0.0), (2, 0.0), (2.2, 0.08), (2.55, 0.0), (3, 0.0), (3.3, 0.09),
                 (4, 0.05)),
         arms=((0, "relaxed", "relaxed"), (1, "bent", "bent"), (2, "pump_low", "side_low"), (3, "side_low", "pump_low"),
               (4, "relaxed", "relaxed"))),
    Move("jump", ("house", "rock", "hiphop", "latin"), 4, "jump out to a wide stance and back in, both feet in the air", 2,
         left=(Plant(0, S, 0.0, off=1.45), Plant(2, 0.3, 0.0, off=3.45), Plant(4, S, 0.0)),
         right=(Plant(0, -S, 0.0, off=1.45), Plant(2, -0.3, 0.0, off=3.45), Plant(4, -S, 0.0)),
         jumps=((1.45, 2.0), (3.45, 4.0)),
         bounce=((0, 0.04), (1, 0.16), (1.45, -0.01), (2, -0.01), (2.4, 0.15), (3, 0.12), (3.45, -0.01),
                 (4, -0.01)),
         arms=((0, "relaxed", "relaxed"), (1, "swing_back", "swing_back"), (1.7, "v_up", "v_up"), (2, "v_up", "v_up"),
               (3, "swing_back", "swing_back"), (3.7, "side_low", "side_low"), (4, "down", "down")),
         scalable=False),
    Move("jump_turn", ("hiphop", "rock", "house", "ballad"), 4, "two jumps, each a half turn in the air", 2,
         left=(Plant(0, S, 0.0, off=1.45), Plant(2, -S, 0.0, yaw=180.0, off=3.45), Plant(4, S, 0.0, yaw=360.0)),
         right=(Plant(0, -S, 0.0, off=1.45), Plant(2, S, 0.0, yaw=180.0, off=3.45), Plant(4, -S, 0.0, yaw=360.0)),
         jumps=((1.45, 2.0), (3.45, 4.0)),
         turn=360.0,
         yaw=((0, 0.0), (1.45, 0.0), (2.0, 180.0), (3.45, 180.0), (4, 360.0)),
         bounce=((0, 0.04), (1, 0.16), (1.45, -0.01), (2, -0.01), (2.4, 0.15), (3, 0.13), (3.45, -0.01),
                 (4, -0.01)),
         arms=((0, "relaxed", "relaxed"), (1, "swing_back", "swing_back"), (1.7, "hug", "hug"), (2.2, "side", "side"),
               (3, "swing_back", "swing_back"), (3.7, "hug", "hug"), (4, "side_low", "side_low")),
         scalable=False),
    Move("leap", ("ballad", "latin", "house"), 4, "a step and a leap forward from one foot to the other, walked back", 2,
         right=(Plant(1, -S, 0.3, off=1.55), Plant(3, -S, 0.0, lift=0.25)),
         left=(Plant(0, S, 0.0, off=1.2), Plant(2, S, 0.7, lift=0.2, swing=0.8), Plant(4, S, 0.0)),
         jumps=((1.55, 2.0),),
         bounce=((0, 0.04), (1, 0.12), (1.55, -0.01), (2, 0.0), (2.4, 0.14), (3, 0.06), (4, 0.05)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (6.0, 0.0, 0.0)), (1.8, (-8.0, 0.0, 0.0)), (2.4, (10.0, 0.0, 0.0)),
                (3, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "swing_back", "swing_back"), (1.8, "v_up", "side"), (2.4, "side_low", "side_low"),
               (3, "relaxed", "relaxed")), scalable=False),
    Move("paddle_turn", ("house", "hiphop", "latin", "ballad", "rock"), 4,
         "a whole turn on the spot in four steps, each foot pivoting while the other steps round", 1,
         left=_PADDLE[0], right=_PADDLE[1], yaw=_PADDLE[2], turn=-360.0,
         bounce=beat_bounce(4, 0.07),
         arms=((0, "relaxed", "relaxed"), (1, "side_low", "side_low"), (2, "bent", "bent"), (3, "side_low", "side_low"),
               (4, "relaxed", "relaxed")), scalable=False),
    Move("arm_wave", ("house", "ballad", "hiphop", "latin"), 4, "a wave travelling from one hand through the shoulders to the other", 0,
         left=(Plant(1, 0.25, 0.0), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.05, 0.02),
         torso=((0, (0.0, 0.0, 0.0)), (1, (0.0, 0.0, -6.0)), (2, (0.0, 0.0, 0.0)), (3, (0.0, 0.0, 6.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=((0, "side", "side"), (0.5, "wave_up", "side"), (1, "wave_down", "side"), (1.5, "side", "wave_up"),
               (2, "side", "wave_down"), (2.5, "side", "wave_up"), (3, "wave_up", "wave_down"),
               (3.5, "wave_down", "side"), (4, "side", "side"))),
    Move("clap_step", ("rock", "hiphop", "house", "latin"), 4, "step out and close, a clap on 2 and 4", 0,
         left=(Plant(1, 0.4, 0.0), Plant(4, S, 0.0)),
         right=(Plant(2, 0.2, 0.0), Plant(3, -S, 0.0)),
         bounce=beat_bounce(4, 0.06),
         arms=((0, "clap", "clap"), (1, "clap_open", "clap_open"), (2, "clap", "clap"), (3, "clap_open", "clap_open"),
               (4, "clap", "clap"))),
    Move("punch", ("hiphop", "rock"), 4, "a wide stance, punches left, right and to the sky", 2,
         left=(Plant(1, 0.3, 0.0), Plant(4, S, 0.0)),
         bounce=((0, 0.05), (1, 0.12), (1.5, 0.07), (2, 0.12), (2.5, 0.07), (3, 0.14), (4, 0.06)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (0.0, -18.0, 0.0)), (2, (0.0, 18.0, 0.0)), (3, (-5.0, 0.0, 0.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=((0, "chamber", "chamber"), (1, "chamber", "punch"), (2, "punch", "chamber"), (3, "chamber", "punch_up"),
               (4, "chamber", "chamber"))),
    Move("point", ("house", "rock", "latin"), 4, "the disco point: up to the corner, down across the body", 1,
         left=(Plant(1, 0.35, 0.0), Plant(2, 0.22, 0.0, weight=False, off=2.5), Plant(3, S, 0.0)),
         hips=((0, (0.0, 0.0)), (1, (6.0, 0.0)), (3, (-6.0, 0.0)), (4, (0.0, 0.0))),
         bounce=beat_bounce(4, 0.05),
         arms=((0, "hips", "relaxed"), (1, "hips", "point_up"), (2, "hips", "point_across"), (3, "hips", "point_up"),
               (4, "hips", "relaxed"))),
    Move("cha_cha", ("latin",), 8, "the cha-cha basic: rock forward, recover, cha-cha-cha, and back", 1,
         left=(Plant(1, S, 0.3), Plant(3, S, 0.0), Plant(4, S, -0.02), Plant(7.5, S, 0.0)),
         right=(Plant(2, -S, 0.02), Plant(3.5, -S, -0.02), Plant(5, -S, -0.3), Plant(7, -S, 0.0), Plant(8, -S, 0.0)),
         lift=0.06,
         bounce=((0, 0.05), (1, 0.07), (2, 0.07), (3, 0.06), (3.5, 0.08), (4, 0.06), (5, 0.07), (6, 0.07), (7, 0.06),
                 (7.5, 0.08), (8, 0.06)),
         hips=((0, (0.0, 0.0)), (1, (8.0, 10.0)), (2, (-8.0, -10.0)), (3, (8.0, 10.0)), (3.5, (-8.0, -10.0)),
               (4, (8.0, 10.0)), (5, (-8.0, -10.0)), (6, (8.0, 10.0)), (7, (-8.0, -10.0)), (7.5, (8.0, 10.0)),
               (8, (0.0, 0.0))),
         arms=((0, "bent", "bent"), (1, "side_low", "bent"), (3, "bent", "side_low"), (5, "bent", "side_low"),
               (7, "side_low", "bent"), (8, "bent", "bent"))),
    Move("charleston", ("rock", "house", "latin"), 4, "Charleston: step forward, kick, back, with swinging arms", 2,
         left=(Plant(1, S, 0.25, yaw=-10.0), Plant(4, S, 0.0)),
         right=(Plant(0, -S, 0.0, off=1.5), Plant(3, -S, 0.0)),
         vias_right=(Via(2.0, -0.1, 0.38, 0.45, 35.0),),
         yaw=((0, 0.0), (1, -12.0), (2, 12.0), (3, -12.0), (4, 0.0)),
         bounce=beat_bounce(4, 0.08, 0.02),
         torso=((0, (0.0, 0.0, 0.0)), (1, (8.0, 0.0, 0.0)), (2, (-4.0, 0.0, 0.0)), (3, (8.0, 0.0, 0.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=alternate(4, ("swing_back", "swing_fwd"), ("swing_fwd", "swing_back"))),
    Move("cabbage_patch", ("hiphop", "rock"), 4, "the Cabbage Patch: fists circling at the chest, weight rocking", 1,
         left=(Plant(1, 0.28, 0.0), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.08, 0.03),
         weight=((1, 0.75), (2, 0.25), (3, 0.75), (4, 0.5)),
         hips=((0, (0.0, 0.0)), (1, (5.0, 0.0)), (2, (-5.0, 0.0)), (3, (5.0, 0.0)), (4, (0.0, 0.0))),
         torso=((0, (0.0, 0.0, 0.0)), (1, (6.0, 12.0, 0.0)), (2, (6.0, -12.0, 0.0)), (3, (6.0, 12.0, 0.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=((0, "chest", "chest"), (0.5, "cabbage_out", "cabbage_in"), (1, "cabbage_in", "cabbage_out"),
               (1.5, "cabbage_out", "cabbage_in"), (2, "cabbage_in", "cabbage_out"), (2.5, "cabbage_out", "cabbage_in"),
               (3, "cabbage_in", "cabbage_out"), (3.5, "cabbage_out", "cabbage_in"), (4, "chest", "chest"))),
    Move("twist", ("rock", "latin"), 4, "the Twist: hips and heels swivelling on the balls of the feet, knees bent", 1,
         left=(Plant(0, S, 0.0, pivot=True, heel=10.0),),
         right=(Plant(0, -S, 0.0, pivot=True, heel=10.0),),
         weight=((0, 0.5), (4, 0.5)),
         yaw=((0, 0.0), (1, -25.0), (2, 25.0), (3, -25.0), (4, 0.0)),
         bounce=((0, 0.08), (1, 0.12), (2, 0.14), (3, 0.12), (4, 0.08)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (8.0, 35.0, 0.0)), (2, (8.0, -35.0, 0.0)), (3, (8.0, 35.0, 0.0)),
                (4, (0.0, 0.0, 0.0))),
         arms=alternate(4, ("swing_back", "swing_fwd"), ("swing_fwd", "swing_back")), scalable=False),
    Move("v_step", ("house", "hiphop"), 4, "the V-step: out forward right, out forward left, back, back", 1,
         right=(Plant(1, -0.38, 0.3), Plant(3, -S, 0.0)),
         left=(Plant(2, 0.38, 0.3), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.08),
         arms=((0, "bent", "bent"), (1, "bent", "side"), (2, "side", "side"), (3, "bent", "side_low"),
               (4, "bent", "bent"))),
    Move("stomp", ("rock", "hiphop"), 4, "stomps on each count with fist pumps and head nods", 2,
         left=(Plant(1, 0.2, 0.05), Plant(3, S, 0.0)),
         right=(Plant(2, -0.2, 0.05), Plant(4, -S, 0.0)),
         lift=0.16,
         bounce=beat_bounce(4, 0.1, 0.02),
         head=((0, (0.0, 0.0, 0.0)), (1, (22.0, 0.0, 0.0)), (1.5, (0.0, 0.0, 0.0)), (2, (22.0, 0.0, 0.0)),
               (2.5, (0.0, 0.0, 0.0)), (3, (22.0, 0.0, 0.0)), (3.5, (0.0, 0.0, 0.0)), (4, (22.0, 0.0, 0.0))),
         arms=alternate(4, ("pump_low", "pump_high"), ("pump_high", "pump_low"))),
    Move("reach", ("ballad", "latin"), 4, "a step to the side and a long reach up over the head", 0,
         left=(Plant(1, 0.5, 0.1), Plant(3, S, 0.0)),
         bounce=((0, 0.04), (1, 0.12), (2, 0.02), (3, 0.06), (4, 0.04)),
         torso=((0, (0.0, 0.0, 0.0)), (1, (4.0, 0.0, 0.0)), (2, (0.0, 0.0, -16.0)), (3, (0.0, 0.0, 0.0))),
         head=((0, (0.0, 0.0, 0.0)), (2, (-15.0, 20.0, 0.0)), (3, (0.0, 0.0, 0.0))),
         arms=((0, "relaxed", "relaxed"), (1, "side_low", "side_low"), (2, "side_low", "reach_up"),
               (3, "side_low", "side"), (4, "relaxed", "relaxed"))),
    Move("sway_arms", ("ballad",), 4, "arms overhead swaying with the weight, side to side", 0,
         left=(Plant(1, 0.25, 0.0), Plant(4, S, 0.0)),
         bounce=beat_bounce(4, 0.05, 0.02),
         weight=((1, 0.8), (3, 0.2), (4, 0.5)),
         hips=((0, (0.0, 0.0)), (1, (7.0, 0.0)), (3, (-7.0, 0.0)), (4, (0.0, 0.0))),
         torso=((0, (0.0, 0.0, 0.0)), (1, (0.0, 0.0, -10.0)), (3, (0.0, 0.0, 10.0)), (4, (0.0, 0.0, 0.0))),
         arms=((0, "v_up", "v_up"), (1, "up", "v_up"), (3, "v_up", "up"), (4, "v_up", "v_up"))),
    Move("fist_pump", ("house", "rock"), 4, "a step-touch with the fist pumped to the sky on every count", 1,
         left=(Plant(1, 0.42, 0.0), Plant(4, S, 0.0)),
         right=(Plant(2, 0.24, 0.0, weight=False, off=2.5), Plant(3, -S, 0.0)),
         bounce=beat_bounce(4, 0.07),
         arms=((0, "relaxed", "pump_low"), (0.5, "relaxed", "pump_low"), (1, "relaxed", "pump_high"),
               (1.5, "relaxed", "pump_low"), (2, "relaxed", "pump_high"), (2.5, "relaxed", "pump_low"),
               (3, "relaxed", "pump_high"), (3.5, "relaxed", "pump_low"), (4, "relaxed", "relaxed"))),
)

#: Moves the scheduler makes itself: a formation change walked on the beat, and the
#: groove in place of a dancer who waits (call and response, canon lead-ins, holds).
WALK = "walk"
GROOVE = "groove"
MOVE_NAMES: tuple[str, ...] = tuple(m.name for m in MOVES) + (WALK, GROOVE)
MOVE_INDEX: dict[str, int] = {name: i for i, name in enumerate(MOVE_NAMES)}
BY_NAME: dict[str, Move] = {m.name: m for m in MOVES}

GROOVE_MOVE = Move(GROOVE, ("house", "hiphop", "latin", "ballad", "rock"), 4,
                   "waiting in time: light steps in place on the beat, arms loose, head nodding", 0,
                   left=(Plant(1, S, 0.0), Plant(3, S, 0.0)), right=(Plant(2, -S, 0.0), Plant(4, -S, 0.0)), lift=0.05,
                   bounce=beat_bounce(4, 0.05, 0.01),
                   head=((0, (8.0, 0.0, 0.0)), (0.5, (0.0, 0.0, 0.0)), (1, (8.0, 0.0, 0.0)), (1.5, (0.0, 0.0, 0.0)),
                         (2, (8.0, 0.0, 0.0)), (2.5, (0.0, 0.0, 0.0)), (3, (8.0, 0.0, 0.0)), (3.5, (0.0, 0.0, 0.0)),
                         (4, (8.0, 0.0, 0.0))),
                   arms=alternate(4, ("relaxed", "bent"), ("bent", "relaxed")))


def style_moves(style: str) -> tuple[Move, ...]:
    """The moves of ``style`` (every move for a style none names)."""
    chosen = tuple(m for m in MOVES if style in m.styles)
    return chosen or MOVES
