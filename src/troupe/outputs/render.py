"""Render group dance joints to an H.264 mp4, optionally with the music muxed in.

One Agg figure is built once; per frame only the artists' data change, and the raw
RGBA buffer is piped into ffmpeg (imageio-ffmpeg's bundled binary). A pinhole camera
of our own projects the 3D scene. The per-frame cost does not grow with artists:
all dancers' limbs and heads are ONE artist, a batch of affine copies of a unit
segment drawn by one ``draw_path_collection`` call (per dancer, farthest dancer
first: its outlines, then its coloured limbs, each back to front; a head is a
round-capped segment of near-zero length), and all shadows another (copies of the
unit circle). With 100 dancers a frame takes about 35 ms instead of about 195 ms
with artists per dancer (see ``benchmarks/render.py``).

Depth cues: limb width follows perspective, farther dancers fade towards the sky
colour, soft shadows on the floor under each pelvis, a floor grid.

World: metres, y up, floor y = 0 (see :mod:`troupe.constants`). Image: pixels,
origin at the top-left corner, x right, y down.

Cameras (fixed front and top views, an orbit; framing every dancer over every frame):
:mod:`troupe.outputs.camera`.
"""

from __future__ import annotations

import math
import os
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

import imageio_ffmpeg
import matplotlib
import numpy as np
from matplotlib import patheffects
from matplotlib.artist import Artist
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.collections import PolyCollection
from matplotlib.figure import Figure
from matplotlib.path import Path as MplPath
from matplotlib.transforms import IdentityTransform
from tqdm import tqdm

from troupe.errors import TroupeError
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs.formats import VIDEO_SUFFIXES, check_video_size
from troupe.outputs.camera import CAMERA_NAMES, NEAR, Camera, camera_path, draw_order, padded_bounds
from troupe.outputs.palette import dancer_rgb, limb_shades
from troupe.skeleton import BONES, JOINT_INDEX, JOINT_NAMES, NUM_JOINTS

#: What ``render_video`` writes, by suffix: H.264 in mp4 (the bundled ffmpeg has VP9/Opus for .webm, but
#: the encoder and the music's codec here are H.264/AAC's; .gif could hold no music).

HEAD_RADIUS = 0.11  # metres, drawn around the head joint pushed 60% further along the neck-head bone
_SHADOW_RADII = (0.18, 0.26, 0.34, 0.42)  # metres; stacked translucent discs give a soft edge
_SHADOW_ALPHA = 0.08
_MIN_LIMB_PX = 2.0  # thinnest limb drawn, pixels
_FOG = 0.45  # how far the farthest dancer fades towards the sky colour (0 none, 1 all)
_DPI = 100  # figure dpi; 1 point = _DPI / 72 pixels
_PT_PER_PX = 72.0 / _DPI

_SKY, _FLOOR, _GRID, _OUTLINE, _TEXT = "#f3f0e9", "#dedad1", "#bdb8ad", "#26262b", "#33333a"
_NUMBER_PT = 11  # size of a dancer's number (--numbers) at a 540-pixel-high video, points

# Limb radius (metres) by the child joint's name with side prefix and digits removed.
_RADIUS_BY_PART = {
    "hip": 0.07, "spine": 0.085, "knee": 0.065, "ankle": 0.05, "foot": 0.04, "neck": 0.05,
    "collar": 0.06, "head": 0.05, "shoulder": 0.055, "elbow": 0.045, "wrist": 0.04, "hand": 0.035,
}
_BONE_INDEX = np.array(BONES)  # (B, 2) parent, child
BONE_RADII = np.array(
    [_RADIUS_BY_PART[JOINT_NAMES[c].removeprefix("l_").removeprefix("r_").rstrip("123")] for _, c in BONES]
)  # (B,) metres
BONE_SIDES = np.array([{"l_": 1, "r_": -1}.get(JOINT_NAMES[c][:2], 0) for _, c in BONES])  # (B,) +1 left


