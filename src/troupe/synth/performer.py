"""A dancer's performance: the placements of moves laid out on the beat clock and realised as motion.

:func:`score` turns one dancer's :class:`Placement` list (what :mod:`troupe.synth.choreo_synth` plans)
into timelines in world coordinates and seconds: where each foot is planted, swing waypoints, jumps,
and eased keys for heading, bounce, torso, head, hips and arms. :func:`realise` turns a score into
motion: the feet on the floor, the pelvis over the weight (ballistic in flight), the legs by analytic
IK (:mod:`troupe.synth.leg_ik`), so a planted foot never slides or sinks, and the upper body layered
on top; every frame labelled with its move.

Joint rotation axes follow SMPL's rest pose (T-pose facing +z, y up, the left side on +x).
Dimension legend: ``t`` frames, ``j`` joints (24).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import gaussian_filter1d

from troupe import skeleton
from troupe.synth import leg_ik
from troupe.synth import moves as mv

J = skeleton.JOINT_INDEX
#: Shortest flight (s) of a jump or hop: at least this long with no foot on the floor.
MIN_FLIGHT_S = 0.3
GRAVITY = 9.81  # m/s^2
#: How far (m) the pelvis sits behind the toes, in the body's frame.
PELVIS_BEHIND_TOES = 0.075

@dataclass(frozen=True)
class BeatClock:
    """Counts (beats from the first beat) <-> seconds, through the track's beat times,
    extended at the ends at the track's tempo."""

    beat_times: np.ndarray
    tempo_bpm: float

    def time(self, count: np.ndarray | float) -> np.ndarray:
        """Seconds at ``count`` (any shape)."""
        c = np.asarray(count, dtype=np.float64)
        b = self.beat_times
        period = 60.0 / self.tempo_bpm
        if len(b) < 2:
            return (b[0] if len(b) else 0.0) + c * period
        inside = np.interp(c, np.arange(len(b)), b)
        return np.where(c < 0, b[0] + c * period, np.where(c > len(b) - 1, b[-1] + (c - len(b) + 1) * period, inside))

    def count(self, seconds: np.ndarray | float) -> np.ndarray:
        """Counts at ``seconds`` (any shape)."""
        s = np.asarray(seconds, dtype=np.float64)
        b = self.beat_times
        period = 60.0 / self.tempo_bpm
        if len(b) < 2:
            return (s - (b[0] if len(b) else 0.0)) / period
        inside = np.interp(s, b, np.arange(len(b)))
        return np.where(s < b[0], (s - b[0]) / period, np.where(s > b[-1], len(b) - 1 + (s - b[-1]) / period, inside))


@dataclass(frozen=True)
class Placement:
    """A move danced by one dancer from global count ``start``.

    ``mirror`` dances it on the other side; ``scale`` stretches its steps; ``amp`` its
    bounce, torso and head; ``arm_lift`` raises its arms (degrees); ``end`` (x, z) is where
    it leaves the dancer, in its own frame (only walks travel)."""

    start: float
    move: mv.Move
    mirror: bool = False
    scale: float = 1.0
    amp: float = 1.0
    arm_lift: float = 0.0
    end: tuple[float, float] = (0.0, 0.0)


@dataclass
class _FootPlant:
    on: float  # seconds
    off: float | None
    x: float
    z: float
    yaw: float  # degrees, world
    pivot: bool
    heel: float
    heel_from: float
    weight: bool
    swing: float  # seconds of the swing that brings the foot here
    lift: float


@dataclass
class _Score:
    """One dancer's timelines, in world coordinates and seconds."""

    feet: dict[str, list[_FootPlant]] = field(default_factory=lambda: {"l": [], "r": []})
    vias: dict[str, list[tuple[float, float, float, float, float]]] = field(default_factory=lambda: {"l": [], "r": []})
    jumps: list[tuple[float, float]] = field(default_factory=list)
    keys: dict[str, list[tuple[float, np.ndarray]]] = field(default_factory=dict)
    weight: list[tuple[float, float, list[tuple[float, float]]]] = field(default_factory=list)
    labels: list[tuple[float, float, int]] = field(default_factory=list)

    def key(self, channel: str, t: float, value) -> None:
        self.keys.setdefault(channel, []).append((t, np.atleast_1d(np.asarray(value, dtype=np.float64))))


