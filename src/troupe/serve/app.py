"""The web app of ``troupe serve``: a FastAPI application around one :class:`DanceGenerator`.

Why FastAPI and not Gradio: the result is troupe's own offline 3D viewer page (music and
motion in one HTML file, already tested in a browser), which a small FastAPI app serves
as is; it adds three small packages instead of Gradio's hundred, runs with no network at
all (no CDN, no analytics), and gives exact control over the queue, upload limits and
file names that a shared machine needs.

Routes:

- ``GET /``: the page (upload, settings, progress, viewer, downloads).
- ``GET /api/config``: limits, styles, formations and engines the page offers.
- ``POST /api/jobs``: multipart form (``music`` file or ``builtin`` style, ``dancers``,
  ``formation``, ``start`` or ``keyframes`` JSON file, ``seed``, ``temperature``, ``unison``, ``engine``,
  ``duration``) -> 202 ``{"id": ...}``; 400 / 413 ``{"error": ...}`` for bad input; 503 when the queue is full.
- ``GET /api/jobs/{id}``: state, stage, progress, error, file kinds.
- ``GET /api/jobs/{id}/files/{kind}``: ``mp4``, ``bvh``, ``glb``, ``npz`` (downloads) and
  ``viewer`` (the page shown in the frame).
- ``GET /api/health``: job counts.
- ``GET /favicon.ico``: the page's icon (:data:`FAVICON_SVG`; the page links it).

Uploads are stored under the server's temporary folder as ``<job id>/music<.ext>``: the
user's file name only picks the extension from a fixed list and never reaches the file
system. Size is checked while streaming, before anything is kept. A temporary folder made by the
server is removed when it stops; a ``--folder`` the user gave is the user's and is left as it is.
"""

from __future__ import annotations

import json
import math
import re
import shutil
import tempfile
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response
from starlette.datastructures import UploadFile

from troupe.constants import DEFAULT_UNISON, MAX_SEED, MAX_TEMPERATURE
from troupe.errors import TroupeError
from troupe.generate.options import ENGINE_HELP, ENGINES
from troupe.serve.jobs import Job, JobQueue, QueueFull
from troupe.serve.pipeline import page_words, server_option

#: Audio the upload accepts (by extension; the content is checked when the job runs).
AUDIO_SUFFIXES = (".wav", ".mp3", ".ogg", ".flac")
#: Downloadable results: kind -> (file name in the job folder, media type).
RESULTS = {
    "mp4": ("dance.mp4", "video/mp4"),
    "bvh": ("dance.bvh", "application/octet-stream"),
    "glb": ("dance.glb", "model/gltf-binary"),
    "npz": ("dance.npz", "application/octet-stream"),
    "viewer": ("viewer.html", "text/html; charset=utf-8"),
}
_JOB_ID = re.compile(r"^[0-9a-f]{32}$")
#: The page's icon: three dancers in the page's accent colour.
FAVICON_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 32 32"><rect width="32" height="32" rx="7" '
               'fill="#3b5bdb"/><g fill="#fff"><circle cx="8" cy="10" r="3"/><circle cx="16" cy="7" r="3"/>'
               '<circle cx="24" cy="10" r="3"/><rect x="6" y="14" width="4" height="12" rx="2"/>'
               '<rect x="14" y="11" width="4" height="15" rx="2"/><rect x="22" y="14" width="4" height="12" rx="2"/>'
               '</g></svg>')
_CHUNK = 1 << 16


@dataclass(frozen=True)
class ServeSettings:
    """Limits and resources of one server (the ``troupe serve`` flags)."""

    checkpoint: str | None = None
    workers: int = 1  # jobs that run at once
    max_waiting: int = 8  # jobs that may wait; more are refused (HTTP 503)
    max_upload_mb: float = 50.0
    keep_minutes: float = 60.0  # results are deleted this long after their job ends
    max_dancers: int = 64
    max_seconds: float = 120.0
    default_seconds: float = 20.0  # built-in track length, and the form's default duration
    video_size: tuple[int, int] = (640, 360)
    root: str | None = None  # folder for jobs; None: a fresh temporary folder


class BadRequest(Exception):
    def __init__(self, message: str, status: int = 400):
        super().__init__(message)
        self.status = status


