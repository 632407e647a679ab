"""A self-contained HTML viewer: the group dance in 3D with its music, in any browser, offline.

One file holds everything (``viewer_template.html`` with the data filled in): the
drawing is our own Canvas 2D perspective projection (no library, no network), the
music is embedded as MP3 (base64, 128 kbit/s, cut to the dance's length; MP3 plays
in every browser), and the motion as compact binary:

    joints (n, t, 24, 3) metres -> int16 multiples of ``scale`` (1 mm, coarser only
    for stages over 65 m) around ``origin`` -> differenced over frames -> low and
    high byte planes -> zlib -> base64

which the page inflates with the browser's own ``DecompressionStream``. A 3-minute
dance of 100 dancers makes a file of 45 MB, 8 dancers for 30 s 1.2 MB.

The page plays and pauses (button or space bar), scrubs, orbits (drag) and zooms
(wheel); its clock is the audio element's ``currentTime``, so the picture follows
the music. It exposes ``window.troupe`` (``ready``, ``playing``, ``frame``,
``framesDrawn``, ``dancers``, ``frames``, ``fps``, ``error``) for tests.
"""

from __future__ import annotations

import base64
import json
import math
import os
import subprocess
import tempfile
import zlib
from importlib import resources
from pathlib import Path

import imageio_ffmpeg
import numpy as np

from troupe import skeleton
from troupe.errors import TroupeError
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs import render
from troupe.outputs.formats import PAGE_SUFFIXES
from troupe.outputs.palette import DANCER_COLORS, dancer_rgb, limb_shades

#: What the viewer page may be named (the first is what troupe writes).

_TEMPLATE = "viewer_template.html"
_STEP_M = 0.001  # quantisation step of the stored positions, metres
_AUDIO_BITRATE = "128k"


def encode_motion(joints: np.ndarray) -> dict:
    """Joints (n, t, 24, 3) metres -> {"origin" (3,), "scale", "motion" base64 str} (see the module docstring)."""
    arr = np.asarray(joints, dtype=np.float64)
    lo, hi = arr.reshape(-1, 3).min(0), arr.reshape(-1, 3).max(0)
    origin = (lo + hi) / 2
    scale = max(_STEP_M, float((hi - lo).max()) / 2 / 32000)
    q = np.round((arr - origin) / scale).astype(np.int32).transpose(1, 0, 2, 3)  # (t, n, 24, 3)
    delta = np.diff(q, axis=0, prepend=0).astype(np.int16)  # wraps mod 2^16; the page adds with the same wrap
    planes = delta.reshape(-1).view(np.uint8).reshape(-1, 2).T  # (2, M): low bytes, then high bytes
    packed = zlib.compress(np.ascontiguousarray(planes).tobytes(), 6)
    return {"origin": origin.tolist(), "scale": scale, "motion": base64.b64encode(packed).decode("ascii")}


def decode_motion(payload: dict, num_dancers: int, num_frames: int) -> np.ndarray:
    """The inverse of :func:`encode_motion` (what the page does) -> joints (n, t, 24, 3) metres."""
    planes = np.frombuffer(zlib.decompress(base64.b64decode(payload["motion"])), np.uint8).reshape(2, -1)
    delta = planes.T.copy().view(np.int16).reshape(num_frames, num_dancers, skeleton.NUM_JOINTS, 3)
    q = np.cumsum(delta.astype(np.int64), axis=0).astype(np.int16)  # the same wrap-around sum
    return (q.transpose(1, 0, 2, 3) * payload["scale"] + np.asarray(payload["origin"]))


