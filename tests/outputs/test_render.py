"""Tests for troupe.outputs.render: camera maths, the rendered mp4 (decoded back), errors."""

from __future__ import annotations

import math
import subprocess

import imageio_ffmpeg
import matplotlib
import numpy as np
import pytest
import soundfile as sf

from troupe import skeleton
from troupe.cli.main import main
from troupe.errors import TroupeError
from troupe.outputs import render
from troupe.outputs.camera import (
    Camera,
    camera_path,
    draw_order,
    fit_camera,
    padded_bounds,
    project_points,
    yaw_matrix,
)
from troupe.outputs.choreography import Choreography
from troupe.outputs.palette import DANCER_COLORS, dancer_rgb
from troupe.outputs.render import render_video

W, H, T, FPS = 160, 96, 20, 30


def group_motion(n: int = 3, frames: int = T) -> np.ndarray:
    """(n, frames, 24, 3) metres: the rest pose standing on the floor at n spots, swaying."""
    rest = skeleton.rest_joints().astype(np.float64)
    rest[:, 1] += skeleton.REST_PELVIS_HEIGHT
    sway = 0.3 * np.sin(np.linspace(0, np.pi, frames))  # (frames,)
    spots = [np.array([1.2 * (i - (n - 1) / 2), 0.0, -0.8 * (i % 2)]) for i in range(n)]
    return np.stack([rest[None] + spot + (sway[:, None, None] * [1.0, 0.0, 0.5]) for spot in spots])


def write_tone(path, seconds: float) -> str:
    sr = 16000
    t = np.arange(int(sr * seconds)) / sr
    sf.write(path, 0.3 * np.sin(2 * np.pi * 440 * t), sr)
    return str(path)


