"""A bounded job queue for the web app: worker threads, progress, clean-up of old results.

Pure Python and independent of the web framework: :class:`JobQueue` runs ``work(job)``
on at most ``workers`` threads, keeps at most ``max_waiting`` jobs waiting (a submit beyond
that raises :class:`QueueFull`, so a burst of requests is refused with a clear message
instead of piling up memory), and removes finished jobs and their folders after
``keep_seconds``. A job that raises is marked failed with its message; the queue goes on.
"""

from __future__ import annotations

import logging
import os
import queue
import shutil
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from troupe.errors import TroupeError

log = logging.getLogger("troupe.serve")

#: Job states, in order.
STATES = ("queued", "running", "done", "failed")


class QueueFull(Exception):
    """Raised by :meth:`JobQueue.submit` when ``max_waiting`` jobs are already waiting."""


@dataclass
class Job:
    """One generation request. ``folder`` holds its inputs and outputs (names chosen by troupe)."""

    id: str
    folder: Path
    params: dict
    created: float = field(default_factory=time.time)
    state: str = "queued"
    stage: str = "waiting in the queue"
    progress: float = 0.0  # 0..1
    error: str | None = None
    files: dict[str, str] = field(default_factory=dict)  # kind -> file name in ``folder``
    finished: float | None = None
    info: dict = field(default_factory=dict)

    def update(self, stage: str, progress: float) -> None:
        self.stage, self.progress = stage, max(self.progress, min(1.0, float(progress)))

    def public(self, position: int | None = None) -> dict:
        """What the page sees: no paths, only the id, state and file kinds."""
        out = {"id": self.id, "state": self.state, "stage": self.stage, "progress": round(self.progress, 3),
               "error": self.error, "files": sorted(self.files), "info": self.info}
        if position is not None:
            out["position"] = position
        return out


class JobQueue:
    """Runs jobs on worker threads; see the module docstring."""

    def __init__(self, work: Callable[[Job], None], root: Path, *, workers: int = 1, max_waiting: int = 8,
                 keep_seconds: float = 3600.0, sweep_every: float | None = None):
        if workers < 1 or max_waiting < 0:
            raise TroupeError("the server needs at least one worker and a non-negative queue length")
        self.work, self.root = work, Path(root)
        self.max_waiting, self.keep_seconds = max_waiting, keep_seconds
        self._jobs: dict[str, Job] = {}
        self._waiting: queue.Queue[Job | None] = queue.Queue()
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads = [threading.Thread(target=self._worker, name=f"troupe-job-{i}", daemon=True)
                         for i in range(workers)]
        self._threads.append(threading.Thread(target=self._janitor, args=(sweep_every or min(60.0, keep_seconds / 4),),
                                              name="troupe-janitor", daemon=True))
        for t in self._threads:
            t.start()

    # ------------------------------------------------------------------ public
    def new_job(self, params: dict) -> Job:
        """A job with a fresh folder under ``root``, not yet submitted (so inputs can be stored first)."""
        job_id = uuid.uuid4().hex
        folder = self.root / job_id
        folder.mkdir(parents=True)
        return Job(job_id, folder, dict(params))

    def submit(self, job: Job) -> Job:
        """Queue ``job``; raises QueueFull (and removes its folder) when the queue is full."""
        with self._lock:
            if self.counts()["queued"] >= self.max_waiting:
                shutil.rmtree(job.folder, ignore_errors=True)
                raise QueueFull(f"the server is busy ({self.max_waiting} jobs are waiting); try again in a minute")
            self._jobs[job.id] = job
            self._waiting.put(job)
        return job

    def discard(self, job: Job) -> None:
        """Remove a job that was never submitted (its input was refused)."""
        shutil.rmtree(job.folder, ignore_errors=True)

    def get(self, job_id: str) -> Job | None:
        return self._jobs.get(job_id)

    def position(self, job: Job) -> int | None:
        """How many queued jobs are ahead of ``job`` (None unless it is queued)."""
        if job.state != "queued":
            return None
        with self._lock:
            return sum(1 for j in self._jobs.values() if j.state == "queued" and j.created < job.created)

    def counts(self) -> dict[str, int]:
        jobs = list(self._jobs.values())
        return {s: sum(1 for j in jobs if j.state == s) for s in STATES}

    def sweep(self, now: float | None = None) -> int:
        """Remove finished jobs older than ``keep_seconds`` and their folders; returns how many."""
        now = time.time() if now is None else now
        with self._lock:
            old = [j for j in self._jobs.values() if j.finished is not None and now - j.finished > self.keep_seconds]
            for j in old:
                del self._jobs[j.id]
        for j in old:
            shutil.rmtree(j.folder, ignore_errors=True)
        return len(old)

    def close(self, timeout: float = 5.0) -> None:
        """Stop the workers after their current job."""
        self._stop.set()
        for _ in self._threads:
            self._waiting.put(None)
        for t in self._threads:
            t.join(timeout)

    # ------------------------------------------------------------------ threads
    def _worker(self) -> None:
        while not self._stop.is_set():
            job = self._waiting.get()
            if job is None:
                return
            job.state, job.stage = "running", "starting"
            try:
                self.work(job)
                job.state, job.stage, job.progress = "done", "done", 1.0
            except TroupeError as exc:  # the page shows the message without the server's folders
                job.state, job.error = "failed", str(exc).replace(f"{job.folder}{os.sep}", "")
            except Exception as exc:  # noqa: BLE001 - a bug in one job must not stop the server
                log.error("job %s failed:\n%s", job.id, traceback.format_exc())
                job.state, job.error = "failed", f"internal error ({type(exc).__name__}); see the server's log"
            finally:
                job.finished = time.time()

    def _janitor(self, every: float) -> None:
        while not self._stop.wait(every):
            self.sweep()
