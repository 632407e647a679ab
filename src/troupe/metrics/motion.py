"""Motion statistics a choreographer looks at: feet on the floor, steps, turns, knees, travel.

On world joint positions (n, t, 24, 3) in metres (y up, SMPL order), the root's rotation and
the pelvis path, at ``fps``. The definitions (those the project's issues measure with):

* a foot joint (ankles and toes, :data:`troupe.skeleton.FOOT_JOINTS`) is **planted** on a frame
  when it is within 3 cm of its dancer's floor (the 2nd percentile of the dancer's lowest foot
  joint) and moves less than 5 mm vertically from the previous frame;
* **skate**: the horizontal speed of planted foot joints, cm per frame;
* a **step**: an ankle rising more than 4 cm above its floor (the 2nd percentile of the lower
  ankle) after at least 3 frames within 2 cm of it;
* **yaw**: the heading of the root rotation's z axis, unwrapped; its range per dancer; the share of
  frames **turning** (the heading changing faster than 10 degrees/s) and the share **facing back**
  (more than 135 degrees from +z, the front the formations face), which tell held turns from a wobble;
* **knee flexion**: 180 degrees less the hip-knee-ankle angle (0 is a straight leg);
* **airborne**: the lowest foot joint more than 5 cm above its 2nd percentile; **float**: more
  than 5 cm above the world floor (y = 0); **below**: more than 2 cm under it; the **longest
  flight** is the longest airborne stretch (s), which tells a jump from hovering;
* **local speed**: the mean speed of the joints relative to the pelvis (m/s);
* a dancer's **speed** is that of its 1-s smoothed root over 1 s; the **centroid drift** is
  the largest distance of the 1-s smoothed group centroid from its first value, and a dancer's
  distance **from its place** that of its own 1-s smoothed root.

Every function is pure. Per-dancer figures come from :func:`dancer_stats`; :func:`clip_stats`
summarises a group (medians over dancers, as a clip); :func:`summary` medians over clips.
"""

from __future__ import annotations

import numpy as np

from troupe import skeleton

FEET = list(skeleton.FOOT_JOINTS)
ANKLES = [skeleton.JOINT_INDEX["l_ankle"], skeleton.JOINT_INDEX["r_ankle"]]
KNEES = ((skeleton.JOINT_INDEX["l_hip"], skeleton.JOINT_INDEX["l_knee"], skeleton.JOINT_INDEX["l_ankle"]),
         (skeleton.JOINT_INDEX["r_hip"], skeleton.JOINT_INDEX["r_knee"], skeleton.JOINT_INDEX["r_ankle"]))
#: A frame is turning when the heading changes faster than this (degrees/s) ...
TURNING_DEG_S = 10.0
#: ... and faces back when it is more than this many degrees from +z.
FACING_BACK_DEG = 135.0


def planted(joints: np.ndarray) -> np.ndarray:
    """(n, t-1, 4) bool: foot joint k planted on frame f + 1 (see the module docstring)."""
    feet = joints[:, :, FEET]
    floor = np.percentile(feet[..., 1].min(-1), 2, axis=1)[:, None, None]
    low = feet[:, 1:, :, 1] - floor < 0.03
    still = np.abs(np.diff(feet[..., 1], axis=1)) < 0.005
    return low & still


def step_frames(height: np.ndarray) -> list[int]:
    """Frames at which one ankle, height above its floor (t,) m, steps: it rises past 4 cm after at
    least 3 frames under 2 cm."""
    frames, down, run = [], False, 0
    for f, h in enumerate(height):
        if h < 0.02:
            run += 1
            down = down or run >= 3
        elif h > 0.04 and down:
            frames.append(f)
            down, run = False, 0
        else:
            run = 0
    return frames


def count_steps(height: np.ndarray) -> int:
    """How many steps one ankle's height above its floor (t,) m takes (:func:`step_frames`)."""
    return len(step_frames(height))