def score(placements: list[Placement], clock: BeatClock, origin: np.ndarray, lag: float) -> _Score:
    """Lay one dancer's placements out on the timeline, starting at ``origin`` (x, z) facing +z."""
    sc = _Score()
    o = np.asarray(origin, dtype=np.float64).copy()
    heading = 0.0
    for foot, sx in (("l", mv.STANCE_X), ("r", -mv.STANCE_X)):
        sc.feet[foot].append(_FootPlant(-1e9, None, o[0] + sx, o[1], 0.0, False, 0.0, -1e9, True, 0.0, 0.0))
    for pl in placements:
        m = pl.move
        t_of = lambda c: float(clock.time(pl.start + c)) + lag  # noqa: E731
        t0, t1 = t_of(0.0), t_of(m.counts)
        sc.labels.append((t0, t1, mv.MOVE_INDEX[m.name]))
        sgn = -1.0 if pl.mirror else 1.0
        takeoffs = {}
        for a, b in m.jumps:
            land = t_of(b)
            take = min(t_of(a), land - MIN_FLIGHT_S)
            takeoffs[a] = take
            sc.jumps.append((take, land))

        def world(foot: str, x: float, z: float) -> tuple[float, float]:
            if m.scalable and pl.scale != 1.0:
                sx = mv.STANCE_X if foot == "l" else -mv.STANCE_X
                x, z = sx + pl.scale * (x - sx), pl.scale * z
            wx, wz = mv.turned(heading, x, z)
            return o[0] + wx, o[1] + wz

        for src, foot in ((m.left, "l"), (m.right, "r")):
            dst = ("r" if foot == "l" else "l") if pl.mirror else foot
            for p in src:
                x = sgn * p.x
                off = None if p.off is None else (takeoffs.get(p.off, t_of(p.off)))
                if p.on == 0:
                    last = sc.feet[dst][-1]
                    last.off, last.pivot, last.heel, last.heel_from = off, p.pivot, p.heel, t0
                    continue
                wx, wz = world(dst, x, p.z)
                sc.feet[dst].append(_FootPlant(t_of(p.on), off, wx, wz, heading + sgn * p.yaw, p.pivot, p.heel,
                                               t_of(p.on), p.weight, t_of(p.on) - t_of(p.on - (p.swing or m.swing)),
                                               p.lift if p.lift is not None else m.lift))
        for src, foot in ((m.vias_left, "l"), (m.vias_right, "r")):
            dst = ("r" if foot == "l" else "l") if pl.mirror else foot
            for v in src:
                sc.vias[dst].append((t_of(v.at), sgn * v.x, v.y, v.z, v.pitch))
        for c, deg in m.yaw or ((0, 0.0), (m.counts, m.turn)):
            sc.key("yaw", t_of(c), heading + sgn * deg)
        for c, depth in (m.bounce if m.bounce is not None else mv.beat_bounce(m.counts)):
            sc.key("bounce", t_of(c), depth * pl.amp)
        flip9 = np.tile([1.0, sgn, sgn], 3)
        for c, v in m.torso:
            v = np.asarray(v, dtype=np.float64)
            sc.key("torso", t_of(c), (np.repeat(v[None], 3, 0).ravel() / 3 if v.size == 3 else v) * flip9 * pl.amp)
        for c, v in m.head:
            sc.key("head", t_of(c), np.asarray(v) * [1.0, sgn, sgn] * pl.amp)
        for c, v in m.hips:
            sc.key("hips", t_of(c), np.asarray(v) * sgn * pl.amp)
        for c, left, right in m.arms:
            if pl.mirror:
                left, right = right, left
            for side, name in (("arm_l", left), ("arm_r", right)):
                pose = np.array(mv.ARM_POSES[name])
                if -50.0 < pose[1] < 70.0:
                    pose[1] += pl.arm_lift
                sc.key(side, t_of(c), pose)
        if m.weight:
            sc.weight.append((t0, t1, [(t_of(c), w if not pl.mirror else 1.0 - w) for c, w in m.weight]))
        ex, ez = pl.end
        dx, dz = mv.turned(heading, sgn * ex, ez)
        o += (dx, dz)
        heading += sgn * m.turn
    for foot in ("l", "r"):
        plants = sc.feet[foot]
        for a, b in zip(plants[:-1], plants[1:]):
            if a.off is None:
                a.off = b.on - b.swing
            a.off = min(max(a.off, a.on), b.on - 1e-3)
    return sc


