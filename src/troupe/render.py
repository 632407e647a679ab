"""Render group dance joints to an H.264 mp4, optionally with the music muxed in.

One Agg figure is built once; per frame only the artists' data change, and the raw
RGBA buffer is piped into ffmpeg (imageio-ffmpeg's bundled binary). A pinhole camera
of our own projects the 3D scene. Dancers are drawn in painter's order (farthest
first) as thick round-capped limbs with a head disc, over a floor grid, each with a
soft shadow on the floor under the pelvis.

World: metres, y up, floor y = 0 (see :mod:`troupe.constants`). Image: pixels,
origin at the top-left corner, x right, y down.

Cameras are fixed for the whole clip and frame all dancers over all frames:
  * ``"front"``: stands on the +z side looking along -z (SMPL's rest pose faces +z,
    so dancers are seen from the front), raised and pitched 18 degrees down.
  * ``"top"``: looks straight down (-y); image up is -z, so the front (+z) of the
    group is at the bottom of the image.
"""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import imageio_ffmpeg
import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import LineCollection, PolyCollection
from matplotlib.figure import Figure
from tqdm import tqdm

from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.skeleton import BONES, JOINT_INDEX, JOINT_NAMES, NUM_JOINTS

_PITCH = math.radians(18.0)
#: Camera presets: name -> (viewing direction, world up hint), world 3-vectors.
CAMERAS: dict[str, tuple[tuple[float, float, float], tuple[float, float, float]]] = {
    "front": ((0.0, -math.sin(_PITCH), -math.cos(_PITCH)), (0.0, 1.0, 0.0)),
    "top": ((0.0, -1.0, 0.0), (0.0, 0.0, -1.0)),
}
_NOMINAL_FOV = math.radians(40.0)  # vertical field of view that sets the camera distance
_FILL = 0.92  # fraction of the image the framed group fills in its limiting direction
_NEAR = 0.05  # metres, near clipping plane
_BODY_PAD = 0.45  # metres around the joints' bounds: limb radius, head disc, shadow

_HEAD_RADIUS = 0.11  # metres
_SHADOW_RADII = (0.18, 0.24, 0.30, 0.36, 0.42)  # metres; stacked translucent discs give a soft edge
_SHADOW_ALPHA = 0.07
_SHADOW_SIDES = 32
_MIN_LIMB_PX = 2.0  # thinnest limb drawn, pixels
_DPI = 100  # figure dpi; 1 point = _DPI / 72 pixels
_PT_PER_PX = 72.0 / _DPI

_SKY, _FLOOR, _GRID, _OUTLINE, _TEXT = "#f3f0e9", "#dedad1", "#bdb8ad", "#26262b", "#33333a"
_COLORMAP = "tab10"

# Limb radius (metres) by the child joint's name with side prefix and digits removed.
_RADIUS_BY_PART = {
    "hip": 0.07, "spine": 0.085, "knee": 0.065, "ankle": 0.05, "foot": 0.04, "neck": 0.05,
    "collar": 0.06, "head": 0.05, "shoulder": 0.055, "elbow": 0.045, "wrist": 0.04, "hand": 0.035,
}
_BONE_INDEX = np.array(BONES)  # (B, 2) parent, child
_BONE_RADII = np.array(
    [_RADIUS_BY_PART[JOINT_NAMES[c].removeprefix("l_").removeprefix("r_").rstrip("123")] for _, c in BONES]
)  # (B,) metres
_BONE_SIDE = np.array([{"l_": 1, "r_": -1}.get(JOINT_NAMES[c][:2], 0) for _, c in BONES])  # (B,) +1 left


# ----------------------------------------------------------------------------- camera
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
        depth = np.maximum(cam[..., 2:3], _NEAR)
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


