"""Synthetic group choreography locked to a synthetic track's beats.

The stand-in for real group-dance data has the structure PDVAE must learn:

* every style has its own vocabulary of periodic moves (arms, torso, legs, head,
  steps) whose cycles last half a beat, one beat or two beats, so the motion's
  phase is locked to the music's;
* move size follows the music's section energy; a new section picks new moves;
* the dancers of a group share the choreography with individual variation
  (size, small timing offsets, mirroring, canon);
* root paths follow formations (line, circle, grid, wedge) that change at
  section boundaries along collision-free paths;
* feet stay on the floor (the pelvis height is solved from the lowest foot joint)
  except in jumps.

Joint rotation axes follow SMPL's rest pose (T-pose facing +z, y up, the left
side on +x): hip flexion is a negative x rotation, knee flexion positive x,
raising the left arm a positive z rotation of the left shoulder.
Dimension legend: ``n`` dancers, ``t`` frames, ``j`` joints (24).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.optimize import linear_sum_assignment

from troupe import skeleton
from troupe.constants import FPS

J = skeleton.JOINT_INDEX
FORMATIONS: tuple[str, ...] = ("line", "circle", "grid", "wedge")

#: Minimum distance between two dancers' formation slots (m). With straight-line
#: transitions under an optimal (sum of squared distances) assignment, dancers stay
#: at least slot_distance / (2 sqrt 2) apart (Turpin et al., CAPT), i.e. > 0.5 m.
SLOT_DISTANCE = 1.5
STEP_SIZE = 0.12  # lateral step amplitude (m); keeps dancers > 1.2 m apart


@dataclass(frozen=True)
class Component:
    """One periodic joint motion: ``amp * cos(2 pi (phase / cycle - offset))`` about ``axis``.

    The cosine puts the motion's extremes, where joints slow down (the kinematic beats),
    on beats and half beats, as a dancer hits the beat.

    ``amp`` is in degrees at full energy; ``cycle`` in beats; ``offset`` in cycles.
    ``side`` = +1 / -1 applies the component to the left / right joint of a pair with
    its mirror sign, 0 to one joint as given.
    """

    joint: str
    axis: int
    amp: float
    cycle: float
    offset: float = 0.0
    rectify: bool = False  # |sin|: one push per half cycle (bounces, pumps)


def _pair(side_joint: str, axis: int, amp: float, cycle: float, offset: float = 0.0,
          antiphase: bool = False, rectify: bool = False) -> tuple[Component, ...]:
    """Both sides of a limb: the right copy mirrors the motion (y and z axes flip sign)."""
    sign = -1.0 if axis in (1, 2) else 1.0
    return (
        Component("l_" + side_joint, axis, amp, cycle, offset, rectify),
        Component("r_" + side_joint, axis, sign * amp, cycle, offset + (0.5 if antiphase else 0.0), rectify),
    )


# Move vocabulary by body part. Each entry is one move: a tuple of components.
ARM_MOVES: dict[str, tuple[Component, ...]] = {
    "pump": _pair("shoulder", 2, 35, 1, rectify=True) + _pair("elbow", 1, -50, 1, rectify=True),
    "swing": _pair("shoulder", 0, 40, 2, antiphase=True) + _pair("elbow", 1, -30, 2),
    "wave": _pair("shoulder", 2, 55, 2) + _pair("elbow", 1, -40, 2, offset=0.25),
    "punch": _pair("shoulder", 1, -45, 1, antiphase=True) + _pair("elbow", 1, -70, 1, antiphase=True, offset=0.5),
    "clap": _pair("shoulder", 1, -60, 1, rectify=True) + _pair("elbow", 1, -40, 1, rectify=True),
    "raise": _pair("shoulder", 2, 80, 2, rectify=True),
}
TORSO_MOVES: dict[str, tuple[Component, ...]] = {
    "groove": (Component("spine1", 0, 8, 1, rectify=True), Component("spine2", 0, 6, 1, rectify=True)),
    "twist": (Component("spine1", 1, 12, 2), Component("spine3", 1, 10, 2)),
    "sway": (Component("spine1", 2, 8, 2), Component("spine3", 2, 8, 2), Component("pelvis", 2, 6, 2, 0.5)),
    "roll": (Component("spine2", 0, 8, 2), Component("spine2", 2, 8, 2, 0.25)),
}
LEG_MOVES: dict[str, tuple[Component, ...]] = {
    "bounce": _pair("hip", 0, -18, 1, rectify=True) + _pair("knee", 0, 36, 1, rectify=True)
    + _pair("ankle", 0, -18, 1, rectify=True),
    "halfbounce": _pair("hip", 0, -22, 0.5, rectify=True) + _pair("knee", 0, 44, 0.5, rectify=True)
    + _pair("ankle", 0, -22, 0.5, rectify=True),
    "kick": _pair("hip", 0, -35, 2, antiphase=True, rectify=True) + _pair("knee", 0, 25, 2, antiphase=True),
    "sidestep": _pair("hip", 2, 12, 2, antiphase=True, rectify=True) + _pair("knee", 0, 20, 1, rectify=True),
    "hipsway": _pair("hip", 2, 6, 2) + _pair("knee", 0, 25, 2, antiphase=True, rectify=True),
}
HEAD_MOVES: dict[str, tuple[Component, ...]] = {
    "nod": (Component("neck", 0, 12, 1, rectify=True), Component("head", 0, 8, 1, rectify=True)),
    "turn": (Component("neck", 1, 20, 2),),
    "tilt": (Component("head", 2, 12, 2),),
    "still": (),
}


@dataclass(frozen=True)
class StyleSpec:
    """A style's vocabulary: allowed moves per body part, overall size and base arm height."""

    arms: tuple[str, ...]
    torso: tuple[str, ...]
    legs: tuple[str, ...]
    head: tuple[str, ...]
    size: float
    arm_base: float  # shoulder z-rotation of the resting arm, degrees below horizontal
    step: float  # lateral step size as a fraction of STEP_SIZE
    jumps: bool