def _clip_segments(cam: np.ndarray) -> np.ndarray:
    """Clip segments (M, 2, 3) in camera coordinates to their parts in front of the
    near plane -> (M', 2, 3), M' <= M."""
    cam = cam[(cam[:, :, 2] >= NEAR).any(1)]
    a, b = cam[:, 0], cam[:, 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        cut = a + (b - a) * ((NEAR - a[:, 2]) / (b[:, 2] - a[:, 2]))[:, None]
    a_out = np.where((a[:, 2] < NEAR)[:, None], cut, a)
    b_out = np.where((b[:, 2] < NEAR)[:, None], cut, b)
    return np.stack((a_out, b_out), axis=1)


def _clip_near(cam: np.ndarray) -> np.ndarray:
    """Clip a closed polygon (K, 3) in camera coordinates to the part in front of the
    near plane (Sutherland-Hodgman) -> (K', 3), possibly empty."""
    out = []
    for a, b in zip(cam, np.roll(cam, -1, axis=0)):
        a_in, b_in = a[2] >= NEAR, b[2] >= NEAR
        if a_in:
            out.append(a)
        if a_in != b_in:
            out.append(a + (b - a) * (NEAR - a[2]) / (b[2] - a[2]))
    return np.array(out).reshape(-1, 3)


# ----------------------------------------------------------------------------- scene
def _dancer_colors(n: int) -> np.ndarray:
    """Per-bone RGBA colours (n, B, 4): each dancer's colour (:mod:`troupe.outputs.palette`), its
    left limbs lighter and right limbs darker."""
    shades = limb_shades(dancer_rgb(n))  # (n, 3, 3): right, centre, left
    rgb = shades[:, BONE_SIDES + 1]  # (n, B, 3)
    return np.concatenate((rgb, np.ones((n, len(BONES), 1))), axis=-1)


class _PathBatch(Artist):
    """Many copies of one path, each under its own affine map, in one renderer call.

    ``LineCollection.set_segments`` builds a Python ``Path`` object per segment, which
    dominated the frame time with 100 dancers; here a frame is a few arrays handed to
    the renderer's public ``draw_path_collection`` (C++ in Agg). Items are drawn in
    order. Coordinates are image pixels (origin top-left, y down)."""

    def __init__(self, path: MplPath, height: int, zorder: float, capstyle: str = "round"):
        super().__init__()
        self.set_zorder(zorder)
        self.path, self.height, self.capstyle = path, height, capstyle
        self.affines = np.zeros((0, 3, 3))
        self.face = self.edge = np.zeros((0, 4))
        self.widths = np.zeros(0)

    def set_items(self, affines: np.ndarray, face: np.ndarray, edge: np.ndarray, widths_px: np.ndarray) -> None:
        """``affines`` (M, 2, 3) image-pixel maps of the path; ``face``, ``edge`` RGBA
        (M, 4) or (0, 4) for none; ``widths_px`` (M,) stroke widths in pixels."""
        m = len(affines)
        full = np.zeros((m, 3, 3))
        full[:, :2] = affines
        full[:, 1] *= -1  # image y down -> display y up
        full[:, 1, 2] += self.height
        full[:, 2, 2] = 1.0
        self.affines, self.face, self.edge = full, face, edge
        self.widths = np.asarray(widths_px, dtype=np.float64) * _PT_PER_PX
        self.stale = True

    def draw(self, renderer) -> None:
        if not len(self.affines):
            return
        gc = renderer.new_gc()
        gc.set_capstyle(self.capstyle)
        gc.set_joinstyle("round")
        identity = IdentityTransform()
        # one offset per item: Agg draws max(paths, offsets) items, cycling the transforms
        offsets = np.zeros((len(self.affines), 2))
        widths = self.widths if len(self.edge) else [0.0]
        renderer.draw_path_collection(gc, identity, [self.path], self.affines, offsets, identity, self.face,
                                      self.edge, widths, [(0, None)], [True], [None], "screen")
        gc.restore()


_UNIT_SEGMENT = MplPath(np.array([[0.0, 0.0], [1.0, 0.0]]))
_UNIT_CIRCLE = MplPath.unit_circle()


def _segment_affines(segs: np.ndarray) -> np.ndarray:
    """Segments (M, 2, 2) pixels -> affine maps (M, 2, 3) of the unit segment [(0, 0), (1, 0)] onto them."""
    start, delta = segs[:, 0], segs[:, 1] - segs[:, 0]
    out = np.empty((len(segs), 2, 3))
    out[:, :, 0] = delta
    out[:, :, 1] = delta[:, ::-1] * [-1.0, 1.0]  # the perpendicular; irrelevant for a segment but keeps it invertible
    out[:, :, 2] = start
    return out


class _Scene:
    """The one Agg figure: floor, grid, shadows, all bodies as one batch, title."""

    def __init__(self, camera: Camera, joints: np.ndarray, title: str | None, numbers: bool = False):
        """``camera`` is the first frame's; ``joints`` (N, T, 24, 3) metres sets the
        floor's extent, the dancer count and the depth range of the fog; ``numbers`` writes
        each dancer's index above its head."""
        width, height = camera.size
        colors = _dancer_colors(joints.shape[0])
        # items drawn per dancer: its B bones, then the head (in the dancer's centre colour)
        centre = int(np.flatnonzero(BONE_SIDES == 0)[0])
        self.fill_rgb = np.concatenate((colors[:, :, :3], colors[:, centre : centre + 1, :3]), axis=1)  # (N, I, 3)
        self.sky_rgb = np.array(matplotlib.colors.to_rgb(_SKY))
        self.outline_rgb = np.array(matplotlib.colors.to_rgb(_OUTLINE))
        self.outline_px = max(1.0, 1.5 * height / 540)
        lo, hi = padded_bounds(joints)
        self.corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
        self.fig = Figure(figsize=(width / _DPI, height / _DPI), dpi=_DPI, facecolor=_SKY)
        self.canvas = FigureCanvasAgg(self.fig)
        ax = self.fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, width)
        ax.set_ylim(height, 0)
        ax.set_axis_off()
        self.floor = PolyCollection([], facecolors=_FLOOR, edgecolors="none", zorder=0)
        self.grid = _PathBatch(_UNIT_SEGMENT, height, zorder=1, capstyle="butt")
        self.grid_px = max(1.0, height / 540)
        self.shadows = _PathBatch(_UNIT_CIRCLE, height, zorder=2)
        self.bodies = _PathBatch(_UNIT_SEGMENT, height, zorder=10)
        ax.add_collection(self.floor)
        ax.add_artist(self.grid)
        ax.add_artist(self.shadows)
        ax.add_artist(self.bodies)
        self._floor_world(joints)
        self._floor_camera: Camera | None = None
        if title:
            self.fig.text(0.015, 0.975, title, ha="left", va="top", color=_TEXT, fontsize=14 * height / 540)
        halo = [patheffects.withStroke(linewidth=3.0 * height / 540, foreground=_SKY)]
        self.numbers = [ax.text(0, 0, str(i), ha="center", va="bottom", color=_TEXT, fontweight="bold", zorder=20,
                                fontsize=_NUMBER_PT * height / 540, path_effects=halo, visible=False)
                        for i in range(joints.shape[0] if numbers else 0)]

    def _floor_world(self, joints: np.ndarray) -> None:
        """A floor square well beyond the dancers' reach, with a grid every 0.5 m
        (groups under 3 m across) or 1 m, in world coordinates."""
        xz = joints[..., [0, 2]].reshape(-1, 2)
        lo, hi = xz.min(0), xz.max(0)
        extent = float((hi - lo).max())
        spacing = 0.5 if extent < 3.0 else 1.0
        half = math.ceil((extent + 3.0) / spacing) * spacing
        cx, cz = np.round((lo + hi) / 2 / spacing) * spacing
        ticks = np.arange(-half, half + spacing / 2, spacing)
        segs = [((cx + t, 0, cz - half), (cx + t, 0, cz + half)) for t in ticks]
        segs += [((cx - half, 0, cz + t), (cx + half, 0, cz + t)) for t in ticks]
        self.grid_world = np.array(segs, dtype=np.float64)  # (M, 2, 3)
        self.quad_world = np.array([(cx - half, 0, cz - half), (cx + half, 0, cz - half),
                                    (cx + half, 0, cz + half), (cx - half, 0, cz + half)])

    def _set_floor(self, cam: Camera) -> None:
        """Project the floor and grid for ``cam``, clipped at the near plane."""
        floor = [cam.to_pixels(p) for p in [_clip_near(cam.to_camera(self.quad_world))] if len(p)]
        grid = cam.to_pixels(_clip_segments(cam.to_camera(self.grid_world)))  # (M', 2, 2)
        self.floor.set_verts(floor)
        rgba = np.tile(matplotlib.colors.to_rgba(_GRID), (len(grid), 1))
        self.grid.set_items(_segment_affines(grid), np.zeros((0, 4)), rgba, np.full(len(grid), self.grid_px))
        self._floor_camera = cam

    def _set_shadows(self, pelvis: np.ndarray, cam: Camera) -> None:
        """Soft shadows under the pelvises (N, 3) metres: per dancer, stacked translucent
        floor discs, each drawn as the ellipse of the projection's local linear map."""
        centre = pelvis * np.array([1.0, 0.0, 1.0])  # (N, 3) on the floor
        radii = np.array(_SHADOW_RADII)[None, :, None]  # (1, R, 1)
        ex, ez = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.0, 1.0])
        c_cam = cam.to_camera(centre)
        reach = cam.to_camera(np.stack((centre + ex * _SHADOW_RADII[-1], centre - ex * _SHADOW_RADII[-1],
                                        centre + ez * _SHADOW_RADII[-1], centre - ez * _SHADOW_RADII[-1]), 1))
        visible = (reach[..., 2] > NEAR).all(-1)  # (N,) the whole largest disc is in front of the camera
        c_cam, reach = c_cam[visible], reach[visible]
        uv = cam.to_pixels(reach)  # (n, 4, 2)
        a = (uv[:, 0] - uv[:, 1]) / (2 * _SHADOW_RADII[-1])  # (n, 2) pixels per metre along x
        b = (uv[:, 2] - uv[:, 3]) / (2 * _SHADOW_RADII[-1])  # along z
        affines = np.empty((len(uv), len(_SHADOW_RADII), 2, 3))
        affines[..., 0] = a[:, None] * radii
        affines[..., 1] = b[:, None] * radii
        affines[..., 2] = cam.to_pixels(c_cam)[:, None]
        face = np.tile([0.0, 0.0, 0.0, _SHADOW_ALPHA], (affines.shape[0] * affines.shape[1], 1))
        self.shadows.set_items(affines.reshape(-1, 2, 3), face, np.zeros((0, 4)), np.zeros(0))

    def render(self, frame: np.ndarray, cam: Camera) -> memoryview:
        """Draw one frame (N, 24, 3) metres seen by ``cam`` -> the figure's RGBA buffer
        (height, width, 4) uint8."""
        if cam is not self._floor_camera:
            self._set_floor(cam)
        pts = cam.to_camera(frame)  # (N, 24, 3)
        uv = cam.to_pixels(pts)  # (N, 24, 2)
        neck, head = frame[:, JOINT_INDEX["neck"]], frame[:, JOINT_INDEX["head"]]
        head_cam = cam.to_camera(head + 0.6 * (head - neck))  # (N, 3), the skull's centre
        head_uv = cam.to_pixels(head_cam)  # (N, 2)
        head_seg = head_uv[:, None, :] + np.array([[-0.01, 0.0], [0.01, 0.0]])  # (N, 2, 2): a dot
        segs = np.concatenate((uv[:, _BONE_INDEX], head_seg[:, None]), axis=1)  # (N, I, 2, 2), I = B + 1
        depth = np.maximum(np.concatenate((pts[:, _BONE_INDEX, 2].mean(-1), head_cam[:, 2:]), axis=1), NEAR)
        radii = np.append(BONE_RADII, HEAD_RADIUS)  # (I,)
        width = np.maximum(2 * radii * cam.focal / depth, _MIN_LIMB_PX)  # (N, I) pixels

        items = np.argsort(-depth, axis=1, kind="stable")  # (N, I) back to front within a dancer
        dancers = draw_order(frame, cam)  # (N,) farthest first
        segs = np.take_along_axis(segs, items[..., None, None], axis=1)[dancers]
        width = np.take_along_axis(width, items, axis=1)[dancers]
        fill = np.take_along_axis(self.fill_rgb, items[..., None], axis=1)[dancers]  # (N, I, 3)

        corner_depth = cam.to_camera(self.corners)[:, 2]
        near, far = max(corner_depth.min(), NEAR), corner_depth.max()
        pelvis_depth = pts[dancers, JOINT_INDEX["pelvis"], 2]
        fog = _FOG * np.clip((pelvis_depth - near) / max(far - near, 1e-6), 0, 1)[:, None, None]  # (N, 1, 1)
        fill = fill + (self.sky_rgb - fill) * fog
        outline = np.broadcast_to(self.outline_rgb + (self.sky_rgb - self.outline_rgb) * fog, fill.shape)
        # per dancer: outlines then fills -> (N, 2, I, ...) flattened in drawing order
        all_segs = np.stack((segs, segs), axis=1).reshape(-1, 2, 2)
        all_width = np.stack((width + 2 * self.outline_px, width), axis=1).reshape(-1)
        all_rgb = np.stack((outline, fill), axis=1).reshape(-1, 3)
        rgba = np.concatenate((all_rgb, np.ones((len(all_rgb), 1))), axis=1)
        self.bodies.set_items(_segment_affines(all_segs), np.zeros((0, 4)), rgba, all_width)
        self._set_shadows(frame[:, JOINT_INDEX["pelvis"]], cam)
        if self.numbers:  # just above each skull, whichever way the camera looks
            above = cam.to_camera(head + 0.6 * (head - neck) + [0.0, HEAD_RADIUS + 0.05, 0.0])
            for label, (u, v), z in zip(self.numbers, cam.to_pixels(above), above[:, 2]):
                label.set_position((u, v))
                label.set_visible(bool(z > NEAR))
        self.canvas.draw()
        return self.canvas.buffer_rgba()


