"""``troupe serve``: the job queue, the HTTP API with good and bad input, a burst of 20
requests, and the page itself in headless Chromium (upload a song, watch, download)."""

from __future__ import annotations

import contextlib
import json
import socket
import threading
import time
import urllib.error
import urllib.request
import uuid
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
import soundfile as sf

from troupe.errors import TroupeError
from troupe.serve.jobs import JobQueue, QueueFull
from troupe.synth import music_synth


# ----------------------------------------------------------------------------- the queue alone
def test_queue_bounds_waiting_jobs_and_survives_failures(tmp_path):
    gate = threading.Event()
    ran = []

    def work(job):
        if job.params["kind"] == "block":
            gate.wait(10)
        if job.params["kind"] == "user error":
            raise TroupeError(f"{job.folder}/music.mp3 is not readable audio")
        if job.params["kind"] == "bug":
            raise ZeroDivisionError
        ran.append(job.id)

    q = JobQueue(work, tmp_path, workers=1, max_waiting=2, keep_seconds=3600)
    first = q.submit(q.new_job({"kind": "block"}))
    deadline = time.time() + 5
    while first.state != "running" and time.time() < deadline:
        time.sleep(0.01)
    waiting = [q.submit(q.new_job({"kind": k})) for k in ("user error", "bug")]
    refused = q.new_job({"kind": "ok"})
    with pytest.raises(QueueFull, match="busy"):
        q.submit(refused)
    assert not refused.folder.exists()
    assert q.position(waiting[1]) == 1
    gate.set()
    while waiting[1].finished is None and time.time() < deadline + 5:
        time.sleep(0.01)
    last = q.submit(q.new_job({"kind": "ok"}))
    while last.finished is None and time.time() < deadline + 5:
        time.sleep(0.01)
    assert [first.state, waiting[0].state, waiting[1].state, last.state] == ["done", "failed", "failed", "done"]
    assert waiting[0].error == "music.mp3 is not readable audio"  # no server folder in the message
    assert "internal error (ZeroDivisionError)" in waiting[1].error
    assert q.sweep(now=time.time() + 7200) == 4 and not any(tmp_path.iterdir())
    q.close()


# ----------------------------------------------------------------------------- a real server
def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextlib.contextmanager
def live(app):
    """Serve ``app`` on a free loopback port while the block runs: its base URL; then stop it as
    Ctrl+C does (uvicorn's graceful shutdown, which runs the app's shutdown handlers)."""
    import uvicorn

    port = free_port()
    srv = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port, log_level="warning", access_log=False))
    thread = threading.Thread(target=srv.run, daemon=True)
    thread.start()
    deadline = time.time() + 30
    while not srv.started and time.time() < deadline:
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{port}"
    finally:
        srv.should_exit = True
        thread.join(10)


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    """A live server on loopback with the shipped model: its base URL."""
    from troupe.serve.app import ServeSettings, create_app

    settings = ServeSettings(workers=1, max_waiting=8, max_upload_mb=2, max_dancers=16, max_seconds=30,
                             default_seconds=3, video_size=(320, 180), root=str(tmp_path_factory.mktemp("serve")))
    app = create_app(settings)
    with live(app) as base:
        yield base, app


def request(url: str, fields: dict | None = None, files: dict | None = None) -> tuple[int, dict | bytes]:
    """GET (no fields) or multipart POST -> (status, parsed JSON or bytes)."""
    data, headers = None, {}
    if fields is not None or files:
        boundary = uuid.uuid4().hex
        parts = []
        for k, v in (fields or {}).items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode())
        for k, (name, content) in (files or {}).items():
            parts.append(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"; filename="{name}"\r\n'
                         f'Content-Type: application/octet-stream\r\n\r\n'.encode() + content + b"\r\n")
        data = b"".join(parts) + f"--{boundary}--\r\n".encode()
        headers["Content-Type"] = f"multipart/form-data; boundary={boundary}"
    req = urllib.request.Request(url, data=data, headers=headers)
    try:
        with urllib.request.urlopen(req, timeout=60) as r:
            status, body = r.status, r.read()
    except urllib.error.HTTPError as err:
        status, body = err.code, err.read()
    try:
        return status, json.loads(body)
    except ValueError:
        return status, body


def wait_done(base: str, job_id: str, timeout: float = 180) -> dict:
    deadline = time.time() + timeout
    while time.time() < deadline:
        _, job = request(f"{base}/api/jobs/{job_id}")
        if job["state"] in ("done", "failed"):
            return job
        time.sleep(0.2)
    pytest.fail(f"job {job_id} did not finish")


@pytest.fixture(scope="module")
def song_bytes(tmp_path_factory) -> bytes:
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("latin", 3.0, seed=2), path)
    return path.read_bytes()