def fit_camera(joints: np.ndarray, camera: str = "front", width: int = 960, height: int = 540) -> Camera:
    """The fixed camera of preset ``camera`` that frames all of ``joints`` (..., 3) metres.

    The joints' bounds over all frames, padded by ``_BODY_PAD`` and extended down to
    the floor, are viewed from the preset direction at the distance where they fit a
    40 degree vertical field of view; focal length and principal point are then set so
    the projected bounds are centred and fill ``_FILL`` of the image.
    """
    if camera not in CAMERAS:
        raise TroupeError(f"unknown camera {camera!r}; choose one of: {', '.join(CAMERAS)}")
    forward, up = CAMERAS[camera]
    rot = _look_rotation(np.array(forward), np.array(up))
    pts = np.asarray(joints, dtype=np.float64).reshape(-1, 3)
    lo, hi = pts.min(0) - _BODY_PAD, pts.max(0) + _BODY_PAD
    lo[1] = min(pts[:, 1].min(), 0.0)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    target = (lo + hi) / 2
    q = (corners - target) @ rot.T
    tan_v = math.tan(_NOMINAL_FOV / 2)
    tan_h = tan_v * width / height
    dist = max(
        float(np.max(np.abs(q[:, 0]) / tan_h - q[:, 2])),
        float(np.max(np.abs(q[:, 1]) / tan_v - q[:, 2])),
        float(10 * _NEAR - q[:, 2].min()),
    )
    eye = target - dist * rot[2]
    cam = (corners - eye) @ rot.T
    uv = cam[:, :2] / cam[:, 2:3]
    lo_uv, hi_uv = uv.min(0), uv.max(0)
    span = np.maximum(hi_uv - lo_uv, 1e-9)
    focal = _FILL * min(width / span[0], height / span[1])
    mid = (lo_uv + hi_uv) / 2
    return Camera(rot, eye, float(focal), (width / 2 - focal * mid[0], height / 2 - focal * mid[1]), (width, height))


def draw_order(frame: np.ndarray, camera: Camera) -> np.ndarray:
    """Painter's order of the dancers in one frame (N, 24, 3) metres: (N,) dancer
    indices, farthest pelvis first."""
    depth = camera.to_camera(frame[:, JOINT_INDEX["pelvis"]])[:, 2]
    return np.argsort(-depth, kind="stable")


def _clip_near(cam: np.ndarray) -> np.ndarray:
    """Clip a closed polygon (K, 3) in camera coordinates to the part in front of the
    near plane (Sutherland-Hodgman) -> (K', 3), possibly empty. A 2-point polygon
    clips as a segment."""
    out = []
    for a, b in zip(cam, np.roll(cam, -1, axis=0)):
        a_in, b_in = a[2] >= _NEAR, b[2] >= _NEAR
        if a_in:
            out.append(a)
        if a_in != b_in:
            out.append(a + (b - a) * (_NEAR - a[2]) / (b[2] - a[2]))
    return np.array(out).reshape(-1, 3)


# ----------------------------------------------------------------------------- scene
def _dancer_colors(n: int) -> np.ndarray:
    """Per-bone RGBA colours (n, B, 4): a qualitative colour per dancer (cycling), its
    left limbs lighter and right limbs darker."""
    palette = np.array(matplotlib.colormaps[_COLORMAP].colors)[:, :3]
    base = palette[np.arange(n) % len(palette)][:, None, :]  # (n, 1, 3)
    side = _BONE_SIDE[None, :, None]
    rgb = np.where(side > 0, base + (1 - base) * 0.3, np.where(side < 0, base * 0.75, base))
    return np.concatenate((rgb, np.ones((n, len(BONES), 1))), axis=-1)