def _audio_data_url(music: Path, duration: float, start: float = 0.0) -> str:
    """``music`` from ``start`` seconds transcoded to MP3, cut to ``duration`` seconds, as a data: URL."""
    with tempfile.TemporaryDirectory(prefix="troupe-view-") as tmp:
        mp3 = Path(tmp) / "music.mp3"
        cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-ss", f"{start:.6f}", "-i", str(music), "-vn",
               "-t", f"{duration:.6f}",
               "-c:a", "libmp3lame", "-b:a", _AUDIO_BITRATE, str(mp3)]
        res = subprocess.run(cmd, capture_output=True, text=True, errors="replace")
        if res.returncode != 0 or not mp3.is_file():
            raise TroupeError(f"ffmpeg could not transcode the music {music}: {render.last_line(res.stderr)}")
        return "data:audio/mpeg;base64," + base64.b64encode(mp3.read_bytes()).decode("ascii")


def _scene(joints: np.ndarray) -> dict:
    """Where the camera looks and the floor grid, as in :mod:`troupe.outputs.render`."""
    pts = joints.reshape(-1, 3)
    lo, hi = pts.min(0), pts.max(0)
    lo[1] = min(lo[1], 0.0)
    center = (lo + hi) / 2
    sphere = float(np.linalg.norm(pts - center, axis=1).max()) + 0.45
    extent = float((hi - lo)[[0, 2]].max())
    spacing = 0.5 if extent < 3.0 else 1.0
    half = math.ceil((extent + 3.0) / spacing) * spacing
    cx, cz = (np.round(center[[0, 2]] / spacing) * spacing).tolist()
    floor = {"cx": cx, "cz": cz, "half": half, "spacing": spacing}
    return {"center": center.tolist(), "sphere": sphere, "floor": floor}


def _colors() -> list[list[list[int]]]:
    """Per palette entry the RGB (0-255) of right, centre and left limbs (as the renderer shades them)."""
    shades = limb_shades(dancer_rgb(len(DANCER_COLORS)))  # (colours, 3, 3)
    return np.round(255 * shades).astype(int).tolist()


def page_html(joints: np.ndarray, fps: int, audio_url: str | None = None, title: str | None = None) -> str:
    """The viewer page of joints (n, t, 24, 3) metres at ``fps``, with the audio data URL if any."""
    n, t = joints.shape[:2]
    data = {
        "dancers": n, "frames": t, "joints": skeleton.NUM_JOINTS, "fps": fps, "title": title or "",
        "audio": audio_url is not None, "bones": [list(b) for b in skeleton.BONES],
        "radii": render.BONE_RADII.tolist(), "sides": render.BONE_SIDES.tolist(), "headRadius": render.HEAD_RADIUS,
        "head": skeleton.JOINT_INDEX["head"], "neck": skeleton.JOINT_INDEX["neck"], "colors": _colors(),
        **_scene(joints), **encode_motion(joints),
    }
    blob = json.dumps(data, separators=(",", ":")).replace("<", "\\u003c")  # never closes the <script>
    template = resources.files("troupe.outputs").joinpath(_TEMPLATE).read_text(encoding="utf-8")
    return template.replace("__TROUPE_AUDIO__", audio_url or "").replace("__TROUPE_DATA__", blob)


def write_viewer(joints: np.ndarray, out_path: str | os.PathLike, fps: int = 30,
                 music_path: str | os.PathLike | None = None, *, title: str | None = None,
                 overwrite: bool = True, music_start: float = 0.0) -> Path:
    """Write the self-contained HTML viewer of ``joints`` (n, t, 24, 3) metres to ``out_path``.

    ``music_path``: audio to embed (any format ffmpeg reads), from ``music_start`` seconds (the
    time of the first frame in the music) cut to t / fps seconds.
    Written atomically; TroupeError for bad input."""
    joints = render.check_joints(joints)
    if not isinstance(fps, int) or fps < 1:
        raise TroupeError(f"fps must be a positive integer, got {fps!r}")
    music = render.check_music(music_path)
    out = check_output_path(out_path, overwrite, suffixes=PAGE_SUFFIXES)  # fail before the transcoding
    audio_url = None if music is None else _audio_data_url(music, joints.shape[1] / fps, music_start)
    html = page_html(joints, fps, audio_url, title)
    with atomic_path(out, overwrite) as tmp:
        tmp.write_text(html, encoding="utf-8")
    return out