def decode(path) -> tuple[dict, list[np.ndarray]]:
    """The mp4's meta and its frames as (H, W, 3) uint8 arrays."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return meta, [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


def ffmpeg_info(path) -> str:
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-hide_banner", "-i", str(path)]
    return subprocess.run(cmd, capture_output=True, text=True).stderr


def container_seconds(info: str) -> float:
    hms = info.split("Duration: ", 1)[1].split(",", 1)[0]
    h, m, s = hms.split(":")
    return 3600 * int(h) + 60 * int(m) + float(s)


# ----------------------------------------------------------------------------- camera
def test_project_points_pinhole():
    rot = np.array([[1.0, 0, 0], [0, -1.0, 0], [0, 0, -1.0]])  # looking along -z, y up
    cam = Camera(rot, np.array([0.0, 1.0, 5.0]), focal=100.0, center=(50.0, 40.0), size=(100, 80))
    pts = np.array([[0.0, 1.0, 0.0], [1.0, 1.0, 0.0], [0.0, 2.0, 0.0], [1.0, 1.0, -5.0]])
    np.testing.assert_allclose(project_points(pts, cam), [[50, 40], [70, 40], [50, 20], [60, 40]])
    assert project_points(np.zeros((2, 3, 3)), cam).shape == (2, 3, 2)


@pytest.mark.parametrize("camera", ["front", "top"])
def test_fit_camera_frames_every_joint(camera):
    joints = group_motion(5)
    cam = fit_camera(joints, camera, 320, 180)
    uv = project_points(joints, cam)
    assert (cam.to_camera(joints)[..., 2] > 0).all()
    assert (uv[..., 0] > 0).all() and (uv[..., 0] < 320).all()
    assert (uv[..., 1] > 0).all() and (uv[..., 1] < 180).all()
    # a head is above its feet in the image for the front camera; nearer rows lower in the top view
    head, foot = uv[0, 0, skeleton.JOINT_INDEX["head"]], uv[0, 0, skeleton.JOINT_INDEX["l_foot"]]
    if camera == "front":
        assert head[1] < foot[1]
    else:
        front_row, back_row = uv[0, 0, 0], uv[1, 0, 0]  # dancer 1 stands 0.8 m further back (-z)
        assert front_row[1] > back_row[1]


def test_draw_order_is_far_to_near():
    joints = group_motion(2)[:, 0]
    joints[0, :, 2] += 3.0  # dancer 0 steps towards the front camera (+z)
    cam = fit_camera(joints, "front")
    assert draw_order(joints, cam).tolist() == [1, 0]


def test_orbit_camera_circles_the_group_and_frames_it():
    joints = group_motion(5, frames=90)
    cams = camera_path(joints, "orbit", 320, 180, fps=30)  # a 3 s clip: 45 degrees at 15 degrees/s
    assert len(cams) == 90
    target = np.add(*padded_bounds(joints)) / 2  # the centre of the padded bounds
    heading = [math.degrees(math.atan2(*(c.eye - target)[[0, 2]])) for c in cams]  # 0 on the +z (front) side
    assert heading[0] == pytest.approx(0.0, abs=1e-9)  # starts at the front view
    assert np.diff(heading) == pytest.approx(np.full(89, 15.0 / 30), abs=1e-9)
    heights = [c.eye[1] for c in cams]
    assert np.ptp(heights) < 1e-9 and np.ptp([np.linalg.norm((c.eye - target)[[0, 2]]) for c in cams]) < 0.2
    for cam, frame in zip(cams, joints.transpose(1, 0, 2, 3)):
        uv = project_points(frame, cam)
        assert (uv > 0).all() and (uv[..., 0] < 320).all() and (uv[..., 1] < 180).all()
    # a clip over 24 s turns once over its length: half-way, the camera is behind the group
    long = camera_path(group_motion(2, frames=50), "orbit", 320, 180, fps=1)
    np.testing.assert_allclose(long[25].rotation, long[0].rotation @ yaw_matrix(math.pi).T, atol=1e-12)


def test_near_dancer_covers_far_dancer_and_each_has_its_colour():
    frame = group_motion(2, frames=1)[:, 0]
    frame[1] = frame[0] + [0.0, 0.0, -2.0]  # dancer 1 right behind dancer 0
    cam = fit_camera(frame, "front", W * 2, H * 2)
    scene = render._Scene(cam, frame[:, None], None)
    image = np.asarray(scene.render(frame, cam))[..., :3].astype(int)
    chest = np.round(project_points(frame[0, skeleton.JOINT_INDEX["spine3"]], cam)).astype(int)
    colour0 = np.round(255 * dancer_rgb(1)[0]).astype(int)
    assert np.abs(image[chest[1], chest[0]] - colour0).max() < 40  # the near dancer's colour, not the far one's
    frame[1, :, 0] += 3.0  # side by side: both colours on screen
    scene = render._Scene(cam, frame[:, None], None)
    image = np.asarray(scene.render(frame, fit_camera(frame, "front", W * 2, H * 2)))[..., :3].astype(int)
    red, blue = image[..., 0], image[..., 2]
    assert ((blue - red) > 80).sum() > 20 and ((red - blue) > 80).sum() > 20  # tab10's blue and (faded) orange


def test_cli_render_orbit_of_a_dataset_group(tmp_path, small_dataset, capsys):
    out = tmp_path / "orbit.mp4"
    code = main(["render", str(small_dataset), "--split", "train", "--camera", "orbit", "--duration", "0.5",
                 "--width", str(W), "--height", str(H), "--title", "orbit", "--quiet", "--out", str(out)])
    assert code == 0 and "music" in capsys.readouterr().out
    meta, frames = decode(out)
    assert len(frames) == 15 and "Audio: aac" in ffmpeg_info(out)


def test_unknown_camera(tmp_path):
    with pytest.raises(TroupeError, match="unknown camera"):
        render_video(group_motion(), tmp_path / "x.mp4", camera="fisheye", progress=False)
    assert not list(tmp_path.iterdir())


# ----------------------------------------------------------------------------- video
def test_render_with_music(tmp_path):
    music = write_tone(tmp_path / "tone.wav", 1.0)  # longer than the 0.67 s video: cut
    out = render_video(group_motion(), tmp_path / "dance.mp4", FPS, music, width=W, height=H,
                       title="test", progress=True)
    assert out == tmp_path / "dance.mp4" and out.is_file()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["dance.mp4", "tone.wav"]  # no temp left
    meta, frames = decode(out)
    assert meta["size"] == (W, H) and meta["fps"] == FPS
    assert len(frames) == T
    assert all(f.std() > 10 for f in frames)
    saturated = frames[T // 2].max(-1).astype(int) - frames[T // 2].min(-1) > 80  # dancers, not floor/sky
    assert saturated.mean() > 0.01
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 0.5
    info = ffmpeg_info(out)
    assert "Video: h264" in info and "Audio: aac" in info and "yuv420p" in info
    assert container_seconds(info) == pytest.approx(T / FPS, abs=0.05)


def test_short_music_keeps_every_frame_and_top_camera(tmp_path):
    music = write_tone(tmp_path / "short.wav", 0.3)
    out = render_video(group_motion(4), tmp_path / "top.mp4", 24, music, width=W, height=H,
                       camera="top", progress=False)
    meta, frames = decode(out)
    assert len(frames) == T and meta["fps"] == 24
    assert "Audio: aac" in ffmpeg_info(out)


def test_silent_single_frame_single_dancer(tmp_path):
    out = render_video(group_motion(1, 1), tmp_path / "one.mp4", width=W, height=H, progress=False)
    meta, frames = decode(out)
    assert len(frames) == 1 and frames[0].std() > 10
    assert "Audio:" not in ffmpeg_info(out)


def srgb_to_lab(rgb: np.ndarray) -> np.ndarray:
    """sRGB (..., 3) in 0..1 -> CIE L*a*b* (D65), from the standard's formulas."""
    rgb = np.asarray(rgb, np.float64)
    linear = np.where(rgb <= 0.04045, rgb / 12.92, ((rgb + 0.055) / 1.055) ** 2.4)
    to_xyz = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                       [0.0193339, 0.1191920, 0.9503041]])
    xyz = linear @ to_xyz.T / [0.95047, 1.0, 1.08883]
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack((116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])), -1)