STYLE_SPECS: dict[str, StyleSpec] = {
    "house": StyleSpec(("pump", "raise", "swing"), ("groove", "roll"), ("bounce", "halfbounce", "sidestep"),
                       ("nod", "still"), 1.0, 65, 1.0, True),
    "hiphop": StyleSpec(("punch", "swing", "pump"), ("groove", "twist"), ("bounce", "kick"),
                        ("nod", "turn"), 1.15, 60, 0.6, True),
    "latin": StyleSpec(("wave", "raise", "swing"), ("sway", "twist"), ("hipsway", "sidestep"),
                       ("tilt", "turn"), 0.9, 50, 1.0, False),
    "ballad": StyleSpec(("wave", "raise"), ("sway", "roll"), ("hipsway", "sidestep"),
                        ("tilt", "still"), 0.75, 70, 0.5, False),
    "rock": StyleSpec(("punch", "clap", "pump"), ("groove",), ("bounce", "kick"),
                      ("nod",), 1.1, 70, 0.4, True),
}


def style_spec(style: str) -> StyleSpec:
    """The vocabulary of ``style``; styles unknown here fall back to house's."""
    return STYLE_SPECS.get(style, STYLE_SPECS["house"])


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


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def formation_paths(section_starts: np.ndarray, n: int, t: np.ndarray, rng: np.random.Generator,
                    transition_s: float = 1.5, change_prob: float = 0.6) -> tuple[np.ndarray, list[str]]:
    """Floor paths (n, t, 2) that hold a formation per section and move between them.

    At each section boundary the group changes formation with probability ``change_prob``.

    Each transition starts at its section boundary, lasts ``transition_s`` and uses the
    assignment of dancers to slots that minimises the summed squared distance, along
    straight synchronous lines, so paths never cross (see SLOT_DISTANCE).
    """
    names = [str(rng.choice(FORMATIONS))]
    for _ in section_starts[1:]:
        change = rng.random() < change_prob
        names.append(str(rng.choice([f for f in FORMATIONS if f != names[-1]])) if change else names[-1])
    current = formation_slots(names[0], n)
    paths = np.repeat(current[:, None, :], len(t), axis=1)
    for start, name in zip(section_starts[1:], names[1:]):
        target = formation_slots(name, n)
        cost = ((current[:, None, :] - target[None, :, :]) ** 2).sum(-1)
        _, cols = linear_sum_assignment(cost)
        target = target[cols]
        w = _smoothstep((t - start) / transition_s)[None, :, None]
        active = t >= start
        paths[:, active] = (current[:, None, :] * (1 - w) + target[:, None, :] * w)[:, active]
        current = target
    return paths, names


def _beat_phase(t: np.ndarray, beat_times: np.ndarray, tempo_bpm: float) -> np.ndarray:
    """Beats elapsed at times t (s): linear through the beat grid, extended at both ends."""
    t0 = beat_times[0] if len(beat_times) else 0.0
    return (t - t0) * tempo_bpm / 60.0