def test_api_generates_from_an_upload_and_serves_every_file(server, song_bytes):
    base, _ = server
    status, job = request(f"{base}/api/jobs", {"dancers": 3, "seed": 1, "formation": "circle"},
                          {"music": ("My Song.wav", song_bytes)})
    assert status == 202 and job["state"] in ("queued", "running")
    job = wait_done(base, job["id"])
    assert job["state"] == "done", job["error"]
    assert job["files"] == ["bvh", "glb", "mp4", "npz", "viewer"] and job["info"]["dancers"] == 3
    magic = {"mp4": (4, b"ftyp"), "glb": (0, b"glTF"), "bvh": (0, b"HIERARCHY"), "npz": (0, b"PK"),
             "viewer": (0, b"<!doctype html")}
    for kind, (at, head) in magic.items():
        status, body = request(f"{base}/api/jobs/{job['id']}/files/{kind}")
        assert status == 200 and body[at:at + len(head)].lower() == head.lower(), kind


def test_api_follows_an_uploaded_keyframes_file(server):
    base, _ = server
    keys = {"keyframes": [{"time": 0, "positions": [[-1, 0], [1, 0]]}, {"time": 2, "positions": [[1, 0], [-1, 0]]}]}
    status, job = request(f"{base}/api/jobs", {"builtin": "latin", "dancers": 2, "duration": 3, "temperature": 0},
                          {"keyframes": ("k.json", json.dumps(keys).encode())})
    assert status == 202, job
    job = wait_done(base, job["id"])
    assert job["state"] == "done", job["error"]
    import io

    dance = np.load(io.BytesIO(request(f"{base}/api/jobs/{job['id']}/files/npz")[1]))
    np.testing.assert_allclose(dance["root_trans"][:, 60][:, [0, 2]], [[1, 0], [-1, 0]], atol=0.25)
    body = dance["smpl_poses"][..., 36:]  # temperature 0 reached the generator: the arms and head of both dancers move alike
    assert np.abs(body[0] - body[1]).mean() < 0.2 * np.abs(body[0] - body[0].mean(axis=0)).mean()


BAD_REQUESTS = [
    ("no music", {"dancers": 2}, None, 400, "choose a song"),
    ("unknown style", {"builtin": "polka"}, None, 400, "unknown built-in track"),
    ("too many dancers", {"builtin": "house", "dancers": 17}, None, 400,
     "between 1 and 16 (the server's --max-dancers option)"),
    ("dancers not a number", {"builtin": "house", "dancers": "lots"}, None, 400, "whole number"),
    ("NaN seconds", {"builtin": "house", "duration": "nan"}, None, 400, "between 0 and 30"),
    ("too many seconds", {"builtin": "house", "duration": "31"}, None, 400,
     "between 0 and 30 seconds (the server's --max-seconds option)"),
    ("unknown formation", {"builtin": "house", "formation": "../../etc"}, None, 400, "unknown formation"),
    ("temperature too hot", {"builtin": "house", "temperature": "9"}, None, 400, "temperature must be between 0 and 3"),
    ("temperature not a number", {"builtin": "house", "temperature": "warm"}, None, 400, "temperature must be a number"),
    ("unison above one", {"builtin": "house", "unison": "1.5"}, None, 400, "unison must be between 0 and 1"),
    ("unknown engine", {"builtin": "house", "engine": "magic"}, None, 400,
     "unknown engine 'magic'; choose from neural, match"),
    ("not an audio extension", {}, {"music": ("evil.sh", b"rm -rf /")}, 400, "upload a wav"),
    ("path in the file name", {}, {"music": ("../../../../tmp/x.exe", b"MZ")}, 400, "upload a wav"),
    ("upload over the limit", {}, {"music": ("big.wav", bytes(3 * 2**20))}, 413,
     "larger than the limit of 2 MB (the server's --max-upload-mb option)"),
    ("empty upload", {}, {"music": ("empty.wav", b"")}, 400, "empty"),
    ("bad start file", {"builtin": "house", "dancers": 2}, {"start": ("s.json", b"[[0, 0], [NaN, 1]]")}, 400,
     "start"),
    ("keyframes for other dancers", {"builtin": "house", "dancers": 3},
     {"keyframes": ("k.json", b'{"keyframes": [{"time": 0, "positions": [[0, 0]]}]}')}, 400, "lists 1 dancers but Dancers is 3"),
]


@pytest.mark.parametrize("case", BAD_REQUESTS, ids=[c[0] for c in BAD_REQUESTS])
def test_bad_requests_are_refused_with_a_message(server, case):
    base, app = server
    _, fields, files, code, text = case
    before = sorted(p.name for p in app.state.root.iterdir())
    status, body = request(f"{base}/api/jobs", fields, files)
    assert status == code and text in body["error"], body
    assert sorted(p.name for p in app.state.root.iterdir()) == before  # nothing kept of a refused request
    assert not Path("/tmp/x.exe").exists()


