"""What one web job does: music -> dance -> video, BVH, glTF, .npz and the viewer page.

Every file goes into the job's own folder under a fixed name (see ``RESULTS`` in
:mod:`troupe.serve.app`); progress is reported to the job as it goes.
"""

from __future__ import annotations

import re

import numpy as np

from troupe.constants import DEFAULT_UNISON
from troupe.errors import TroupeError
from troupe.generate.options import ENGINES, GenerateOptions
from troupe.serve.jobs import Job

# Shares of the progress bar: generation, then the video, then the exports and the viewer.
_GENERATE, _RENDER = 0.45, 0.40


def server_option(flag: str) -> str:
    """How the page names a limit that only whoever runs the server can change: its ``troupe serve`` option."""
    return f"the server's {flag} option"


#: How the page names what a ``troupe generate`` flag sets: the label of its form field (page.html).
FIELD_LABELS = {"--dancers": "Dancers", "--seed": "Seed", "--temperature": "Variety", "--unison": "Together",
                "--formation": "Formation", "--duration": "Seconds", "--engine": "Engine",
                "--start": "Start positions", "--keyframes": "Keyframes"}
#: Limits that only whoever runs the server can raise (:func:`server_option`).
SERVER_LIMITS = ("--max-seconds", "--max-dancers")


def page_words(text: str) -> str:
    """``text`` (a TroupeError's message, written for the command line) with each flag named as the page
    names it: the label of its field, or for a limit, the ``troupe serve`` option that sets it."""
    def word(match: re.Match) -> str:
        flag = match.group(0)
        return server_option(flag) if flag in SERVER_LIMITS else FIELD_LABELS.get(flag, flag)

    return re.sub(r"--[a-z][a-z-]*", word, text)


def run_job(job: Job, gen, settings) -> None:
    """Run ``job`` with DanceGenerator ``gen`` under ``settings`` (a ServeSettings)."""
    from troupe.generate.keyframes import load_keyframes
    from troupe.outputs.export import export
    from troupe.outputs.render import render_video
    from troupe.outputs.viewer import write_viewer
    from troupe.synth import music_synth

    p, folder = job.params, job.folder
    if p.get("builtin"):
        job.update("making the built-in track", 0.01)
        seconds = p["duration"] or settings.default_seconds
        track = music_synth.synthesize(p["builtin"], seconds, seed=p["seed"])
        music = music_synth.write_wav(track, folder / "music.wav")
        job.info["song"] = f"built-in {track.style} track, {track.tempo_bpm:.0f} BPM"
    else:
        music = folder / p["music"]
    job.update("reading the music", 0.02)
    start = None if p.get("start") is None else np.asarray(p["start"], np.float32)
    keys = load_keyframes(folder / p["keyframes"], p["dancers"]) if p.get("keyframes") else None
    try:
        opts = GenerateOptions(seed=p["seed"], duration=p["duration"], temperature=p.get("temperature", 1.0),
                               unison=p.get("unison", DEFAULT_UNISON), formation_name=p.get("formation"),
                               start=start, keyframes=keys, max_dancers=settings.max_dancers,
                               max_seconds=settings.max_seconds, engine=p.get("engine", ENGINES[0]))
        dance = gen.generate(music, dancers=p["dancers"], options=opts,
                             on_progress=lambda f: job.update("generating the dance", 0.03 + (_GENERATE - 0.03) * f))
    except TroupeError as exc:  # name the user's file, not the server's copy; the page's fields, not flags
        raise TroupeError(page_words(str(exc).replace(str(music), job.info.get("song", "the song")))) from None
    job.info.update(dancers=dance.num_dancers, seconds=round(dance.duration_s, 2))
    dance.save(folder / "dance.npz")
    job.files["npz"] = "dance.npz"
    width, height = settings.video_size
    render_video(dance.joints, folder / "dance.mp4", fps=dance.fps, music_path=music, width=width, height=height,
                 progress=False, title=f"troupe: {dance.num_dancers} dancers",
                 on_progress=lambda f: job.update("rendering the video", _GENERATE + _RENDER * f))
    job.files["mp4"] = "dance.mp4"
    job.update("writing BVH and glTF", _GENERATE + _RENDER)
    export(dance, "bvh", folder / "dance.bvh", one_file=True, overwrite=True)
    job.files["bvh"] = "dance.bvh"
    export(dance, "gltf", folder / "dance.glb", overwrite=True)
    job.files["glb"] = "dance.glb"
    job.update("writing the viewer", 0.95)
    write_viewer(dance.joints, folder / "viewer.html", fps=dance.fps, music_path=music,
                 title=f"troupe: {dance.num_dancers} dancers")
    job.files["viewer"] = "viewer.html"