class _Scene:
    """The one Agg figure: static floor, grid and title, plus one slot of artists per
    dancer. Slot k draws the k-th farthest dancer of the current frame."""

    def __init__(self, camera: Camera, joints: np.ndarray, title: str | None):
        """``joints`` (N, T, 24, 3) metres sets the floor's extent and the dancer count."""
        self.camera = camera
        width, height = camera.size
        self.colors = _dancer_colors(joints.shape[0])
        self.outline_px = max(1.0, 1.5 * height / 540)
        self.fig = Figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI, facecolor=_SKY)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.set_axis_off()
        self._add_floor(ax, joints)
        self.shadows = PolyCollection([], facecolors=(0, 0, 0, _SHADOW_ALPHA), edgecolors="none", zorder=2)
        ax.add_collection(self.shadows)
        self.slots = []
        for k in range(joints.shape[0]):
            lines = dict(capstyle="round", joinstyle="round")
            outline = LineCollection([], colors=_OUTLINE, zorder=10 + 3 * k, **lines)
            fill = LineCollection([], zorder=11 + 3 * k, **lines)
            head = ax.scatter([], [], marker="o", edgecolors=_OUTLINE, zorder=12 + 3 * k,
                              linewidths=self.outline_px * _PT_PER_PX)
            ax.add_collection(outline)
            ax.add_collection(fill)
            self.slots.append((outline, fill, head))
        if title:
            self.fig.text(0.015, 0.975, title, ha="left", va="top", color=_TEXT, fontsize=14 * height / 540)
        circle = np.linspace(0, 2 * np.pi, _SHADOW_SIDES, endpoint=False)
        unit = np.stack((np.cos(circle), np.zeros_like(circle), np.sin(circle)), axis=-1)  # (K, 3)
        self.shadow_offsets = np.array(_SHADOW_RADII)[:, None, None] * unit  # (R, K, 3) metres

    def _add_floor(self, ax, joints: np.ndarray) -> None:
        """A floor square well beyond the dancers' reach, with a grid every 0.5 m
        (groups under 3 m across) or 1 m."""
        xz = joints[..., [0, 2]].reshape(-1, 2)
        lo, hi = xz.min(0), xz.max(0)
        extent = float((hi - lo).max())
        spacing = 0.5 if extent < 3.0 else 1.0
        half = math.ceil((extent + 3.0) / spacing) * spacing
        cx, cz = np.round((lo + hi) / 2 / spacing) * spacing
        ticks = np.arange(-half, half + spacing / 2, spacing)
        segs = [((cx + t, 0, cz - half), (cx + t, 0, cz + half)) for t in ticks]
        segs += [((cx - half, 0, cz + t), (cx + half, 0, cz + t)) for t in ticks]
        quad = np.array([(cx - half, 0, cz - half), (cx + half, 0, cz - half),
                         (cx + half, 0, cz + half), (cx - half, 0, cz + half)])
        cam = self.camera
        floor = [cam.to_pixels(p) for p in [_clip_near(cam.to_camera(quad))] if len(p)]
        grid = [cam.to_pixels(p) for p in (_clip_near(cam.to_camera(np.array(s))) for s in segs) if len(p)]
        ax.add_collection(PolyCollection(floor, facecolors=_FLOOR, edgecolors="none", zorder=0))
        ax.add_collection(LineCollection(grid, colors=_GRID, linewidths=max(1.0, cam.size[1] / 540) * _PT_PER_PX,
                                         zorder=1))

    def render(self, frame: np.ndarray) -> memoryview:
        """Draw one frame (N, 24, 3) metres -> the figure's RGBA buffer (height, width, 4) uint8."""
        cam = self.camera
        pts = cam.to_camera(frame)  # (N, 24, 3)
        uv = cam.to_pixels(pts)  # (N, 24, 2)
        segs = uv[:, _BONE_INDEX]  # (N, B, 2, 2)
        bone_depth = np.maximum(pts[:, _BONE_INDEX, 2].mean(-1), _NEAR)  # (N, B)
        limb_px = np.maximum(2 * _BONE_RADII * cam.focal / bone_depth, _MIN_LIMB_PX)  # (N, B)
        neck, head = frame[:, JOINT_INDEX["neck"]], frame[:, JOINT_INDEX["head"]]
        head_cam = cam.to_camera(head + 0.6 * (head - neck))  # (N, 3), the skull's centre
        head_uv = cam.to_pixels(head_cam)
        head_px = 2 * _HEAD_RADIUS * cam.focal / np.maximum(head_cam[:, 2], _NEAR)  # (N,) diameter
        for (outline, fill, head_art), d in zip(self.slots, draw_order(frame, cam)):
            back_to_front = np.argsort(-bone_depth[d])
            widths = limb_px[d, back_to_front]
            outline.set_segments(segs[d, back_to_front])
            outline.set_linewidths((widths + 2 * self.outline_px) * _PT_PER_PX)
            fill.set_segments(segs[d, back_to_front])
            fill.set_linewidths(widths * _PT_PER_PX)
            fill.set_color(self.colors[d, back_to_front])
            head_art.set_offsets(head_uv[d : d + 1])
            head_art.set_sizes([(head_px[d] * _PT_PER_PX) ** 2])
            head_art.set_facecolor(self.colors[d, 0])
        floor_pelvis = frame[:, JOINT_INDEX["pelvis"]] * np.array([1.0, 0.0, 1.0])  # (N, 3)
        discs = floor_pelvis[:, None, None, :] + self.shadow_offsets  # (N, R, K, 3)
        self.shadows.set_verts(project_points(discs, cam).reshape(-1, _SHADOW_SIDES, 2))
        self.canvas.draw()
        return self.canvas.buffer_rgba()


# ----------------------------------------------------------------------------- ffmpeg
def _last_line(text: str) -> str:
    """The last non-empty line of ``text`` (ffmpeg's final complaint), or a fallback."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "no message"


def _probe(path: Path) -> str:
    """ffmpeg's stream description of ``path`` (its stderr from ``ffmpeg -i path``)."""
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)]
    return subprocess.run(cmd, capture_output=True, text=True, errors="replace").stderr


