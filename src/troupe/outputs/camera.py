"""Cameras for rendering group dances: a pinhole camera, fixed and orbiting presets, framing.

World: metres, y up, floor y = 0 (see :mod:`troupe.constants`). Image: pixels,
origin at the top-left corner, x right, y down.

Cameras frame all dancers over all frames:
  * ``"auto"`` (the default): ``"front"``'s direction, pitched down as little as keeps the fewest
    dancers hidden behind others (:func:`auto_pitch`: one dancer or a line, 18 degrees; a crowd
    in rows, about 32).
  * ``"front"``: fixed, on the +z side looking along -z (SMPL's rest pose faces +z,
    so dancers are seen from the front), raised and pitched 18 degrees down.
  * ``"high"``: the same from higher up, pitched 40 degrees down (a crowd's back rows in view).
  * ``"top"``: fixed, looks straight down (-y); image up is -z, so the front (+z) of
    the group is at the bottom of the image.
  * ``"orbit"``: starts at the front view and circles the group (counter-clockwise
    seen from above) once over the clip, but never faster than
    :data:`ORBIT_MAX_DEG_PER_S`, so clips shorter than 24 s turn less than once. It
    frames the vertical cylinder around the group, so the framing is the same from
    every side.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from troupe.errors import TroupeError

log = logging.getLogger(__name__)


def _pitched(degrees: float) -> tuple[tuple[float, float, float], tuple[float, float, float]]:
    """(viewing direction, up hint) of a camera on the +z side looking along -z, pitched ``degrees`` down."""
    p = math.radians(degrees)
    return (0.0, -math.sin(p), -math.cos(p)), (0.0, 1.0, 0.0)


#: Fixed camera presets: name -> (viewing direction, world up hint), world 3-vectors.
CAMERAS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": _pitched(18.0),
    "high": _pitched(40.0),
    "top": ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
}
#: Every camera name :func:`render_video` accepts.
CAMERA_NAMES: tuple[str, ...] = ("auto", *CAMERAS, "orbit")
#: ``--camera``'s help (render, generate, demo).
CAMERA_HELP = ("auto (default): from the front, pitched down as little as keeps the fewest dancers hidden behind "
               "others (18 degrees for a few, about 32 for a crowd); front (18 degrees down), high (40), top "
               "(straight down), or orbit (circles the group over the clip)")
#: The pitches (degrees down) ``"auto"`` chooses from, lowest first.
AUTO_PITCHES = (18.0, 25.0, 32.0, 40.0, 50.0, 60.0)
#: ``"auto"`` takes the lowest pitch whose hidden share is at most this much above the least of them.
AUTO_HIDDEN_SLACK = 0.02
#: Frames ``"auto"`` looks at (evenly spread over the clip).
_AUTO_FRAMES = 24
#: Fastest turn of the orbit camera, degrees per second (one circle per 24 s).
ORBIT_MAX_DEG_PER_S = 15.0
_ORBIT_SIDES = 48  # samples of the circle the orbit camera frames

_NOMINAL_FOV = math.radians(40.0)  # vertical field of view that sets the camera distance
_FILL = 0.92  # fraction of the image the framed group fills in its limiting direction
NEAR = 0.05  #: metres, the near clipping plane
_BODY_PAD = 0.45  # metres around the joints' bounds: limb radius, head disc, shadow


@dataclass(frozen=True)
class Camera:
    """A pinhole camera.

    ``rotation`` (3, 3): rows are the camera's right, down and forward axes as world
    unit vectors; ``eye`` (3,): position, metres; ``focal``: focal length, pixels;
    ``center``: principal point (cx, cy), pixels; ``size``: image (width, height), pixels.
    """

    rotation: np.ndarray
    eye: np.ndarray
    focal: float
    center: tuple[float, float]
    size: tuple[int, int]

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points (..., 3) metres -> camera coordinates (..., 3) metres: x right,
        y down, z depth along the viewing direction."""
        return (np.asarray(points, dtype=np.float64) - self.eye) @ self.rotation.T

    def to_pixels(self, cam: np.ndarray) -> np.ndarray:
        """Camera coordinates (..., 3) -> pixels (..., 2). Depth is clamped to the near plane."""
        depth = np.maximum(cam[..., 2:3], NEAR)
        return self.focal * cam[..., :2] / depth + np.asarray(self.center)


def project_points(points: np.ndarray, camera: Camera) -> np.ndarray:
    """Project world points (..., 3) metres to pixels (..., 2) (origin top-left, y down).

    Points behind the near plane are not meaningful (their depth is clamped)."""
    return camera.to_pixels(camera.to_camera(points))