# ----------------------------------------------------------------------------- ffmpeg
def last_line(text: str) -> str:
    """The last non-empty line of ``text`` (ffmpeg's final complaint), or a fallback."""
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[-1] if lines else "no message"


def _probe(path: Path) -> str:
    """ffmpeg's stream description of ``path`` (its stderr from ``ffmpeg -i path``)."""
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)]
    return subprocess.run(cmd, capture_output=True, text=True, errors="replace").stderr


def _encode(scene: _Scene, joints: np.ndarray, cameras: list[Camera], path: Path, fps: int,
            progress: bool, on_progress: Callable[[float], None] | None = None) -> None:
    """Render every frame of ``joints`` (N, T, 24, 3) seen by ``cameras`` (T) and encode
    H.264 yuv420p to ``path``."""
    writer = imageio_ffmpeg.write_frames(
        str(path), cameras[0].size, pix_fmt_in="rgba", pix_fmt_out="yuv420p", fps=fps,
        codec="libx264", quality=None, macro_block_size=2, ffmpeg_log_level="error",
        output_params=["-preset", "veryfast", "-crf", "20", "-movflags", "+faststart"],
    )
    try:
        writer.send(None)
        for t in tqdm(range(joints.shape[1]), desc="render", unit="frame", disable=not progress):
            writer.send(scene.render(joints[:, t].astype(np.float64), cameras[t]))
            if on_progress is not None and (t % 15 == 14 or t == joints.shape[1] - 1):
                on_progress((t + 1) / joints.shape[1])
    except OSError as err:
        raise TroupeError(f"ffmpeg failed while encoding {path.name}: {str(err).splitlines()[0]}") from None
    finally:
        writer.close()
    if "Video: h264" not in _probe(path):
        raise TroupeError(f"ffmpeg did not write a readable H.264 video to {path.name}")