def _form_number(form, name: str, default, lo, hi, kind: type = float, flag: str | None = None):
    """The form field ``name`` as ``kind`` (int or float) in [lo, hi]; ``default`` when blank. ``flag``:
    the ``troupe serve`` option that sets ``hi``, named in the error."""
    raw = str(form.get(name) or "").strip()
    if not raw:
        return default
    try:
        value = kind(raw)
    except ValueError:
        raise BadRequest(f"{name} must be {'a whole number' if kind is int else 'a number'}, got {raw[:20]!r}") from None
    if not (math.isfinite(value) and lo <= value <= hi):
        why = f" ({server_option(flag)})" if flag else ""
        raise BadRequest(f"{name} must be between {lo:g} and {hi:g}{why}, got {raw[:20]}" if kind is float
                         else f"{name} must be between {lo} and {hi}{why}, got {value}")
    return value


def _form_choice(form, name: str, choices, what: str) -> str | None:
    """The form field ``name``, one of ``choices`` (a ``what``, named in the error); None when blank."""
    value = str(form.get(name) or "").strip()
    if value and value not in choices:
        raise BadRequest(f"unknown {what} {value[:20]!r}; choose from {', '.join(choices)}")
    return value or None


def _form_seconds(form, name: str, hi: float) -> float | None:
    raw = str(form.get(name) or "").strip()
    if not raw:
        return None
    try:
        value = float(raw)
    except ValueError:
        raise BadRequest(f"{name} must be a number of seconds, got {raw[:20]!r}") from None
    if not (math.isfinite(value) and 0 < value <= hi):
        raise BadRequest(f"{name} must be between 0 and {hi:g} seconds ({server_option('--max-seconds')}), "
                         f"got {raw[:20]}")
    return value


async def _store_upload(upload: UploadFile, path: Path, limit_bytes: int, what: str,
                        flag: str | None = None) -> None:
    """Stream ``upload`` to ``path``; BadRequest (413) as soon as it passes ``limit_bytes`` (set by the
    ``troupe serve`` option ``flag``, if any)."""
    limit_note = f" ({server_option(flag)})" if flag else ""
    size = 0
    with open(path, "wb") as fh:
        while chunk := await upload.read(_CHUNK):
            size += len(chunk)
            if size > limit_bytes:
                raise BadRequest(f"the {what} is larger than the limit of {limit_bytes / 2**20:g} MB{limit_note}",
                                 413)
            fh.write(chunk)
    if size == 0:
        raise BadRequest(f"the {what} is empty")


async def _json_upload(upload, job: Job, name: str, what: str, read):
    """Store an optional small JSON upload as ``name`` in the job's folder and check it with ``read(path)``;
    returns what ``read`` returns, or None when nothing was uploaded. BadRequest with the reader's message."""
    if not (isinstance(upload, UploadFile) and upload.filename):
        return None
    await _store_upload(upload, job.folder / name, 1 << 20, what)
    try:
        return read(job.folder / name)
    except TroupeError as exc:
        raise BadRequest(page_words(str(exc).replace(f"{job.folder}/", ""))) from None