def test_srgb_to_lab_matches_published_values():
    np.testing.assert_allclose(srgb_to_lab(np.array([1.0, 1.0, 1.0])), [100, 0, 0], atol=0.01)
    np.testing.assert_allclose(srgb_to_lab(np.array([1.0, 0.0, 0.0])), [53.24, 80.09, 67.20], atol=0.05)
    np.testing.assert_allclose(srgb_to_lab(np.array([0.0, 0.0, 1.0])), [32.30, 79.19, -107.86], atol=0.05)


def test_twenty_dancers_have_clearly_different_colours_everywhere():
    lab = srgb_to_lab(dancer_rgb(20))
    delta_e = np.linalg.norm(lab[:, None] - lab[None], axis=-1)  # CIE76
    np.fill_diagonal(delta_e, np.inf)
    assert delta_e.min() > 15, np.unravel_index(delta_e.argmin(), delta_e.shape)
    assert len(DANCER_COLORS) >= 20
    sky = srgb_to_lab(np.array(matplotlib.colors.to_rgb(render._SKY)))
    assert np.linalg.norm(lab - sky, axis=-1).min() > 15  # no dancer fades into the background
    colors = render._dancer_colors(40)  # the video: each dancer's centre limbs in its colour, cycling after
    centre = int(np.flatnonzero(render.BONE_SIDES == 0)[0])
    assert colors.shape == (40, len(skeleton.BONES), 4)
    np.testing.assert_allclose(colors[:, centre, :3], dancer_rgb(40))
    assert np.allclose(colors[0], colors[len(DANCER_COLORS)])
    # the browser viewer and the glTF meshes use the same colours
    from troupe.outputs.export.gltf import build_gltf
    from troupe.outputs.viewer import _colors

    assert [c[1] for c in _colors()] == np.round(255 * dancer_rgb(len(DANCER_COLORS))).astype(int).tolist()
    n = 20
    poses = np.zeros((n, 2, 72), np.float32)
    trans = np.zeros((n, 2, 3), np.float32) + [0, 0.9, 0]
    doc = build_gltf(Choreography.from_smpl(poses, trans, FPS))
    factors = np.array([m.pbrMetallicRoughness.baseColorFactor[:3] for m in doc.materials])
    back = np.where(factors <= 0.0031308, 12.92 * factors, 1.055 * factors ** (1 / 2.4) - 0.055)  # linear -> sRGB
    np.testing.assert_allclose(back, dancer_rgb(n), atol=1e-6)