def knee_flexion(joints: np.ndarray) -> np.ndarray:
    """Knee flexion (n, 2t) degrees, both knees' frames side by side; 0 is a straight leg."""
    out = []
    for hip, knee, ankle in KNEES:
        a = joints[:, :, hip] - joints[:, :, knee]
        b = joints[:, :, ankle] - joints[:, :, knee]
        cos = (a * b).sum(-1) / (np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1) + 1e-9)
        out.append(180.0 - np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return np.concatenate(out, axis=1)


def heading(root_rot: np.ndarray) -> np.ndarray:
    """Unwrapped heading (n, t) radians of root rotation matrices (n, t, 3, 3): the z axis's yaw."""
    z = root_rot[..., :, 2]
    return np.unwrap(np.arctan2(z[..., 0], z[..., 2]), axis=1)


def root_rotations(smpl_poses: np.ndarray) -> np.ndarray:
    """Root rotation matrices (n, t, 3, 3) float64 of SMPL axis-angle poses (n, t, 72)."""
    import torch

    rot = torch.as_tensor(np.asarray(smpl_poses[..., :3], dtype=np.float32))
    return skeleton.axis_angle_to_matrix(rot).numpy().astype(np.float64)


def _smoothed_root(root: np.ndarray, fps: float) -> np.ndarray:
    """(n, t - k + 1, 2) the floor position of the root averaged over 1 s (k frames)."""
    k = max(int(round(fps)), 1)
    cum = np.cumsum(np.concatenate((np.zeros_like(root[:, :1, [0, 2]]), root[:, :, [0, 2]]), axis=1), axis=1)
    return (cum[:, k:] - cum[:, :-k]) / k


def dancer_stats(joints: np.ndarray, root_rot: np.ndarray, root_trans: np.ndarray, fps: float) -> dict[str, np.ndarray]:
    """Per-dancer figures (each (n,)) of a group: joints (n, t, 24, 3), root rotations (n, t, 3, 3),
    root translations (n, t, 3), all metres, at ``fps``."""
    joints = np.asarray(joints, dtype=np.float64)
    n, t = joints.shape[:2]
    seconds = t / fps
    local = joints - joints[:, :, :1]
    local_speed = (np.linalg.norm(np.diff(local, axis=1), axis=-1) * fps).mean((1, 2))
    feet = joints[:, :, FEET]
    down = planted(joints)
    horiz = np.linalg.norm(np.diff(feet[..., [0, 2]], axis=1), axis=-1) * 100.0
    skate = np.array([horiz[i][down[i]].mean() if down[i].any() else np.nan for i in range(n)])
    lowest = feet[..., 1].min(-1)
    ankles = joints[:, :, ANKLES, 1]
    ankles = ankles - np.percentile(ankles.min(-1), 2, axis=1)[:, None, None]
    steps = np.array([sum(count_steps(ankles[i, :, s]) for s in range(2)) for i in range(n)], dtype=np.float64)
    yaw = heading(np.asarray(root_rot, dtype=np.float64))
    turn_rate = np.degrees(np.abs(np.gradient(yaw, axis=1))) * fps if t > 1 else np.zeros((n, t))
    off_front = np.degrees(np.abs(np.angle(np.exp(1j * yaw))))
    smooth = _smoothed_root(np.asarray(root_trans, dtype=np.float64), fps)
    k = max(int(round(fps)), 1)
    speed = (np.linalg.norm(smooth[:, k:] - smooth[:, :-k], axis=-1).max(1) if smooth.shape[1] > k
             else np.zeros(n))
    return {
        "local_speed": local_speed,
        "skate_cm": skate,
        "contact_frac": down.mean((1, 2)),
        "float_frac": (lowest > 0.05).mean(1),
        "below_frac": (lowest < -0.02).mean(1),
        "lowest_foot_m": feet[..., 1].min((1, 2)),
        "steps_per_min": steps / seconds * 60.0,
        "yaw_range_deg": np.degrees(yaw.max(1) - yaw.min(1)),
        "turning_frac": (turn_rate > TURNING_DEG_S).mean(1),
        "facing_back_frac": (off_front > FACING_BACK_DEG).mean(1),
        "knee95_deg": np.percentile(knee_flexion(joints), 95, axis=1),
        "max_1s_speed": speed,
        "from_place_m": (np.linalg.norm(smooth - smooth[:, :1], axis=-1).max(1) if smooth.shape[1] else np.zeros(n)),
        "airborne_frac": (lowest - np.percentile(lowest, 2, axis=1)[:, None] > 0.05).mean(1),
        # a jump is in the air for well under a second (the data's longest flights: 0.3-0.5 s); hovering is not
        "longest_flight_s": longest_run(lowest - np.percentile(lowest, 2, axis=1)[:, None] > 0.05) / fps,
    }


def longest_run(flags: np.ndarray) -> np.ndarray:
    """Length (n,) in frames of the longest run of True in each row of ``flags`` (n, t)."""
    out = np.zeros(len(flags), np.int64)
    for i, row in enumerate(np.asarray(flags, bool)):
        edges = np.flatnonzero(np.diff(np.concatenate(([0], row.astype(np.int8), [0]))))
        out[i] = (edges[1::2] - edges[::2]).max() if len(edges) else 0
    return out


def centroid_drift(root_trans: np.ndarray, fps: float) -> float:
    """Largest distance (m) of the group's 1-s smoothed centroid from its first value; root (n, t, 3)."""
    centre = _smoothed_root(np.asarray(root_trans, dtype=np.float64), fps).mean(0)
    return float(np.linalg.norm(centre - centre[0], axis=-1).max()) if len(centre) else 0.0


def clip_stats(joints: np.ndarray, root_rot: np.ndarray, root_trans: np.ndarray, fps: float) -> dict[str, float]:
    """A group's figures as one clip: each per-dancer figure's median over dancers (means for the
    frame shares and skate, as frames pool), the fastest dancer's 1-s speed and the centroid drift."""
    per = dancer_stats(joints, root_rot, root_trans, fps)
    pooled = {"skate_cm", "contact_frac", "float_frac", "below_frac", "airborne_frac", "local_speed", "turning_frac",
              "facing_back_frac"}
    out = {k: float(np.nanmean(v) if k in pooled else np.median(v)) for k, v in per.items()
           if k not in ("max_1s_speed", "lowest_foot_m")}
    out["lowest_foot_m"] = float(per["lowest_foot_m"].min())
    out["max_1s_speed"] = float(per["max_1s_speed"].max())
    out["longest_flight_s"] = float(per["longest_flight_s"].max())
    out["from_place_m"] = float(per["from_place_m"].max())
    out["centroid_drift_m"] = centroid_drift(root_trans, fps)
    out["dancers"], out["seconds"] = int(joints.shape[0]), float(joints.shape[1] / fps)
    return out


def summary(clips: list[dict[str, float]]) -> dict[str, float]:
    """Medians over clips of :func:`clip_stats`; the worst clip for speed, drift and the lowest foot."""
    keys = [k for k in clips[0] if k not in ("dancers", "seconds")]
    out = {k: float(np.median([c[k] for c in clips])) for k in keys}
    out["max_1s_speed"] = max(c["max_1s_speed"] for c in clips)
    out["longest_flight_s"] = max(c["longest_flight_s"] for c in clips)
    out["from_place_m"] = max(c["from_place_m"] for c in clips)
    out["centroid_drift_m"] = max(c["centroid_drift_m"] for c in clips)
    out["lowest_foot_m"] = min(c["lowest_foot_m"] for c in clips)
    out["clips"] = len(clips)
    return out