def create_app(settings: ServeSettings | None = None, generator=None) -> FastAPI:
    """The application. ``generator``: a :class:`DanceGenerator` (default: from ``settings.checkpoint``)."""
    from troupe.generate.generator import DanceGenerator
    from troupe.generate.keyframes import load_keyframes
    from troupe.serve.pipeline import run_job
    from troupe.start_positions import FORMATIONS, load_start_file
    from troupe.synth.music_synth import STYLES

    settings = settings or ServeSettings()
    gen = generator or DanceGenerator.from_checkpoint(settings.checkpoint)
    root = Path(settings.root) if settings.root else Path(tempfile.mkdtemp(prefix="troupe-serve-"))
    root.mkdir(parents=True, exist_ok=True)
    jobs = JobQueue(lambda job: run_job(job, gen, settings), root, workers=settings.workers,
                    max_waiting=settings.max_waiting, keep_seconds=settings.keep_minutes * 60)
    app = FastAPI(title="troupe", docs_url=None, redoc_url=None, openapi_url=None)
    app.state.jobs, app.state.settings, app.state.root = jobs, settings, root

    def shutdown() -> None:
        """Stop the workers; remove the temporary folder the server made (never a --folder the user gave)."""
        jobs.close()
        if not settings.root:
            shutil.rmtree(root, ignore_errors=True)

    app.router.add_event_handler("shutdown", shutdown)
    page = resources.files("troupe.serve").joinpath("page.html").read_text(encoding="utf-8")
    config = {"max_dancers": settings.max_dancers, "max_seconds": settings.max_seconds,
              "default_seconds": settings.default_seconds, "max_upload_mb": settings.max_upload_mb,
              "styles": list(STYLES), "formations": list(FORMATIONS), "audio": list(AUDIO_SUFFIXES),
              "engines": ENGINE_HELP, "checkpoint": gen.checkpoint_name}

    def error(message: str, status: int = 400) -> JSONResponse:
        return JSONResponse({"error": message}, status_code=status)

    @app.get("/", response_class=HTMLResponse)
    def index() -> HTMLResponse:
        return HTMLResponse(page.replace("/*CONFIG*/{}", json.dumps(config)))

    @app.get("/api/config")
    def get_config() -> dict:
        return config

    @app.get("/favicon.ico")
    def favicon() -> Response:
        return Response(FAVICON_SVG, media_type="image/svg+xml", headers={"Cache-Control": "max-age=86400"})

    @app.get("/api/health")
    def health() -> dict:
        return {"ok": True, "jobs": jobs.counts()}

    @app.post("/api/jobs")
    async def post_job(request: Request) -> JSONResponse:
        limit = int(settings.max_upload_mb * 2**20)
        try:
            form = await request.form(max_files=3, max_fields=20, max_part_size=limit + 1024)
        except Exception as exc:  # noqa: BLE001 - malformed multipart bodies raise several types
            return error(f"not a valid form upload ({type(exc).__name__})")
        job = None
        try:
            builtin = _form_choice(form, "builtin", STYLES, "built-in track")
            music = form.get("music")
            has_music = isinstance(music, UploadFile) and bool(music.filename)
            if not builtin and not has_music:
                raise BadRequest("choose a song to upload or a built-in track")
            formation = _form_choice(form, "formation", FORMATIONS, "formation")
            params = {"dancers": _form_number(form, "dancers", 8, 1, settings.max_dancers, int, "--max-dancers"),
                      "seed": _form_number(form, "seed", 0, 0, MAX_SEED, int),
                      "temperature": _form_number(form, "temperature", 1.0, 0.0, MAX_TEMPERATURE),
                      "unison": _form_number(form, "unison", DEFAULT_UNISON, 0.0, 1.0),
                      "engine": _form_choice(form, "engine", ENGINES, "engine") or ENGINES[0],
                      "duration": _form_seconds(form, "duration", settings.max_seconds),
                      "formation": formation, "builtin": builtin}
            job = jobs.new_job(params)
            if not builtin:
                suffix = Path(str(music.filename or "")).suffix.lower()
                if suffix not in AUDIO_SUFFIXES:
                    raise BadRequest(f"upload a {', '.join(s[1:] for s in AUDIO_SUFFIXES)} file, "
                                     f"not {suffix[:10] or 'a file without extension'}")
                job.params["music"] = f"music{suffix}"
                job.info["song"] = Path(str(music.filename)).name[:80]
                await _store_upload(music, job.folder / job.params["music"], limit, "song", "--max-upload-mb")
            pos = await _json_upload(form.get("start"), job, "start.json", "start-positions file",
                                     lambda path: load_start_file(path, params["dancers"]))
            if pos is not None:
                job.params["start"], job.params["formation"] = pos.tolist(), None
            if await _json_upload(form.get("keyframes"), job, "keyframes.json", "keyframes file",
                                  lambda path: load_keyframes(path, params["dancers"])) is not None:
                job.params["keyframes"] = "keyframes.json"
                job.params["formation"] = job.params["start"] = None
            jobs.submit(job)
        except BadRequest as exc:
            if job is not None:
                jobs.discard(job)
            return error(str(exc), exc.status)
        except QueueFull as exc:
            return error(str(exc), 503)
        finally:
            await form.close()
        return JSONResponse({"id": job.id, **job.public(jobs.position(job))}, status_code=202)

    def find(job_id: str) -> Job | None:
        return jobs.get(job_id) if _JOB_ID.match(job_id) else None

    @app.get("/api/jobs/{job_id}")
    def get_job(job_id: str) -> JSONResponse:
        job = find(job_id)
        if job is None:
            return error("no such job (results are kept for a limited time)", 404)
        return JSONResponse(job.public(jobs.position(job)))

    @app.api_route("/api/jobs/{job_id}/files/{kind}", methods=["GET", "HEAD"])
    def get_file(job_id: str, kind: str):
        job = find(job_id)
        if job is None or kind not in RESULTS or kind not in job.files:
            return error("no such file", 404)
        name, media = RESULTS[kind]
        if kind == "viewer":
            return FileResponse(job.folder / name, media_type=media)
        return FileResponse(job.folder / name, media_type=media, filename=f"troupe-{job.id[:8]}-{name}")

    return app