def test_a_limit_of_the_server_is_named_by_its_option(tmp_path):
    """Music over the server's --max-seconds: the job's error names the page's field and the server's
    option, not the command line's flags (the page user has none)."""
    from troupe.serve.app import ServeSettings
    from troupe.serve.pipeline import run_job

    class TooLong:
        def generate(self, music, **kw):
            raise TroupeError(f"{music} lasts 6 s, over the limit of 4 s; use part of it with --duration or "
                              "raise the limit with --max-seconds")

    q = JobQueue(lambda job: run_job(job, TooLong(), ServeSettings(max_seconds=4)), tmp_path)
    job = q.new_job({"dancers": 2, "seed": 0, "duration": None, "music": "music.wav"})
    job.info["song"] = "Long Song.wav"
    q.submit(job)
    deadline = time.time() + 10
    while job.finished is None and time.time() < deadline:
        time.sleep(0.01)
    q.close()
    assert job.error == ("Long Song.wav lasts 6 s, over the limit of 4 s; use part of it with Seconds or raise the "
                         "limit with the server's --max-seconds option")


def test_the_engine_reaches_the_generator_and_its_errors_name_the_pages_field(tmp_path):
    """The form's engine goes into the job's GenerateOptions; an error naming --engine names the page's field."""
    from troupe.serve.app import ServeSettings
    from troupe.serve.pipeline import run_job

    seen = []

    class Engine:
        def generate(self, music, dancers, options=None, **kw):
            seen.append(options)
            raise TroupeError(f"--engine {options.engine} has no motion for this song")

    q = JobQueue(lambda job: run_job(job, Engine(), ServeSettings()), tmp_path)
    jobs = [q.new_job({"dancers": 2, "seed": 4, "duration": None, "music": "music.wav", **engine})
            for engine in ({"engine": "match"}, {})]
    for job in jobs:
        q.submit(job)
    deadline = time.time() + 10
    while any(job.finished is None for job in jobs) and time.time() < deadline:
        time.sleep(0.01)
    q.close()
    assert sorted(o.engine for o in seen) == ["match", "neural"] and {o.seed for o in seen} == {4}
    assert sorted(job.error for job in jobs) == ["Engine match has no motion for this song",
                                                 "Engine neural has no motion for this song"]


def test_the_page_offers_the_engines(server):
    base, _ = server
    _, config = request(f"{base}/api/config")
    assert list(config["engines"]) == ["neural", "match"]
    _, page = request(f"{base}/")
    assert b'<select id="engine" name="engine"></select>' in page


def test_the_page_has_an_icon(server):
    base, _ = server
    status, page = request(f"{base}/")
    assert status == 200 and b'<link rel="icon" href="/favicon.ico" type="image/svg+xml">' in page
    with urllib.request.urlopen(f"{base}/favicon.ico", timeout=10) as r:
        assert r.status == 200 and r.headers["Content-Type"] == "image/svg+xml"
        assert r.read().startswith(b"<svg xmlns=")


def test_the_servers_own_folder_goes_when_it_stops_a_given_folder_stays(tmp_path):
    from troupe.generate.generator import DanceGenerator
    from troupe.serve.app import ServeSettings, create_app

    gen = DanceGenerator.from_checkpoint()
    own = create_app(ServeSettings(), gen)
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("the user's own file")
    given = create_app(ServeSettings(root=str(mine)), gen)
    for app in (own, given):
        with live(app) as base:
            _, job = request(f"{base}/api/jobs", {"builtin": "house", "dancers": 1, "duration": 1})
            assert wait_done(base, job["id"])["state"] == "done"
            assert (app.state.root / job["id"] / "dance.mp4").is_file()
    assert own.state.root.name.startswith("troupe-serve-") and not own.state.root.exists()
    assert (mine / "notes.txt").read_text() == "the user's own file"
    assert (mine / job["id"] / "dance.mp4").is_file()  # results in a --folder are the user's to keep


def test_unknown_jobs_and_files_are_404(server):
    base, _ = server
    for path in ("/api/jobs/0123", f"/api/jobs/{'0' * 32}", f"/api/jobs/{'0' * 32}/files/mp4",
                 "/api/jobs/..%2F..%2Fetc%2Fpasswd/files/mp4"):
        status, _ = request(base + path)
        assert status == 404, path


def test_a_song_that_is_not_audio_fails_its_job_and_the_next_job_works(server, song_bytes):
    base, _ = server
    _, bad = request(f"{base}/api/jobs", {"dancers": 2}, {"music": ("notes.mp3", b"this is not music" * 50)})
    _, good = request(f"{base}/api/jobs", {"builtin": "rock", "dancers": 2, "duration": 2})
    bad, good = wait_done(base, bad["id"]), wait_done(base, good["id"])
    assert bad["state"] == "failed" and bad["error"].startswith("notes.mp3 is not readable audio"), bad
    assert good["state"] == "done", good["error"]