def _eased(keys: list[tuple[float, np.ndarray]], t: np.ndarray, default: np.ndarray) -> np.ndarray:
    """Key values (len(t), d) eased in and out between keys (a later key at the same time wins);
    held before the first key and after the last."""
    if not keys:
        return np.broadcast_to(default, (len(t), len(default))).copy()
    times = np.array([k[0] for k in keys])
    vals = np.stack([k[1] for k in keys])
    order = np.argsort(times, kind="stable")
    times, vals = times[order], vals[order]
    keep = np.append(times[1:] - times[:-1] > 1e-6, True)  # the last of equal times
    times, vals = times[keep], vals[keep]
    idx = np.clip(np.searchsorted(times, t, side="right") - 1, 0, len(times) - 1)
    nxt = np.minimum(idx + 1, len(times) - 1)
    span = np.maximum(times[nxt] - times[idx], 1e-9)
    u = np.clip((t - times[idx]) / span, 0.0, 1.0)
    u = np.where(nxt == idx, 0.0, u)
    e = u * u * (3 - 2 * u)
    return vals[idx] + (vals[nxt] - vals[idx]) * e[:, None]


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


@dataclass(frozen=True)
class Dancer:
    """One realised dancer: local joint rotations (t, 24, 3, 3), pelvis position (t, 3) m,
    move label per frame (t,) (an index of :data:`troupe.synth.moves.MOVE_NAMES`, -1 for none)."""

    rotations: np.ndarray
    root: np.ndarray
    move_ids: np.ndarray


