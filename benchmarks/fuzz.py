"""Fuzz run: random and damaged inputs into every reader of outside files, with a tally.

For each target, ``--cases`` inputs (random bytes behind a real format's magic number, valid
files cut short or with bytes replaced, valid containers with wrong shapes and NaN / inf)
go into the public reader. Each must give a result or one :class:`TroupeError` line; any
other exception is a crash and is listed. Writes the outcome counts, the distinct error
messages (numbers and paths masked), the slowest case and the peak memory as JSON:

    python benchmarks/fuzz.py --cases 300 --out benchmarks/results/fuzz.json
"""

from __future__ import annotations

import argparse
import io
import json
import pickle
import re
import resource
import tempfile
import time
import traceback
import zipfile
from collections import Counter
from pathlib import Path

import numpy as np
import soundfile as sf

from troupe import skeleton
from troupe.data import bvh as bvh_reader
from troupe.data import gdance, retargeting
from troupe.data.aistpp import read_aist_motion
from troupe.errors import TroupeError
from troupe.generate.bench import machine_info, write_json
from troupe.music import audio
from troupe.outputs.choreography import Choreography
from troupe.outputs.export.bvh import write_bvh
from troupe.start_positions import load_start_file
from troupe.train.checkpoint import load_checkpoint, shipped_checkpoint

MAGICS = [b"", b"RIFF", b"RIFF\x24\x00\x00\x00WAVEfmt ", b"ID3\x03\x00", b"\xff\xfb", b"OggS", b"fLaC",
          b"\x80\x04", b"\x80\x02}q\x00", b"PK\x03\x04", b"HIERARCHY\nROOT "]


def damaged(data: bytes, rng: np.random.Generator) -> bytes:
    """``data`` cut at a random point and/or with up to 8 random bytes replaced."""
    out = bytearray(data[: int(rng.integers(0, len(data) + 1))] if rng.random() < 0.5 else data)
    for _ in range(int(rng.integers(0, 9))):
        if out:
            out[int(rng.integers(len(out)))] = int(rng.integers(256))
    return bytes(out)


def random_bytes(rng: np.random.Generator) -> bytes:
    return MAGICS[int(rng.integers(len(MAGICS)))] + rng.bytes(int(rng.integers(0, 4096)))


def random_json(rng: np.random.Generator, depth: int = 0):
    kind = int(rng.integers(0, 7 if depth < 3 else 4))
    if kind == 0:
        return None
    if kind == 1:
        return float(rng.choice([np.nan, np.inf, -1e308, 0.5, 1e6]))
    if kind == 2:
        return int(rng.integers(-10, 10))
    if kind == 3:
        return "x" * int(rng.integers(0, 4))
    if kind == 4:  # a list of pairs, the right shape or nearly
        return [[float(rng.normal(0, 3)) for _ in range(int(rng.integers(1, 4)))] for _ in range(int(rng.integers(0, 6)))]
    if kind == 5:
        return [random_json(rng, depth + 1) for _ in range(int(rng.integers(0, 4)))]
    return {"k": random_json(rng, depth + 1)}


def wrong_shape_pickle(rng: np.random.Generator) -> bytes:
    shape = tuple(int(s) for s in rng.integers(0, 40, int(rng.integers(0, 4))))
    fill = float(rng.choice([np.nan, np.inf, 0.0, 1e38]))
    data = {"smpl_poses": np.full(shape, fill, np.float32),
            "root_trans": np.zeros(tuple(int(s) for s in rng.integers(0, 40, int(rng.integers(0, 4)))), np.float32)}
    return pickle.dumps(data if rng.random() < 0.8 else [data])


def wrong_npz(rng: np.random.Generator) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as zf:
        for name in ("smpl_poses", "root_trans", "joints", "fps"):
            if rng.random() < 0.85:
                arr = io.BytesIO()
                shape = tuple(int(s) for s in rng.integers(0, 6, int(rng.integers(0, 5))))
                np.save(arr, np.full(shape, float(rng.choice([np.nan, 1.0, 30.0, -3.0])), np.float32))
                zf.writestr(f"{name}.npy", arr.getvalue())
    return buf.getvalue()