def test_numbers_are_written_above_each_head():
    frame = group_motion(4, frames=1)[:, 0]
    cam = fit_camera(frame, "front", W * 3, H * 3)
    plain = np.asarray(render._Scene(cam, frame[:, None], None).render(frame, cam))[..., :3].astype(int)
    numbered = np.asarray(render._Scene(cam, frame[:, None], None, numbers=True).render(frame, cam))[..., :3]
    changed = np.abs(numbered.astype(int) - plain).max(-1) > 60
    top = project_points(frame[:, skeleton.JOINT_INDEX["head"]] + [0, 0.3, 0], cam)  # (4, 2) a little above
    for u, v in np.round(top).astype(int):
        assert changed[v - 12:v + 12, u - 10:u + 10].sum() > 10  # ink right above every head ...
    assert changed.sum() < 0.05 * changed.size  # ... and nowhere much else


def test_cli_render_numbers(tmp_path, capsys):
    dance = tmp_path / "d.npz"
    trans = np.zeros((3, T, 3), np.float32) + [0, skeleton.REST_PELVIS_HEIGHT, 0]
    trans[:, :, 0] += [[-1.2], [0.0], [1.2]]
    Choreography.from_smpl(np.zeros((3, T, 72), np.float32), trans, FPS).save(dance)
    out = tmp_path / "n.mp4"
    code = main(["render", str(dance), "--no-music", "--numbers", "--width", str(W), "--height", str(H),
                 "--quiet", "--out", str(out)])
    assert code == 0, capsys.readouterr().err
    assert len(decode(out)[1]) == T


# ----------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    "joints",
    [
        np.full((2, 3, 24, 3), np.nan),
        np.zeros((2, 3, 23, 3)),
        np.zeros((3, 24, 3)),
        np.zeros((0, 3, 24, 3)),
        np.zeros((2, 0, 24, 3)),
    ],
    ids=["nan", "joints", "ndim", "no-dancers", "no-frames"],
)
def test_bad_joints(tmp_path, joints):
    with pytest.raises(TroupeError, match="joints"):
        render_video(joints, tmp_path / "bad.mp4", progress=False)
    assert not list(tmp_path.iterdir())


def test_infinite_joint(tmp_path):
    joints = group_motion()
    joints[1, 5, 3, 0] = np.inf
    with pytest.raises(TroupeError, match="NaN or infinite"):
        render_video(joints, tmp_path / "bad.mp4", progress=False)
    assert not list(tmp_path.iterdir())


def test_missing_and_unreadable_music(tmp_path):
    with pytest.raises(TroupeError, match="not found"):
        render_video(group_motion(), tmp_path / "a.mp4", music_path=tmp_path / "nope.wav", progress=False)
    junk = tmp_path / "junk.wav"
    junk.write_text("not audio")
    with pytest.raises(TroupeError, match="no audio stream"):
        render_video(group_motion(), tmp_path / "a.mp4", music_path=junk, progress=False)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["junk.wav"]


@pytest.mark.parametrize("kwargs", [{"width": 161}, {"height": 8}, {"fps": 0}])
def test_bad_size_or_fps(tmp_path, kwargs):
    with pytest.raises(TroupeError):
        render_video(group_motion(), tmp_path / "a.mp4", **{"width": W, "height": H, "progress": False, **kwargs})
    assert not list(tmp_path.iterdir())