def realise(sc: _Score, n_frames: int, fps: int, knee_reach: float = 0.79) -> Dancer:
    """Turn a dancer's score into joint rotations and a pelvis path (see the module docstring).

    ``knee_reach`` is the hip-to-ankle distance (m) of the standing leg: below the leg's
    length, so the dancer stands with soft knees.
    """
    t = np.arange(n_frames) / fps
    sig = lambda s: max(s * fps, 1e-3)  # noqa: E731  (seconds -> frames for gaussian_filter1d)
    heading = _eased(sc.keys.get("yaw", []), t, np.zeros(1))[:, 0]
    hips = _eased(sc.keys.get("hips", []), t, np.zeros(2))
    yaw = np.deg2rad(heading + hips[:, 1])

    # --- feet on the floor: planted state, toe position, heading, heel; anchors in swings
    state = {}
    for foot in ("l", "r"):
        plants = sc.feet[foot]
        on = np.array([p.on for p in plants])
        off = np.array([p.off if p.off is not None else np.inf for p in plants])
        k = np.clip(np.searchsorted(on, t, side="right") - 1, 0, len(plants) - 1)
        planted = t <= off[k]
        nxt = np.minimum(k + 1, len(plants) - 1)
        u = np.clip((t - off[k]) / np.maximum(on[nxt] - off[k], 1e-9), 0.0, 1.0)
        xz_k = np.array([[p.x, p.z] for p in plants])
        anchor = np.where(planted[:, None], xz_k[k], xz_k[k] + (xz_k[nxt] - xz_k[k]) * _smoothstep(u)[:, None])
        bearing = planted & np.array([p.weight for p in plants])[k]
        state[foot] = dict(plants=plants, k=k, nxt=nxt, planted=planted, u=u, anchor=anchor, bearing=bearing,
                           on=on, off=off)

    # --- the weight: on the foot that bears it alone, else the move's split or the foot that landed last
    wl = np.full(n_frames, np.nan)
    only_l = state["l"]["bearing"] & ~state["r"]["bearing"]
    only_r = state["r"]["bearing"] & ~state["l"]["bearing"]
    both = state["l"]["bearing"] & state["r"]["bearing"]
    last_l = state["l"]["on"][state["l"]["k"]] >= state["r"]["on"][state["r"]["k"]]
    wl[both] = np.where(last_l[both], 0.8, 0.2)
    for t0, t1, keys in sc.weight:
        inside = both & (t >= t0) & (t < t1)
        if inside.any():
            wl[inside] = _eased([(a, np.array([w])) for a, w in keys], t[inside], np.array([0.5]))[:, 0]
    wl[only_l], wl[only_r] = 1.0, 0.0
    good = ~np.isnan(wl)
    wl = np.interp(t, t[good], wl[good]) if good.any() else np.full(n_frames, 0.5)
    wl = gaussian_filter1d(wl, sig(0.07), mode="nearest")

    # --- the pelvis over the feet, behind the toes
    al, ar = state["l"]["anchor"], state["r"]["anchor"]
    mid = (al + ar) / 2
    support = wl[:, None] * al + (1 - wl[:, None]) * ar
    behind = np.stack(mv.turned(heading, 0.0, -PELVIS_BEHIND_TOES), -1)
    pxz = mid + 0.75 * (support - mid) + behind
    pxz = gaussian_filter1d(pxz, sig(0.05), axis=0, mode="nearest")
    air = np.zeros(n_frames, dtype=bool)
    flights = []
    for t0, t1 in sc.jumps:
        i0, i1 = int(np.ceil(t0 * fps)), int(np.floor(t1 * fps))
        if i1 <= 0 or i0 >= n_frames:
            continue
        a, b = max(i0 - 1, 0), min(i1 + 1, n_frames - 1)
        inside = (t > t0) & (t < t1)
        air |= inside
        flights.append((t0, t1, a, b, inside))
        w = (t[inside] - t[a]) / max(t[b] - t[a], 1e-9)
        pxz[inside] = pxz[a] + (pxz[b] - pxz[a]) * w[:, None]

    roll = np.deg2rad(hips[:, 0] + 5.0 * (wl - 0.5) * 2.0)
    bounce = _eased(sc.keys.get("bounce", []), t, np.zeros(1))[:, 0]
    pitch = np.deg2rad(4.0 + 40.0 * np.clip(bounce, 0.0, None))
    pelvis_rot = leg_ik.rot_y(yaw) @ leg_ik.rot_x(pitch) @ leg_ik.rot_z(roll)

    # --- toe paths: planted, swinging (through waypoints relative to the body), flying
    def body_point(i: np.ndarray, x: float, z: float) -> np.ndarray:
        wx, wz = mv.turned(heading[i], x, z)
        return np.stack((pxz[i, 0] + wx, pxz[i, 1] + wz), -1)

    toes, foot_rots = {}, {}
    for foot in ("l", "r"):
        s = state[foot]
        plants = s["plants"]
        toe = np.zeros((n_frames, 3))
        fyaw = np.zeros(n_frames)
        fpitch = np.zeros(n_frames)
        pl = s["planted"]
        k = s["k"]
        toe[:, 0], toe[:, 2] = s["anchor"][:, 0], s["anchor"][:, 1]
        base_yaw = np.array([p.yaw for p in plants])
        piv = np.array([p.pivot for p in plants])
        start = np.array([max(p.heel_from, p.on) for p in plants])
        h_at_start = np.interp(start, t, heading)
        fyaw[pl] = base_yaw[k[pl]] + np.where(piv[k[pl]], heading[pl] - h_at_start[k[pl]], 0.0)
        heel = np.array([p.heel for p in plants])
        ramp = np.minimum(np.clip((t - start[k]) / 0.15, 0, 1), np.clip((s["off"][k] - t) / 0.15, 0, 1))
        fpitch[pl] = (heel[k] * _smoothstep(ramp))[pl]
        swing = ~pl
        # swing: from the lift-off plant through the vias to the landing plant
        vias = sorted(sc.vias[foot])
        for ki in np.unique(k[swing]):
            idx = np.flatnonzero(swing & (k == ki))
            a, b = plants[ki], plants[min(ki + 1, len(plants) - 1)]
            ta, tb = a.off, b.on
            inner = [v for v in vias if ta < v[0] < tb]
            # waypoints: (time, kind, data)
            way = [(ta, "plant", a)] + [(v[0], "via", v) for v in inner] + [(tb, "plant", b)]
            seg = np.searchsorted([w[0] for w in way], t[idx], side="right") - 1
            seg = np.clip(seg, 0, len(way) - 2)
            for si in np.unique(seg):
                j = idx[seg == si]
                (wa_t, ka, da), (wb_t, kb, db) = way[si], way[si + 1]
                u = np.clip((t[j] - wa_t) / max(wb_t - wa_t, 1e-9), 0, 1)
                pa = np.tile([da.x, da.z], (len(j), 1)) if ka == "plant" else body_point(j, da[1], da[3])
                pb = np.tile([db.x, db.z], (len(j), 1)) if kb == "plant" else body_point(j, db[1], db[3])
                ya = 0.0 if ka == "plant" else da[2]
                yb = 0.0 if kb == "plant" else db[2]
                if ka == "plant" and kb == "plant":
                    hor = _smoothstep((u - 0.12) / 0.76)
                    y = b.lift * np.sin(np.pi * u) ** 0.7
                    pitch_f = 15.0 * np.sin(np.pi * u)
                elif ka == "plant":
                    hor = _smoothstep((u - 0.15) / 0.85)
                    y = yb * (1 - (1 - u) ** 2)
                    pitch_f = db[4] * u
                elif kb == "plant":
                    hor = _smoothstep(u / 0.85)
                    y = ya * (1 - u ** 2)
                    pitch_f = da[4] * (1 - u)
                else:
                    hor = _smoothstep(u)
                    y = ya + (yb - ya) * hor
                    pitch_f = da[4] + (db[4] - da[4]) * hor
                xz = pa + (pb - pa) * hor[:, None]
                toe[j, 0], toe[j, 1], toe[j, 2] = xz[:, 0], y, xz[:, 1]
                fpitch[j] = pitch_f
            ya_yaw, yb_yaw = a.yaw, b.yaw
            if a.pivot:
                ya_yaw = a.yaw + float(np.interp(ta, t, heading) - np.interp(max(a.heel_from, a.on), t, heading))
            uu = np.clip((t[idx] - ta) / max(tb - ta, 1e-9), 0, 1)
            fyaw[idx] = ya_yaw + (yb_yaw - ya_yaw) * _smoothstep(uu)
        toes[foot], foot_rots[foot] = toe, (fyaw, fpitch)

    # --- pelvis height: standing on soft knees over the planted feet, sinking by the bounce
    longest = min(leg_ik.leg_lengths("l")[1], leg_ik.leg_lengths("r")[1])
    stand = np.full(n_frames, np.inf)
    ceiling = np.full(n_frames, np.inf)
    ankles = {}
    for foot in ("l", "r"):
        fyaw, fpitch = foot_rots[foot]
        rot = leg_ik.foot_rotation(np.deg2rad(fyaw), np.deg2rad(fpitch))
        ankle = leg_ik.ankle_from_toe(foot, toes[foot], rot)
        ankles[foot] = (ankle, rot)
        down = state[foot]["planted"]
        h_stand = leg_ik.max_pelvis_height(foot, pxz, pelvis_rot, ankle, knee_reach)
        stand = np.where(down, np.minimum(stand, h_stand), stand)
        h_max = leg_ik.max_pelvis_height(foot, pxz, pelvis_rot, ankle, 0.995 * longest)
        ceiling = np.where(air, ceiling, np.minimum(ceiling, h_max))
    good = np.isfinite(stand)
    stand = np.interp(t, t[good], stand[good]) if good.any() else np.full(n_frames, skeleton.REST_PELVIS_HEIGHT)
    stand = gaussian_filter1d(stand, sig(0.08), mode="nearest")
    py = np.minimum(stand - bounce, ceiling)
    for t0, t1, a, b, inside in flights:
        w = (t[inside] - t[a]) / max(t[b] - t[a], 1e-9)
        py[inside] = py[a] + (py[b] - py[a]) * w + 0.5 * GRAVITY * (t[inside] - t0) * (t1 - t[inside])
    pelvis = np.stack((pxz[:, 0], py, pxz[:, 1]), -1)

    # --- feet in flight: carried by the body, tucked, toes pointed
    for t0, t1, a, b, inside in flights:
        for foot in ("l", "r"):
            s = state[foot]
            if s["planted"][inside].any() or not s["planted"][a] or not s["planted"][b]:
                continue  # this foot is on the floor or swinging through waypoints (a hop's free leg)
            rel_a = np.array(mv.turned(-heading[a], toes[foot][a, 0] - pelvis[a, 0], toes[foot][a, 2] - pelvis[a, 2]))
            rel_b = np.array(mv.turned(-heading[b], toes[foot][b, 0] - pelvis[b, 0], toes[foot][b, 2] - pelvis[b, 2]))
            ya, yb = toes[foot][a, 1] - pelvis[a, 1], toes[foot][b, 1] - pelvis[b, 1]
            w = (t[inside] - t[a]) / max(t[b] - t[a], 1e-9)
            rel = rel_a[None] + (rel_b - rel_a)[None] * w[:, None]
            wx, wz = mv.turned(heading[inside], rel[:, 0], rel[:, 1])
            toe = toes[foot]
            toe[inside, 0] = pelvis[inside, 0] + wx
            toe[inside, 2] = pelvis[inside, 2] + wz
            toe[inside, 1] = pelvis[inside, 1] + ya + (yb - ya) * w + 0.1 * np.sin(np.pi * w)
            fyaw, fpitch = foot_rots[foot]
            fyaw[inside] = heading[inside]
            fpitch[inside] = 30.0 * np.sin(np.pi * w)
            rot = leg_ik.foot_rotation(np.deg2rad(fyaw), np.deg2rad(fpitch))
            ankles[foot] = (leg_ik.ankle_from_toe(foot, toe, rot), rot)

    # --- the legs by IK, the upper body by layers
    mats = np.tile(np.eye(3), (n_frames, skeleton.NUM_JOINTS, 1, 1))
    mats[:, 0] = pelvis_rot
    for foot in ("l", "r"):
        ankle, rot = ankles[foot]
        rh, rk, ra = leg_ik.solve_leg(foot, pelvis, pelvis_rot, ankle, rot)
        mats[:, J[f"{foot}_hip"]], mats[:, J[f"{foot}_knee"]], mats[:, J[f"{foot}_ankle"]] = rh, rk, ra
    torso = np.deg2rad(_eased(sc.keys.get("torso", []), t, np.zeros(9)).reshape(n_frames, 3, 3))
    lean = np.deg2rad(3.0 + 30.0 * np.clip(bounce, 0.0, None))
    counter = np.stack((-pitch * 0.6 + lean, -np.deg2rad(hips[:, 1]) * 0.8, -roll * 0.8), -1)
    for seg, joint in enumerate(("spine1", "spine2", "spine3")):
        angles = torso[:, seg] + counter / 3
        mats[:, J[joint]] = leg_ik.euler_xyz(angles)
    head = np.deg2rad(_eased(sc.keys.get("head", []), t, np.zeros(3)))
    mats[:, J["neck"]] = leg_ik.euler_xyz(head / 2 - np.stack((lean, 0 * lean, 0 * lean), -1) / 2)
    mats[:, J["head"]] = leg_ik.euler_xyz(head / 2)
    rest = np.array(mv.ARM_POSES["relaxed"])
    for side, sgn in (("l", 1.0), ("r", -1.0)):
        pose = np.deg2rad(_eased(sc.keys.get(f"arm_{side}", []), t, rest))
        shoulder = leg_ik.rot_y(-pose[:, 0]) @ leg_ik.rot_z(pose[:, 1]) @ leg_ik.rot_x(pose[:, 2])
        elbow = leg_ik.rot_y(-pose[:, 3])
        collar = leg_ik.rot_z(0.15 * np.clip(pose[:, 1], 0.0, None))
        wrist = leg_ik.rot_y(-0.2 * pose[:, 3])
        if sgn < 0:
            shoulder, elbow, collar, wrist = (leg_ik.mirrored(r) for r in (shoulder, elbow, collar, wrist))
        mats[:, J[f"{side}_shoulder"]], mats[:, J[f"{side}_elbow"]] = shoulder, elbow
        mats[:, J[f"{side}_collar"]], mats[:, J[f"{side}_wrist"]] = collar, wrist
    labels = np.full(n_frames, -1, dtype=np.int16)
    for t0, t1, mid_ in sc.labels:
        labels[(t >= t0) & (t < t1)] = mid_
    return Dancer(mats, pelvis, labels)