def _encode(scene: _Scene, joints: np.ndarray, path: Path, fps: int, progress: bool) -> None:
    """Render every frame of ``joints`` (N, T, 24, 3) and encode H.264 yuv420p to ``path``."""
    writer = imageio_ffmpeg.write_frames(
        str(path), scene.camera.size, pix_fmt_in="rgba", pix_fmt_out="yuv420p", fps=fps,
        codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-crf", "20", "-movflags", "+faststart"],
    )
    try:
        writer.send(None)
        for t in tqdm(range(joints.shape[1]), desc="render", unit="frame", disable=not progress):
            writer.send(scene.render(joints[:, t]))
    except OSError as err:
        raise TroupeError(f"ffmpeg failed while encoding {path.name}: {str(err).splitlines()[0]}") from None
    finally:
        writer.close()
    if "Video: h264" not in _probe(path):
        raise TroupeError(f"ffmpeg did not write a readable H.264 video to {path.name}")


def _mux_music(video: Path, music: Path, out: Path, duration: float) -> None:
    """Copy ``video``'s stream and ``music`` as AAC into ``out``, both from time 0,
    cut to ``duration`` seconds (the video's length)."""
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(video), "-i", str(music),
        "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "192k",
        "-t", f"{duration:.6f}", "-movflags", "+faststart", str(out),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
    if res.returncode != 0:
        raise TroupeError(f"ffmpeg could not add the music {music}: {_last_line(res.stderr)}")


# ----------------------------------------------------------------------------- public
def _check_joints(joints: np.ndarray) -> np.ndarray:
    """Validate and return ``joints`` as float64 (N, T, 24, 3), N >= 1, T >= 1, all finite."""
    try:
        arr = np.asarray(joints, dtype=np.float64)
    except (TypeError, ValueError) as err:
        raise TroupeError(f"joints must be a numeric array: {err}") from None
    if arr.ndim != 4 or arr.shape[2:] != (NUM_JOINTS, 3) or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise TroupeError(f"joints must have shape (dancers, frames, {NUM_JOINTS}, 3) with at least one "
                          f"dancer and frame, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise TroupeError("joints contain NaN or infinite values")
    return arr


def render_video(
    joints: np.ndarray,
    out_path: str | os.PathLike,
    fps: int = 30,
    music_path: str | os.PathLike | None = None,
    *,
    width: int = 960,
    height: int = 540,
    camera: str = "front",
    title: str | None = None,
    progress: bool = True,
    overwrite: bool = True,
) -> Path:
    """Render a group dance to an mp4 (H.264, yuv420p) with all dancers in one scene.

    Args:
        joints: (N, T, 24, 3) world joint positions, metres, y up, floor y = 0.
        out_path: the .mp4 to write, atomically: on any failure nothing is left there.
        fps: frames per second of ``joints`` and the video.
        music_path: audio to mux in as AAC, starting at frame 0 and cut to the video's
            length (T / fps seconds); None for a silent video.
        width, height: even image size, pixels.
        camera: a preset of :data:`CAMERAS` (see the module docstring).
        title: text drawn in the top-left corner.
        progress: show a tqdm bar over frames.
        overwrite: replace an existing ``out_path``.

    Returns:
        ``out_path`` as a Path. Raises TroupeError for bad input or an ffmpeg failure.
    """
    joints = _check_joints(joints)
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, int) or value < 16 or value % 2:
            raise TroupeError(f"{name} must be an even integer >= 16 (H.264 with yuv420p), got {value!r}")
    if not isinstance(fps, int) or fps < 1:
        raise TroupeError(f"fps must be a positive integer, got {fps!r}")
    music = None if music_path is None else Path(music_path)
    if music is not None:
        if not music.is_file():
            raise TroupeError(f"music file {music} not found")
        if "Audio:" not in _probe(music):
            raise TroupeError(f"music file {music} has no audio stream ffmpeg can read")
    scene = _Scene(fit_camera(joints, camera, width, height), joints, title)
    with atomic_path(out_path, overwrite) as tmp:
        if music is None:
            _encode(scene, joints, tmp, fps, progress)
        else:
            with tempfile.TemporaryDirectory(prefix="troupe-render-") as tmp_dir:
                video = Path(tmp_dir) / "video.mp4"
                _encode(scene, joints, video, fps, progress)
                _mux_music(video, music, tmp, joints.shape[1] / fps)
    return Path(out_path)