def valid_files(folder: Path) -> dict[str, bytes]:
    """Valid inputs of each kind to damage: audio in four formats, pickles, a BVH, a choreography."""
    rng = np.random.default_rng(0)
    sr, wave = 22050, np.zeros(22050 * 2, np.float32)
    wave[:: sr // 2] = 0.9
    files = {}
    for suffix, fmt in ((".wav", "WAV"), (".flac", "FLAC"), (".ogg", "OGG"), (".mp3", "MP3")):
        sf.write(folder / f"v{suffix}", wave, sr, format=fmt)
        files[suffix] = (folder / f"v{suffix}").read_bytes()
    poses = rng.normal(0, 0.2, (2, 20, 72)).astype(np.float32)
    trans = np.tile(np.array([0, 0.95, 0], np.float32), (2, 20, 1))
    files["gdance"] = pickle.dumps({"smpl_poses": poses, "root_trans": trans})
    files["aist"] = pickle.dumps({"smpl_poses": poses[0].astype(np.float64), "smpl_trans": 90 * trans[0],
                                  "smpl_scaling": np.array([90.0])})
    chor = Choreography(poses, trans, skeleton.smpl_to_joints(poses, trans), 30, {})
    chor.save(folder / "v.npz")
    files["npz"] = (folder / "v.npz").read_bytes()
    write_bvh(Choreography(poses[:1], trans[:1], chor.joints[:1], 30, {}), folder / "v.bvh", one_file=True)
    files["bvh"] = (folder / "v.bvh").read_bytes()
    files["ckpt"] = shipped_checkpoint().read_bytes()
    return files


def targets(valid: dict[str, bytes]):
    """name -> (make input bytes from rng, file suffix, reader of a path)."""

    def bvh_read(p):
        parsed = bvh_reader.read_bvh(p)
        return retargeting.retarget(parsed)

    def pick(rng, kinds):
        return valid[kinds[int(rng.integers(len(kinds)))]]

    return {
        "audio: random bytes": (random_bytes, ".wav", audio.load_audio),
        "audio: damaged wav/flac/ogg/mp3": (lambda r: damaged(pick(r, [".wav", ".flac", ".ogg", ".mp3"]), r), ".mp3",
                                            audio.load_audio),
        "AIOZ-GDance pickle: random bytes": (random_bytes, ".pkl", gdance.read_motion),
        "AIOZ-GDance pickle: damaged": (lambda r: damaged(valid["gdance"], r), ".pkl", gdance.read_motion),
        "AIOZ-GDance pickle: wrong shapes, NaN, inf": (wrong_shape_pickle, ".pkl", gdance.read_motion),
        "AIST++ pickle: damaged": (lambda r: damaged(valid["aist"], r), ".pkl", read_aist_motion),
        "BVH: random bytes": (random_bytes, ".bvh", bvh_read),
        "BVH: damaged": (lambda r: damaged(valid["bvh"], r), ".bvh", bvh_read),
        "--start JSON: random JSON": (lambda r: json.dumps(random_json(r)).encode(), ".json", load_start_file),
        "--start JSON: random bytes": (random_bytes, ".json", load_start_file),
        "choreography .npz: damaged": (lambda r: damaged(valid["npz"], r), ".npz", Choreography.load),
        "choreography .npz: wrong arrays": (wrong_npz, ".npz", Choreography.load),
        "checkpoint: damaged": (lambda r: damaged(valid["ckpt"], r), ".ckpt", load_checkpoint),
    }


def mask(message: str, folder: str) -> str:
    return re.sub(r"\d+(\.\d+)?", "N", message.replace(folder, "<tmp>"))[:160]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cases", type=int, default=300, help="inputs per target")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="benchmarks/results/fuzz.json")
    args = parser.parse_args()
    results, t_all = {}, time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        valid = valid_files(folder)
        for t_index, (name, (make, suffix, read)) in enumerate(targets(valid).items()):
            rng = np.random.default_rng([args.seed, t_index])
            outcomes, errors, crashes, slowest = Counter(), Counter(), [], 0.0
            for case in range(args.cases):
                path = folder / f"case{suffix}"
                path.write_bytes(make(rng))
                t0 = time.perf_counter()
                try:
                    read(path)
                    outcomes["result"] += 1
                except TroupeError as err:
                    outcomes["one-line error"] += 1
                    errors[mask(str(err), str(folder))] += 1
                except Exception:  # noqa: BLE001 - a crash is what the fuzz run looks for
                    outcomes["crash"] += 1
                    crashes.append({"case": case, "error": traceback.format_exc(limit=3)[-600:]})
                slowest = max(slowest, time.perf_counter() - t0)
            results[name] = {"cases": args.cases, "outcomes": dict(outcomes), "slowest_case_s": round(slowest, 3),
                             "errors": dict(errors.most_common(12)), "crashes": crashes[:5]}
            print(f"{name:45s} {dict(outcomes)}  slowest {slowest:.2f} s")
    out = {"benchmark": "fuzz", "machine": machine_info(), "seed": args.seed, "targets": results,
           "crashes": sum(r["outcomes"].get("crash", 0) for r in results.values()),
           "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024,
           "wall_s": round(time.perf_counter() - t_all, 1)}
    write_json(args.out, out)
    print(f"crashes: {out['crashes']}; peak memory {out['peak_rss_mb']:.0f} MB; {out['wall_s']} s -> {args.out}")


if __name__ == "__main__":
    main()