def _look_rotation(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Viewing direction (3,) and up hint (3,) -> rotation (3, 3) with rows right, down, forward."""
    f = forward / np.linalg.norm(forward)
    right = np.cross(f, up)
    right /= np.linalg.norm(right)
    return np.stack((right, np.cross(f, right), f))


def _frame_points(points: np.ndarray, target: np.ndarray, rot: np.ndarray, width: int, height: int) -> Camera:
    """The camera with rotation ``rot`` that frames ``points`` (K, 3) around ``target`` (3,).

    The points are viewed at the distance where they fit a 40 degree vertical field
    of view; focal length and principal point are then set so their projection is
    centred and fills ``_FILL`` of the image."""
    q = (points - target) @ rot.T
    tan_v = math.tan(_NOMINAL_FOV / 2)
    tan_h = tan_v * width / height
    dist = max(
        float(np.max(np.abs(q[:, 0]) / tan_h - q[:, 2])),
        float(np.max(np.abs(q[:, 1]) / tan_v - q[:, 2])),
        float(10 * NEAR - q[:, 2].min()),
    )
    eye = target - dist * rot[2]
    cam = (points - eye) @ rot.T
    uv = cam[:, :2] / cam[:, 2:3]
    lo_uv, hi_uv = uv.min(0), uv.max(0)
    span = np.maximum(hi_uv - lo_uv, 1e-9)
    focal = _FILL * min(width / span[0], height / span[1])
    mid = (lo_uv + hi_uv) / 2
    return Camera(rot, eye, float(focal), (width / 2 - focal * mid[0], height / 2 - focal * mid[1]), (width, height))


def padded_bounds(joints: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Padded bounds (lo, hi) (3,) of all joints (..., 3), extended down to the floor."""
    pts = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(0) - _BODY_PAD, pts.max(0) + _BODY_PAD
    lo[1] = min(pts[:, 1].min(), 0.0)
    return lo, hi


def yaw_matrix(yaw: float) -> np.ndarray:
    """Rotation (3, 3) about the world's vertical (y) axis by ``yaw`` radians."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _fixed(joints: np.ndarray, preset: tuple, width: int, height: int) -> Camera:
    """The camera looking along ``preset`` = (direction, up hint) that frames the padded bounds of ``joints``."""
    lo, hi = padded_bounds(joints)
    rot = _look_rotation(np.array(preset[0]), np.array(preset[1]))
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    return _frame_points(corners, (lo + hi) / 2, rot, width, height)


def auto_pitch(joints: np.ndarray, width: int = 960, height: int = 540) -> float:
    """The pitch (degrees down) of the ``"auto"`` camera for ``joints`` (N, T, 24, 3) metres: of
    :data:`AUTO_PITCHES`, the lowest whose :func:`hidden_share` (on :data:`_AUTO_FRAMES` frames) is within
    :data:`AUTO_HIDDEN_SLACK` of the least. Low keeps the dancers upright and large; higher shows the
    dancers behind others (a crowd in staggered rows: none hidden from 32 degrees)."""
    joints = np.asarray(joints, dtype=np.float64)
    if joints.shape[0] < 2:
        return AUTO_PITCHES[0]
    sample = joints[:, np.unique(np.linspace(0, joints.shape[1] - 1, _AUTO_FRAMES).round().astype(int))]
    hidden = [hidden_share(sample, _fixed(joints, _pitched(p), width, height)) for p in AUTO_PITCHES]
    least = min(hidden)
    pitch, share = next((p, h) for p, h in zip(AUTO_PITCHES, hidden) if h <= least + AUTO_HIDDEN_SLACK)
    log.info("camera auto: %g degrees down (%.0f %% of dancer-frames hidden; at 18 degrees %.0f %%)", pitch,
             100 * share, 100 * hidden[0])
    return pitch


def fit_camera(joints: np.ndarray, camera: str = "front", width: int = 960, height: int = 540,
               yaw: float = 0.0) -> Camera:
    """The camera of preset ``camera`` that frames all of ``joints`` (..., 3) metres.

    Fixed presets (and ``"auto"``, which picks a pitch: :func:`auto_pitch`) frame the joints' padded
    bounds over all frames. ``"orbit"`` frames
    the vertical cylinder around them from the front view turned by ``yaw`` radians
    about the group's vertical axis (counter-clockwise seen from above); ``yaw`` is
    ignored by the fixed presets.
    """
    if camera not in CAMERA_NAMES:
        raise TroupeError(f"unknown camera {camera!r}; choose one of: {', '.join(CAMERA_NAMES)}")
    if camera == "auto":
        return _fixed(joints, _pitched(auto_pitch(joints, width, height)), width, height)
    if camera in CAMERAS:
        return _fixed(joints, CAMERAS[camera], width, height)
    lo, hi = padded_bounds(joints)
    pts = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    target = (lo + hi) / 2
    radius = float(np.linalg.norm(pts[:, [0, 2]] - target[[0, 2]], axis=1).max()) + _BODY_PAD
    angles = np.linspace(0, 2 * np.pi, _ORBIT_SIDES, endpoint=False)
    ring = np.stack((radius * np.cos(angles), np.zeros_like(angles), radius * np.sin(angles)), -1)
    cylinder = np.concatenate([ring + [target[0], y, target[2]] for y in (lo[1], hi[1])])
    base = _frame_points(cylinder, target, _look_rotation(np.array(CAMERAS["front"][0]), np.array([0, 1.0, 0])),
                         width, height)
    turn = yaw_matrix(yaw)
    return Camera(base.rotation @ turn.T, target + turn @ (base.eye - target), base.focal, base.center, base.size)


def camera_path(joints: np.ndarray, camera: str, width: int, height: int, fps: int) -> list[Camera]:
    """One camera per frame of ``joints`` (N, T, 24, 3) metres (the same object for a fixed preset)."""
    num_frames = joints.shape[1]
    if camera != "orbit":
        return [fit_camera(joints, camera, width, height)] * num_frames  # auto too: chosen once, then fixed
    duration = num_frames / fps
    rate = min(2 * math.pi / duration, math.radians(ORBIT_MAX_DEG_PER_S))  # radians per second
    base = fit_camera(joints, "orbit", width, height)
    target = (np.add(*padded_bounds(joints))) / 2
    out = []
    for t in range(num_frames):
        turn = yaw_matrix(rate * t / fps)
        out.append(Camera(base.rotation @ turn.T, target + turn @ (base.eye - target), base.focal, base.center,
                          base.size))
    return out


def draw_order(frame: np.ndarray, camera: Camera) -> np.ndarray:
    """Painter's order of the dancers in one frame (N, 24, 3) metres: (N,) dancer
    indices, farthest pelvis first."""
    from troupe.skeleton import JOINT_INDEX  # here: `troupe --help` reads CAMERA_NAMES without torch

    depth = camera.to_camera(frame[:, JOINT_INDEX["pelvis"]])[:, 2]
    return np.argsort(-depth, kind="stable")


def hidden_share(joints: np.ndarray, cameras: Camera | list[Camera], cover: float = 0.5,
                 every: int = 1) -> float:
    """Share of dancer-frames in which a dancer is hidden: a nearer dancer's projected bounding box
    covers at least ``cover`` of its own.

    Args:
        joints: (N, T, 24, 3) metres.
        cameras: one camera, or one per frame (:func:`camera_path`).
        cover: the fraction of a dancer's box (its joints' pixel bounds) that one nearer dancer's box
            must cover to hide it.
        every: look at every ``every``-th frame only.
    Returns:
        hidden dancer-frames over all dancer-frames looked at (0..1); 0 for one dancer.
    """
    joints = np.asarray(joints, dtype=np.float64)
    n, t = joints.shape[:2]
    if n < 2:
        return 0.0
    frames = range(0, t, max(1, int(every)))
    hidden = 0
    for f in frames:
        cam = cameras if isinstance(cameras, Camera) else cameras[f]
        pts = cam.to_camera(joints[:, f])  # (N, 24, 3)
        uv = cam.to_pixels(pts)
        lo, hi = uv.min(1), uv.max(1)  # (N, 2) each
        depth = pts[:, :, 2].mean(1)  # (N,)
        area = np.prod(np.maximum(hi - lo, 1e-6), 1)
        inter = np.prod(np.clip(np.minimum(hi[:, None], hi[None]) - np.maximum(lo[:, None], lo[None]), 0, None), -1)
        nearer = depth[None, :] < depth[:, None]  # [i, j]: j is nearer the camera than i
        hidden += int(((inter >= cover * area[:, None]) & nearer).any(1).sum())
    return hidden / (n * len(frames))


def figure_heights(joints: np.ndarray, camera: Camera, every: int = 1) -> np.ndarray:
    """Pixel heights (K,) of the dancers' projected joint bounds, over every ``every``-th frame of
    ``joints`` (N, T, 24, 3) metres seen by ``camera``: how large the figures are drawn."""
    joints = np.asarray(joints, dtype=np.float64)[:, ::max(1, int(every))]
    uv = project_points(joints, camera)  # (N, T', 24, 2)
    return (uv[..., 1].max(-1) - uv[..., 1].min(-1)).ravel()
