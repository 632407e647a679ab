"""Load test of ``troupe serve``: 20 generate requests at once on loopback.

Starts the real server as a subprocess (``troupe serve`` with the shipped model), sends
``--requests`` multipart POSTs at the same moment, then follows every accepted job to its
end. Reports how many were accepted, refused (HTTP 503 with a message), finished, failed
and lost (accepted but never finished: must be 0), the wall time, and the server's
resident memory at idle and at its peak (VmHWM from /proc), for a short queue (requests
refused) and a long one (all queued):

    python benchmarks/serve_load.py --out benchmarks/results/serve_load.json
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
import urllib.error
import urllib.request
import uuid
from concurrent.futures import ThreadPoolExecutor

from troupe.generate.bench import machine_info, write_json


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def post(url: str, fields: dict) -> tuple[int, dict, float]:
    boundary = uuid.uuid4().hex
    body = b"".join(f'--{boundary}\r\nContent-Disposition: form-data; name="{k}"\r\n\r\n{v}\r\n'.encode()
                    for k, v in fields.items()) + f"--{boundary}--\r\n".encode()
    req = urllib.request.Request(url, data=body, headers={"Content-Type": f"multipart/form-data; boundary={boundary}"})
    t0 = time.perf_counter()
    try:
        with urllib.request.urlopen(req, timeout=120) as r:
            return r.status, json.loads(r.read()), time.perf_counter() - t0
    except urllib.error.HTTPError as err:
        return err.code, json.loads(err.read()), time.perf_counter() - t0


def get(url: str) -> dict:
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def memory_kb(pid: int) -> dict[str, int]:
    with open(f"/proc/{pid}/status") as fh:
        rows = dict(line.split(":", 1) for line in fh if ":" in line)
    return {k: int(rows[k].split()[0]) for k in ("VmRSS", "VmHWM")}


def run(requests: int, queue: int, dancers: int, seconds: float) -> dict:
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    with tempfile.TemporaryDirectory(prefix="troupe-load-") as folder:
        proc = subprocess.Popen([sys.executable, "-m", "troupe", "serve", "--port", str(port), "--queue", str(queue),
                                 "--workers", "1", "--folder", folder], stdout=subprocess.DEVNULL,
                                stderr=subprocess.PIPE, text=True)
        try:
            deadline = time.time() + 120
            while True:
                try:
                    get(base + "/api/health")
                    break
                except OSError:
                    if time.time() > deadline or proc.poll() is not None:
                        raise RuntimeError(f"server did not start: {proc.stderr.read() if proc.poll() else ''}")
                    time.sleep(0.2)
            idle = memory_kb(proc.pid)
            fields = {"builtin": "house", "dancers": dancers, "duration": seconds}
            t0 = time.perf_counter()
            with ThreadPoolExecutor(requests) as pool:
                answers = list(pool.map(lambda i: post(base + "/api/jobs", {**fields, "seed": i}), range(requests)))
            accepted = [body["id"] for status, body, _ in answers if status == 202]
            refused = [body["error"] for status, body, _ in answers if status == 503]
            other = [(status, body) for status, body, _ in answers if status not in (202, 503)]
            states, peak_rss = {}, 0
            while len(states) < len(accepted) and time.perf_counter() - t0 < 1800:
                for job_id in accepted:
                    if job_id not in states:
                        job = get(f"{base}/api/jobs/{job_id}")
                        if job["state"] in ("done", "failed"):
                            states[job_id] = job["state"]
                peak_rss = max(peak_rss, memory_kb(proc.pid)["VmRSS"])
                time.sleep(0.25)
            wall = time.perf_counter() - t0
            mem = memory_kb(proc.pid)
        finally:
            proc.terminate()
            proc.wait(30)
    done = sum(1 for s in states.values() if s == "done")
    return {"requests": requests, "queue": queue, "workers": 1, "dancers": dancers, "seconds_of_music": seconds,
            "accepted": len(accepted), "refused": len(refused), "other_status": other,
            "refusal_message": refused[0] if refused else None, "done": done,
            "failed": sum(1 for s in states.values() if s == "failed"), "lost": len(accepted) - len(states),
            "max_answer_s": round(max(t for *_, t in answers), 3), "wall_s": round(wall, 1),
            "s_per_job": round(wall / max(1, done), 2), "idle_rss_mb": round(idle["VmRSS"] / 1024, 1),
            "peak_rss_mb": round(max(mem["VmHWM"], peak_rss) / 1024, 1)}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--requests", type=int, default=20)
    parser.add_argument("--dancers", type=int, default=4)
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--out", default="benchmarks/results/serve_load.json")
    args = parser.parse_args()
    runs = []
    for queue in (8, args.requests):
        result = run(args.requests, queue, args.dancers, args.seconds)
        print(json.dumps(result))
        runs.append(result)
    write_json(args.out, {"benchmark": "serve_load", "machine": machine_info(), "runs": runs,
                          "cpu_count": os.cpu_count()})


if __name__ == "__main__":
    main()
