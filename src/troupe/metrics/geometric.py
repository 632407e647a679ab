"""AIST++ "manual" geometric features: 32 boolean Mueller-style relations per frame, averaged.

Dimension legend: ``...`` any batch shape, ``t`` frames, ``j`` joints (24), ``r`` relations (32).

The relations, their order and thresholds are those of the AIST++ API's
``features/manual.py`` (``extract_manual_features``), which FID_g / Div_g tables use. Each is
evaluated on frames 1..t-1 (velocities use the previous frame) and the feature is the fraction of
those frames on which it holds. Thresholds are multiples of three fixed lengths that AIST++
measures on its SMPL template (:data:`HUMERUS`, :data:`SHOULDER_WIDTH`, :data:`HIP_WIDTH`), not on
the dancer.

Relation kinds (``a``, ``b``, ... are joint positions of the current frame, primes the previous frame):

* ``move(j1, j2, j3, thr)``: ``((j3 - j1) - (j3' - j1')) . unit(j2 - j1) / dt > thr``. AIST++'s
  ``f_move`` takes a fourth joint and never uses it; we implement what it computes.
* ``nmove(j1, j2, j3, p, thr)``: ``((p - j1) - (p' - j1')) . unit((j3 - j1) x (j2 - j1)) / dt > thr``.
* ``plane(a, b, c, p, thr)``: ``(p - a) . unit((c - a) x (b - a)) > thr``.
* ``nplane(n1, n2, a, p, thr)``: ``(p - a) . unit(n2 - n1) > thr``.
* ``angle(j1, j2, k1, k2, lo, hi)``: ``lo < angle(j2 - j1, k2 - k1) < hi`` in degrees.
* ``fast(j, thr)``: ``|j - j'| / dt > thr``.

Pseudo-joints: ``zero`` (origin), ``y_unit`` (0, 1, 0), ``minus_y_unit`` (0, -1, 0) and ``y_min``
(0, lowest joint height of the frame, 0). Degenerate geometry (a zero-length direction) makes a
relation false, as the NaN comparisons of the original do.

Frame time ``dt``: ``1 / fps`` by default. AIST++ hard-codes ``time_per_frame = 1 / 120`` (the
rate of the CMU data fairmotion's features were written for) whatever the data's rate;
``published_bug=True`` reproduces that, so velocity thresholds match published FID_g tables.
"""

from __future__ import annotations

import numpy as np

from troupe import skeleton

#: AIST++'s template lengths (metres), between its SMPL template joints (l_shoulder-l_elbow,
#: l_shoulder-r_shoulder, l_hip-r_hip). These are AIST++'s numbers, kept so thresholds match.
HUMERUS = float(np.linalg.norm(np.subtract([1.99113488e-01, 2.36807942e-01, -1.80702247e-02],
                                           [4.54445392e-01, 2.21158922e-01, -4.10167128e-02])))
SHOULDER_WIDTH = float(np.linalg.norm(np.subtract([1.99113488e-01, 2.36807942e-01, -1.80702247e-02],
                                                  [-1.91692337e-01, 2.36928746e-01, -1.23055102e-02])))
HIP_WIDTH = float(np.linalg.norm(np.subtract([5.64076714e-02, -3.23069185e-01, 1.09197125e-02],
                                             [-6.24834076e-02, -3.31302464e-01, 1.50412619e-02])))
#: AIST++'s fixed frame time for velocity thresholds (used with ``published_bug=True``).
PUBLISHED_FRAME_TIME = 1.0 / 120.0

_HL, _SW, _HW = HUMERUS, SHOULDER_WIDTH, HIP_WIDTH

#: The 32 relations in AIST++'s order: (kind, joints..., threshold or (lo, hi) in degrees).
RELATIONS: tuple[tuple, ...] = (
    ("nmove", "neck", "r_hip", "l_hip", "r_wrist", 1.8 * _HL),
    ("nmove", "neck", "l_hip", "r_hip", "l_wrist", 1.8 * _HL),
    ("nplane", "spine3", "neck", "neck", "r_wrist", 0.2 * _HL),
    ("nplane", "spine3", "neck", "neck", "l_wrist", 0.2 * _HL),
    ("move", "spine1", "spine3", "spine3", 1.8 * _HL),
    ("move", "spine1", "spine3", "spine3", 1.8 * _HL),
    ("angle", "r_elbow", "r_shoulder", "r_elbow", "r_wrist", (0.0, 110.0)),
    ("angle", "l_elbow", "l_shoulder", "l_elbow", "l_wrist", (0.0, 110.0)),
    ("nplane", "l_shoulder", "r_shoulder", "l_wrist", "r_wrist", 2.5 * _SW),
    ("move", "l_wrist", "r_wrist", "r_wrist", 1.4 * _HL),
    ("move", "r_wrist", "pelvis", "l_wrist", 1.4 * _HL),
    ("move", "l_wrist", "pelvis", "r_wrist", 1.4 * _HL),
    ("fast", "r_wrist", 2.5 * _HL),
    ("fast", "l_wrist", 2.5 * _HL),
    ("plane", "pelvis", "l_hip", "l_foot", "r_ankle", 0.38 * _HL),
    ("plane", "pelvis", "r_hip", "r_foot", "l_ankle", 0.38 * _HL),
    ("nplane", "zero", "y_unit", "y_min", "r_ankle", 1.2 * _HL),
    ("nplane", "zero", "y_unit", "y_min", "l_ankle", 1.2 * _HL),
    ("nplane", "l_hip", "r_hip", "l_ankle", "r_ankle", 2.1 * _HW),
    ("angle", "r_knee", "r_hip", "r_knee", "r_ankle", (0.0, 110.0)),
    ("angle", "l_knee", "l_hip", "l_knee", "l_ankle", (0.0, 110.0)),
    ("fast", "r_ankle", 2.5 * _HL),
    ("fast", "l_ankle", 2.5 * _HL),
    ("angle", "neck", "pelvis", "r_shoulder", "r_elbow", (25.0, 180.0)),
    ("angle", "neck", "pelvis", "l_shoulder", "l_elbow", (25.0, 180.0)),
    ("angle", "neck", "pelvis", "r_hip", "r_knee", (50.0, 180.0)),
    ("angle", "neck", "pelvis", "l_hip", "l_knee", (50.0, 180.0)),
    ("plane", "r_ankle", "neck", "l_ankle", "pelvis", 0.5 * _HL),
    ("angle", "neck", "pelvis", "zero", "y_unit", (70.0, 110.0)),
    ("nplane", "zero", "minus_y_unit", "y_min", "r_wrist", -1.2 * _HL),
    ("nplane", "zero", "minus_y_unit", "y_min", "l_wrist", -1.2 * _HL),
    ("fast", "pelvis", 2.3 * _HL),
)
NUM_RELATIONS = len(RELATIONS)