def _moves_pose(moves: tuple[Component, ...], phase: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Summed joint angles (t, 24, 3) radians of ``moves`` at beat phases (t,) scaled by gain (t,)."""
    out = np.zeros((len(phase), skeleton.NUM_JOINTS, 3))
    for c in moves:
        wave = np.cos(2 * np.pi * (phase / c.cycle - c.offset))  # extremes (speed minima) on the beat grid
        if c.rectify:
            wave = np.abs(wave)
        out[:, J[c.joint], c.axis] += np.deg2rad(c.amp) * gain * wave
    return out


def section_weights(t: np.ndarray, starts: np.ndarray, blend_s: float = 0.5) -> np.ndarray:
    """Cross-fade weights (sections, t) summing to 1, ramping over ``blend_s`` at each boundary."""
    ups = [np.ones_like(t)] + [_smoothstep((t - s) / blend_s + 0.5) for s in starts[1:]] + [np.zeros_like(t)]
    return np.stack([ups[k] - ups[k + 1] for k in range(len(starts))])


def _mirror_pose(rot: np.ndarray) -> np.ndarray:
    """Mirror local axis-angle poses (..., 24, 3) across the body's sagittal (x = 0) plane."""
    out = rot[..., list(skeleton.MIRROR), :].copy()
    out[..., 1:] *= -1.0
    return out


@dataclass(frozen=True)
class GroupDance:
    """One synthetic group: ``smpl_poses`` (n, t, 72) axis-angle, ``root_trans`` (n, t, 3) m,
    and the formation names per section."""

    smpl_poses: np.ndarray
    root_trans: np.ndarray
    formations: tuple[str, ...]


def dance_for_track(track, num_dancers: int, seed: int, fps: int = FPS) -> GroupDance:
    """Choreograph ``num_dancers`` to a :class:`troupe.data.music_synth.Track`.

    Deterministic for (track, num_dancers, seed). Returns poses on the SMPL skeleton
    with every dancer facing +z and the lowest foot on the floor outside jumps.
    """
    rng = np.random.default_rng(seed)
    spec = style_spec(track.style)
    n_frames = int(round(len(track.wave) / track.sr * fps))
    t = np.arange(n_frames) / fps
    energy = np.asarray(track.energy_at(t), dtype=np.float64)
    starts = np.array([s.start_s for s in track.sections])

    # one choreography per section, shared by the group
    plan = []
    for k in range(len(starts)):
        plan.append({
            "moves": ARM_MOVES[rng.choice(spec.arms)] + TORSO_MOVES[rng.choice(spec.torso)]
            + LEG_MOVES[rng.choice(spec.legs)] + HEAD_MOVES[rng.choice(spec.head)],
            "canon": bool(rng.random() < 0.25) and num_dancers > 1,
            "mirror_odd": bool(rng.random() < 0.3),
        })
    gain_base = spec.size * (0.35 + 0.65 * energy)

    # per-dancer variation
    amp_scale = rng.uniform(0.85, 1.15, num_dancers)
    time_offset = np.clip(rng.normal(0.0, 1.2, num_dancers), -3, 3) / fps
    yaw = np.deg2rad(rng.normal(0.0, 4.0, num_dancers))
    paths, names = formation_paths(starts, num_dancers, t, rng)

    weights = section_weights(t, starts)
    rot = np.zeros((num_dancers, n_frames, skeleton.NUM_JOINTS, 3))
    rot[:, :, J["l_shoulder"], 2] = -np.deg2rad(spec.arm_base)
    rot[:, :, J["r_shoulder"], 2] = np.deg2rad(spec.arm_base)
    for i in range(num_dancers):
        phase = _beat_phase(t + time_offset[i], track.beat_times, track.tempo_bpm)
        for k, p in enumerate(plan):
            live = weights[k] > 0
            shifted = phase[live] - (i % 4) * 0.5 if p["canon"] else phase[live]
            part = _moves_pose(p["moves"], shifted, (gain_base * amp_scale[i] * weights[k])[live])
            rot[i, live] += _mirror_pose(part) if p["mirror_odd"] and i % 2 == 1 else part
        rot[i, :, 0, 1] += yaw[i]

    # steps: a lateral sway of the root on a two-beat cycle, sized by energy
    phase0 = _beat_phase(t[None, :] + time_offset[:, None], track.beat_times, track.tempo_bpm)
    step = STEP_SIZE * spec.step * np.cos(np.pi * phase0) * (0.4 + 0.6 * energy)[None, :]

    poses = torch.as_tensor(rot, dtype=torch.float32)
    with torch.no_grad():
        joints = skeleton.forward_kinematics(poses, torch.zeros(num_dancers, n_frames, 3))
    lowest = skeleton.lowest_foot_height(joints).numpy()
    height = -lowest + _jumps(spec, phase0, energy, rng)
    root = np.stack((paths[..., 0] + step, height, paths[..., 1]), axis=-1)
    return GroupDance(
        smpl_poses=rot.reshape(num_dancers, n_frames, -1).astype(np.float32),
        root_trans=root.astype(np.float32),
        formations=tuple(names),
    )


def _jumps(spec: StyleSpec, phase: np.ndarray, energy: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Root lift (n, t) m: parabolic hops of ~15 cm on some downbeats of high-energy parts."""
    lift = np.zeros_like(phase)
    if not spec.jumps:
        return lift
    bar = np.floor(phase / 4.0)
    within = phase - 4.0 * bar  # beats into the bar
    chosen = rng.random(int(bar.max()) + 2) < 0.35
    hop = (within < 0.5) & chosen[np.clip(bar.astype(int), 0, len(chosen) - 1)] & (energy[None, :] > 0.75)
    x = within / 0.5
    lift[hop] = 0.15 * 4 * x[hop] * (1 - x[hop])
    return lift