def _mux_music(video: Path, music: Path, out: Path, duration: float, start: float = 0.0) -> None:
    """Copy ``video``'s stream and ``music`` as AAC into ``out``, the video from time 0 and the music
    from ``start`` seconds, cut to ``duration`` seconds (the video's length)."""
    cmd = [
        imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-i", str(video), "-ss", f"{start:.6f}", "-i", str(music),
        "-map", "0:v:0", "-map", "1:a:0", "-c:v", "copy", "-c:a", "aac", "-b:a", "192k",
        "-t", f"{duration:.6f}", "-movflags", "+faststart", str(out),
    ]
    res = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
    if res.returncode != 0:
        raise TroupeError(f"ffmpeg could not add the music {music}: {last_line(res.stderr)}")


# ----------------------------------------------------------------------------- public
def check_joints(joints: np.ndarray) -> np.ndarray:
    """Validate and return ``joints`` as float32 (N, T, 24, 3), N >= 1, T >= 1, all finite
    (float32 keeps 100 dancers x 3 minutes at 300 MB; frames are drawn in float64)."""
    try:
        arr = np.asarray(joints, dtype=np.float32)
    except (TypeError, ValueError) as err:
        raise TroupeError(f"joints must be a numeric array: {err}") from None
    if arr.ndim != 4 or arr.shape[2:] != (NUM_JOINTS, 3) or arr.shape[0] < 1 or arr.shape[1] < 1:
        raise TroupeError(f"joints must have shape (dancers, frames, {NUM_JOINTS}, 3) with at least one "
                          f"dancer and frame, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise TroupeError("joints contain NaN or infinite values")
    return arr


def check_music(music_path: str | os.PathLike | None) -> Path | None:
    """``music_path`` as a Path after checking ffmpeg can read audio from it (None stays None)."""
    if music_path is None:
        return None
    music = Path(music_path)
    if not music.is_file():
        raise TroupeError(f"music file {music} not found")
    if "Audio:" not in _probe(music):
        raise TroupeError(f"music file {music} has no audio stream ffmpeg can read")
    return music


def render_video(
    joints: np.ndarray,
    out_path: str | os.PathLike,
    fps: int = 30,
    music_path: str | os.PathLike | None = None,
    *,
    width: int = 960,
    height: int = 540,
    camera: str = "auto",
    title: str | None = None,
    progress: bool = True,
    overwrite: bool = True,
    on_progress: Callable[[float], None] | None = None,
    music_start: float = 0.0,
    numbers: bool = False,
) -> Path:
    """Render a group dance to an mp4 (H.264, yuv420p) with all dancers in one scene.

    Args:
        joints: (N, T, 24, 3) world joint positions, metres, y up, floor y = 0.
        out_path: the .mp4 to write, atomically: on any failure nothing is left there.
        fps: frames per second of ``joints`` and the video.
        music_path: audio to mux in as AAC, starting at frame 0 and cut to the video's
            length (T / fps seconds); None for a silent video.
        music_start: where in the music frame 0 is, seconds (the music plays from there).
        width, height: even image size, pixels, 16 to :data:`troupe.constants.MAX_VIDEO_SIDE` each.
        camera: one of :data:`CAMERA_NAMES` (see the module docstring).
        title: text drawn in the top-left corner.
        numbers: write each dancer's index (0, 1, ...: the order of ``joints``) above its head.
        progress: show a tqdm bar over frames.
        overwrite: replace an existing ``out_path``.
        on_progress: called with the fraction of frames drawn (0..1) every 15 frames.

    Returns:
        ``out_path`` as a Path. Raises TroupeError for bad input or an ffmpeg failure.
    """
    check_output_path(out_path, overwrite, suffixes=VIDEO_SUFFIXES)
    check_video_size(width, height)
    joints = check_joints(joints)
    if not isinstance(fps, int) or fps < 1:
        raise TroupeError(f"fps must be a positive integer, got {fps!r}")
    if camera not in CAMERA_NAMES:
        raise TroupeError(f"unknown camera {camera!r}; choose one of: {', '.join(CAMERA_NAMES)}")
    music = check_music(music_path)
    cameras = camera_path(joints, camera, width, height, fps)
    scene = _Scene(cameras[0], joints, title, numbers)
    with atomic_path(out_path, overwrite) as tmp:
        if music is None:
            _encode(scene, joints, cameras, tmp, fps, progress, on_progress)
        else:
            with tempfile.TemporaryDirectory(prefix="troupe-render-") as tmp_dir:
                video = Path(tmp_dir) / "video.mp4"
                _encode(scene, joints, cameras, video, fps, progress, on_progress)
                _mux_music(video, music, tmp, joints.shape[1] / fps, music_start)
    return Path(out_path)
