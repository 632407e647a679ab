"""Tests for troupe.outputs.viewer: the motion encoding, the page's contents, and the page
itself in a real headless Chromium (Debian's, driven by playwright).

The browser test is skipped only when TROUPE_SKIP_BROWSER=1 is set; `make test`
installs Chromium when /usr/bin/chromium is missing."""

from __future__ import annotations

import base64
import re
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from troupe import skeleton
from troupe.cli.main import main
from troupe.data import gdance
from troupe.errors import TroupeError
from troupe.outputs.choreography import Choreography
from troupe.outputs.viewer import decode_motion, encode_motion, page_html, write_viewer

FPS = 30


def swaying_group(n: int = 3, t: int = 90) -> np.ndarray:
    rest = skeleton.rest_joints().astype(np.float64)
    rest[:, 1] += skeleton.REST_PELVIS_HEIGHT
    sway = 0.4 * np.sin(np.linspace(0, 2 * np.pi, t))
    return np.stack([rest[None] + [1.2 * i, 0, -0.7 * (i % 2)] + sway[:, None, None] * [1, 0, 0] for i in range(n)])


def write_tone(path: Path, seconds: float) -> Path:
    sr = 22050
    t = np.arange(int(sr * seconds)) / sr
    sf.write(path, 0.3 * np.sin(2 * np.pi * 330 * t), sr)
    return path


def test_motion_encoding_round_trip_within_half_a_millimetre():
    joints = swaying_group(4, 50)
    np.testing.assert_allclose(decode_motion(encode_motion(joints), 4, 50), joints, atol=5.1e-4)
    # a teleport of 60 m between frames (60000 steps) wraps the int16 deltas and still decodes
    far = joints.copy()
    far[0, 25:] += [60.0, 0, 0]
    np.testing.assert_allclose(decode_motion(encode_motion(far), 4, 50), far, atol=5.1e-4)
    # a stage over 65 m across gets a coarser step
    huge = joints.copy()
    huge[1] += [0, 0, 200.0]
    payload = encode_motion(huge)
    assert payload["scale"] > 1e-3
    np.testing.assert_allclose(decode_motion(payload, 4, 50), huge, atol=payload["scale"] / 2 + 1e-9)


def test_page_is_self_contained(tmp_path):
    html = page_html(swaying_group(), FPS, title="<script>alert(1)</script>")
    assert not re.search(r"https?://", html) and "<script src" not in html and "<link rel=\"stylesheet" not in html
    assert "alert(1)</script>" not in html  # the title cannot close the data script
    music = write_tone(tmp_path / "tone.wav", 4.0)
    out = write_viewer(swaying_group(), tmp_path / "v.html", FPS, music)
    text = out.read_text()
    audio = re.search(r'src="data:audio/mpeg;base64,([A-Za-z0-9+/=]+)"', text)
    assert audio and base64.b64decode(audio.group(1))[:3] in (b"ID3", b"\xff\xfb", b"\xff\xf3")
    assert out.stat().st_size < 400_000  # 3 s of mp3 and motion
    assert sorted(p.name for p in tmp_path.iterdir()) == ["tone.wav", "v.html"]


def test_viewer_errors(tmp_path):
    with pytest.raises(TroupeError, match=".html"):
        write_viewer(swaying_group(), tmp_path / "v.txt")
    with pytest.raises(TroupeError, match="not found"):
        write_viewer(swaying_group(), tmp_path / "v.html", music_path=tmp_path / "none.wav")
    (tmp_path / "old.html").write_text("old")
    with pytest.raises(TroupeError, match="--overwrite"):
        write_viewer(swaying_group(), tmp_path / "old.html", overwrite=False)
    with pytest.raises(TroupeError, match="joints"):
        write_viewer(np.zeros((2, 3, 5, 3)), tmp_path / "v.html")
    assert [p.name for p in tmp_path.iterdir()] == ["old.html"]