def test_a_burst_of_20_requests_is_queued_or_refused_and_none_is_lost(server):
    base, app = server
    fields = {"builtin": "hiphop", "dancers": 2, "duration": 2}
    with ThreadPoolExecutor(20) as pool:
        answers = list(pool.map(lambda i: request(f"{base}/api/jobs", {**fields, "seed": i}), range(20)))
    accepted = [body["id"] for status, body in answers if status == 202]
    refused = [body for status, body in answers if status == 503]
    assert len(accepted) + len(refused) == 20
    assert 9 <= len(accepted) <= 20 and all("busy" in body["error"] for body in refused)
    finished = [wait_done(base, job_id, timeout=400) for job_id in accepted]
    assert all(job["state"] == "done" for job in finished), [j["error"] for j in finished]
    _, health = request(f"{base}/api/health")
    assert health["jobs"]["queued"] == 0 and health["jobs"]["running"] == 0


# ----------------------------------------------------------------------------- the page in a browser
def test_page_uploads_generates_plays_and_downloads(browser, server, tmp_path, song_bytes):
    base, _ = server
    song = tmp_path / "song.wav"
    song.write_bytes(song_bytes)
    page = browser.new_page(viewport={"width": 1200, "height": 800}, accept_downloads=True)
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.goto(base + "/")
    assert page.input_value("#engine") == "neural"  # the default engine is the first offered
    page.set_input_files("#music", str(song))
    page.fill("#dancers", "4")
    page.fill("#duration", "")
    page.click("#generate")
    page.wait_for_function("troupeApp.state === 'done' || troupeApp.state === 'failed'", timeout=180_000)
    assert page.evaluate("troupeApp.state") == "done", page.inner_text("#error")
    assert "4 dancers" in page.inner_text("#stage")
    viewer = page.frame_locator("#viewer")
    viewer.locator("#play").wait_for(timeout=15_000)
    frame = next(f for f in page.frames if f.url.endswith("/files/viewer"))
    frame.wait_for_function("window.troupe && troupe.ready && troupe.dancers === 4", timeout=15_000)
    viewer.locator("#play").click()
    frame.wait_for_function("troupe.playing && troupe.frame > 5", timeout=15_000)
    for kind, suffix in (("mp4", ".mp4"), ("bvh", ".bvh"), ("glb", ".glb"), ("npz", ".npz")):
        with page.expect_download() as info:
            page.click(f"#dl-{kind}")
        download = info.value
        assert download.suggested_filename.endswith(suffix)
        assert Path(download.path()).stat().st_size > 1000
    # a file that is not audio: the page says why, and the next job still works
    bad = tmp_path / "readme.mp3"
    bad.write_text("not a song " * 100)
    page.set_input_files("#music", str(bad))
    page.click("#generate")
    page.wait_for_function("troupeApp.state === 'failed'", timeout=60_000)
    assert "readme.mp3 is not readable audio" in page.inner_text("#error")
    page.select_option("#builtin", "house")
    page.fill("#dancers", "2")
    page.fill("#duration", "2")
    page.click("#generate")
    page.wait_for_function("troupeApp.state === 'done'", timeout=120_000)
    assert page.inner_text("#error") == ""
    assert errors == []
    page.screenshot(path=str(tmp_path / "page.png"))
    page.close()


# ----------------------------------------------------------------------------- the command
def test_troupe_serve_command_serves_the_page_on_loopback(tmp_path):
    import subprocess
    import sys

    port = free_port()
    proc = subprocess.Popen([sys.executable, "-m", "troupe", "serve", "--port", str(port), "--folder",
                             str(tmp_path / "jobs")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline, page = time.time() + 90, None
        while time.time() < deadline and proc.poll() is None:
            try:
                with urllib.request.urlopen(f"http://127.0.0.1:{port}/", timeout=5) as r:
                    page = r.read().decode()
                break
            except OSError:
                time.sleep(0.2)
        assert page is not None and "drop a song" in page and '"max_dancers": 64' in page
        # the same port again: a one-line error, exit status 2
        second = subprocess.run([sys.executable, "-m", "troupe", "serve", "--port", str(port)], capture_output=True,
                                text=True, timeout=90)
        assert second.returncode == 2 and second.stderr.startswith("troupe: error: cannot listen on 127.0.0.1")
        assert len(second.stderr.strip().splitlines()) == 1
    finally:
        proc.terminate()
        out, _ = proc.communicate(timeout=30)
    assert f"http://127.0.0.1:{port}/" in out