def test_no_overwrite_keeps_old_file(tmp_path):
    out = tmp_path / "old.mp4"
    out.write_bytes(b"old")
    with pytest.raises(TroupeError, match="exists"):
        render_video(group_motion(), out, width=W, height=H, progress=False, overwrite=False)
    assert out.read_bytes() == b"old"


def test_ffmpeg_failure_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    def broken_writer(*args, **kwargs):
        yield
        raise OSError("[Errno 32] Broken pipe\n\nFFMPEG COMMAND:\nffmpeg ...")

    monkeypatch.setattr(imageio_ffmpeg, "write_frames", broken_writer)
    out = tmp_path / "old.mp4"
    out.write_bytes(b"old")
    with pytest.raises(TroupeError) as info:
        render_video(group_motion(), out, width=W, height=H, progress=False)
    assert "\n" not in str(info.value) and "Broken pipe" in str(info.value)
    assert [p.name for p in tmp_path.iterdir()] == ["old.mp4"] and out.read_bytes() == b"old"


# ----------------------------------------------------------------------------- hidden dancers, auto camera
def test_hidden_share_counts_a_dancer_behind_a_nearer_one():
    """Two dancers one behind the other (the far one at -z): from the front the far one is covered; from
    above nobody is; side by side nobody is; one dancer never."""
    from troupe.outputs.camera import hidden_share

    pair = group_motion(2)
    pair[1] = pair[0] + [0.0, 0.0, -1.5]  # dancer 1 straight behind dancer 0
    assert hidden_share(pair, fit_camera(pair, "front")) == pytest.approx(0.5)  # dancer 1, every frame
    assert hidden_share(pair, fit_camera(pair, "top")) == 0.0
    side = group_motion(2)
    side[1] = side[0] + [3.0, 0.0, 0.0]
    assert hidden_share(side, fit_camera(side, "front")) == 0.0
    assert hidden_share(group_motion(1), fit_camera(group_motion(1), "front")) == 0.0
    assert hidden_share(pair, camera_path(pair, "front", W, H, FPS), every=7) == pytest.approx(0.5)


def test_auto_camera_looks_down_on_a_crowd_and_level_at_a_line():
    """A line is seen from the front camera's 18 degrees; a crowd in staggered rows from higher, where
    none is hidden (at 18 degrees most are), and it still frames every joint."""
    from troupe.outputs.camera import AUTO_PITCHES, auto_pitch, figure_heights, hidden_share
    from troupe.start_positions import formation

    rest = skeleton.rest_joints().astype(np.float64) + [0.0, skeleton.REST_PELVIS_HEIGHT, 0.0]

    def standing(pos):
        return np.stack([rest + [x, 0.0, z] for x, z in pos])[:, None]  # (N, 1, 24, 3)

    line = standing(formation("line", 6))
    assert auto_pitch(line) == AUTO_PITCHES[0]
    for n in (100, 300):
        crowd = standing(formation("rows", n))
        pitch = auto_pitch(crowd)
        front, auto = fit_camera(crowd, "front"), fit_camera(crowd, "auto")
        assert 25 <= pitch <= 40 and hidden_share(crowd, auto) <= 0.02 < 0.5 < hidden_share(crowd, front)
        assert -auto.rotation[2][1] == pytest.approx(math.sin(math.radians(pitch)))  # looks down by the pitch
        uv = project_points(crowd, auto)
        assert (uv >= 0).all() and (uv[..., 0] <= 960).all() and (uv[..., 1] <= 540).all()
        assert np.median(figure_heights(crowd, auto)) > 20  # pixels: figures, not dots
    high = fit_camera(line, "high")
    assert -high.rotation[2][1] == pytest.approx(math.sin(math.radians(40)))


def test_render_defaults_to_the_auto_camera(tmp_path, monkeypatch):
    seen = []
    real = render.camera_path
    monkeypatch.setattr(render, "camera_path", lambda j, c, *a, **k: seen.append(c) or real(j, c, *a, **k))
    render_video(group_motion(2, frames=2), tmp_path / "x.mp4", progress=False, width=W, height=H)
    assert seen == ["auto"]