def test_cli_view_of_a_dataset_group(tmp_path, small_dataset, capsys):
    out = tmp_path / "group.html"
    assert main(["view", str(small_dataset), "--split", "val", "--duration", "2", "--out", str(out)]) == 0
    assert "dancers" in capsys.readouterr().out and "data:audio/mpeg;base64," in out.read_text()
    npz = Choreography.from_smpl(np.zeros((2, 10, 72), np.float32), np.ones((2, 10, 3), np.float32), FPS).save(
        tmp_path / "c.npz")
    assert main(["view", str(npz), "--out", str(tmp_path / "c.html")]) == 0
    assert main(["view", str(npz), "--out", str(tmp_path / "c.html")]) == 2  # exists
    assert "troupe: error:" in capsys.readouterr().err


# ----------------------------------------------------------------------------- the real browser
# (the ``browser`` fixture is in conftest.py)
def _open(browser, path: Path):
    page = browser.new_page(viewport={"width": 800, "height": 520})
    errors: list[str] = []
    page.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(path.as_uri())
    page.wait_for_function("window.troupe && window.troupe.ready && window.troupe.framesDrawn > 0", timeout=15000)
    return page, errors


def _picture(page) -> np.ndarray:
    import io

    from matplotlib.image import imread

    return imread(io.BytesIO(page.locator("#stage").screenshot()), format="png")[..., :3]


def test_page_plays_in_sync_with_the_music(browser, tmp_path, small_dataset):
    name = gdance.read_split(small_dataset, "test")[0]
    poses, trans, _ = gdance.read_motion(small_dataset / "motions_smpl" / f"{name}.pkl")
    chor = Choreography.from_smpl(poses[:, :120], trans[:, :120], FPS)
    path = write_viewer(chor.joints, tmp_path / "dance.html", FPS, gdance.find_music(small_dataset, name))
    page, errors = _open(browser, path)
    assert page.inner_text("#count") == f"{chor.num_dancers} dancers"
    image = _picture(page)
    assert image.std() > 0.03  # not blank: floor, grid, dancers
    assert (image.max(-1) - image.min(-1) > 0.3).mean() > 0.002  # saturated dancer colours are on screen
    before = page.evaluate("troupe.frame")
    page.click("#play")
    page.wait_for_function("troupe.frame >= 15", timeout=10000)
    state = page.evaluate("({frame: troupe.frame, time: document.getElementById('music').currentTime,"
                          " playing: troupe.playing})")
    assert before == 0 and state["playing"] and state["frame"] > before
    assert abs(state["frame"] - state["time"] * FPS) <= 3  # the frame follows the audio clock
    page.click("#play")  # pause
    page.wait_for_timeout(100)
    paused = page.evaluate("troupe.frame")
    page.wait_for_timeout(300)
    assert page.evaluate("troupe.frame") == paused
    page.evaluate("s => { const el = document.getElementById('scrub'); el.value = s;"
                  " el.dispatchEvent(new Event('input')); }", 90)
    page.wait_for_function("troupe.frame === 90", timeout=5000)
    still = _picture(page)
    box = page.locator("#stage").bounding_box()
    page.mouse.move(box["x"] + 400, box["y"] + 250)
    page.mouse.down()
    page.mouse.move(box["x"] + 600, box["y"] + 230, steps=5)
    page.mouse.up()
    page.wait_for_timeout(200)
    assert np.abs(_picture(page) - still).mean() > 0.005  # the orbit camera moved
    assert errors == []
    page.close()


def test_page_without_music_keeps_its_own_clock(browser, tmp_path):
    path = write_viewer(swaying_group(2, 60), tmp_path / "silent.html", FPS)
    page, errors = _open(browser, path)
    assert page.inner_text("#count") == "2 dancers"
    page.keyboard.press("Space")
    page.wait_for_function("troupe.frame > 10", timeout=10000)
    page.wait_for_function("!troupe.playing && troupe.frame === 59", timeout=10000)  # stops at the end
    assert errors == []
    page.close()