_PSEUDO = ("zero", "y_unit", "minus_y_unit", "y_min")
_INDEX = {**skeleton.JOINT_INDEX, **{name: skeleton.NUM_JOINTS + i for i, name in enumerate(_PSEUDO)}}


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.einsum("...c,...c->...", a, b)


def _along(v: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Component of ``v`` along ``direction`` (NaN where the direction has zero length)."""
    norm = np.linalg.norm(direction, axis=-1)
    with np.errstate(divide="ignore", invalid="ignore"):
        return _dot(v, direction) / norm


def geometric_relations(joints: np.ndarray, fps: int, published_bug: bool = False) -> np.ndarray:
    """The 32 AIST++ relations on every frame after the first.

    Args:
        joints: world joint positions (..., t, 24, 3), metres, y up, t >= 2.
        fps: frames per second (sets the frame time of the velocity relations).
        published_bug: use AIST++'s fixed 1/120 s frame time instead of 1/fps.

    Returns:
        bool (..., t - 1, 32): relation r holds on frame i + 1. The input is not modified.
    """
    p = np.asarray(joints, dtype=np.float64)
    if p.ndim < 3 or p.shape[-2:] != (skeleton.NUM_JOINTS, 3) or p.shape[-3] < 2:
        raise ValueError(f"joints must be (..., t >= 2, 24, 3), got {p.shape}")
    dt = PUBLISHED_FRAME_TIME if published_bug else 1.0 / float(fps)
    cur, prev = p[..., 1:, :, :], p[..., :-1, :, :]  # (..., t-1, j, 3)
    pseudo = np.zeros(cur.shape[:-2] + (len(_PSEUDO), 3))
    pseudo[..., 1, 1] = 1.0
    pseudo[..., 2, 1] = -1.0
    pseudo[..., 3, 1] = cur[..., :, 1].min(axis=-1)
    cur = np.concatenate((cur, pseudo), axis=-2)  # (..., t-1, j + 4, 3)

    def c(name):
        return cur[..., _INDEX[name], :]

    def pv(name):
        return prev[..., _INDEX[name], :]

    out = np.zeros(cur.shape[:-2] + (NUM_RELATIONS,), dtype=bool)
    with np.errstate(invalid="ignore"):
        for r, (kind, *args) in enumerate(RELATIONS):
            if kind == "move":
                j1, j2, j3, thr = args
                vel = (c(j3) - c(j1)) - (pv(j3) - pv(j1))
                out[..., r] = _along(vel, c(j2) - c(j1)) / dt > thr
            elif kind == "nmove":
                j1, j2, j3, q, thr = args
                vel = (c(q) - c(j1)) - (pv(q) - pv(j1))
                out[..., r] = _along(vel, np.cross(c(j3) - c(j1), c(j2) - c(j1))) / dt > thr
            elif kind == "plane":
                a, b, cc, q, thr = args
                out[..., r] = _along(c(q) - c(a), np.cross(c(cc) - c(a), c(b) - c(a))) > thr
            elif kind == "nplane":
                n1, n2, a, q, thr = args
                out[..., r] = _along(c(q) - c(a), c(n2) - c(n1)) > thr
            elif kind == "angle":
                j1, j2, k1, k2, (lo, hi) = args
                u, v = c(j2) - c(j1), c(k2) - c(k1)
                with np.errstate(divide="ignore"):
                    cos = _dot(u, v) / (np.linalg.norm(u, axis=-1) * np.linalg.norm(v, axis=-1))
                angle = np.degrees(np.arccos(np.clip(cos, -1.0, 1.0)))
                out[..., r] = (angle > lo) & (angle < hi)
            else:  # fast
                j, thr = args
                out[..., r] = np.linalg.norm(c(j) - pv(j), axis=-1) / dt > thr
    return out


def geometric_features(joints: np.ndarray, fps: int, published_bug: bool = False) -> np.ndarray:
    """AIST++ manual features of each dancer (the input of FID_g and Div_g).

    Args:
        joints: world joint positions (..., t, 24, 3), metres, y up, t >= 2.
        fps: frames per second.
        published_bug: use AIST++'s fixed 1/120 s frame time (module docstring).

    Returns:
        float64 (..., 32): for each relation, the fraction of frames 1..t-1 on which it holds.
    """
    return geometric_relations(joints, fps, published_bug).mean(axis=-2)
