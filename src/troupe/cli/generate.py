"""``troupe generate``: music -> a group dance for any number of dancers, written as a choreography
(.npz), a video with the music (.mp4), a browser viewer (.html) or an export (.glb, .bvh); ``troupe demo``."""

from __future__ import annotations

import argparse
import logging
import time
from pathlib import Path

from troupe.cli.main import number, positive_int, seconds, seed, whole_number

log = logging.getLogger(__name__)

#: What ``troupe generate --out`` writes, by the file's suffix.
OUT_KINDS: dict[str, str] = {".npz": "choreography", ".mp4": "video with the music", ".html": "viewer",
                             ".glb": "glTF", ".bvh": "BVH, one file per dancer"}


def output_files(out: str | Path, dancers: int, keep_npz: bool = False) -> list[Path]:
    """Every file that :func:`write_dance` writes for ``out`` (checked by :func:`check_outputs` before the dance
    is made)."""
    out = Path(out)
    files = [out]
    if out.suffix.lower() == ".bvh":
        from troupe.outputs.export.bvh import dancer_paths

        files = dancer_paths(out, dancers)
    if keep_npz and out.suffix.lower() != ".npz":
        files.append(out.with_suffix(".npz"))
    return files


def check_outputs(out: str | Path, dancers: int, keep_npz: bool = False, overwrite: bool = False) -> None:
    """Refuse, before any work, an ``out`` whose suffix is none of :data:`OUT_KINDS` or any of whose
    :func:`output_files` cannot be written (:func:`troupe.fileio.check_output_path`)."""
    from troupe.fileio import check_output_path

    check_output_path(out, overwrite=True, suffixes=tuple(OUT_KINDS))  # the suffix first: it names the files
    for path in output_files(out, dancers, keep_npz):
        check_output_path(path, overwrite=overwrite)


def write_dance(dance, out: str | Path, music: Path | None, *, keep_npz: bool = False, overwrite: bool = False,
                progress: bool = True, title: str | None = None, camera: str = "auto") -> list[Path]:
    """Write ``dance`` (a Choreography) as ``out``'s suffix says (:data:`OUT_KINDS`), and with ``keep_npz``
    the choreography .npz beside it (same stem); returns the files written. The one writer of
    ``troupe generate`` and ``troupe demo``."""
    out = Path(out)
    suffix = out.suffix.lower()
    written = []
    if suffix == ".npz" or keep_npz:
        npz = out if suffix == ".npz" else out.with_suffix(".npz")
        log.info("writing %s", npz)
        written.append(dance.save(npz, overwrite=overwrite))
    if suffix == ".mp4":
        from troupe.outputs.render import render_video

        log.info("writing %s (%s)", out, OUT_KINDS[suffix])
        written.append(render_video(dance.joints, out, fps=dance.fps, music_path=music, progress=progress,
                                    overwrite=overwrite, title=title, camera=camera))
    elif suffix == ".html":
        from troupe.outputs.viewer import write_viewer

        log.info("writing %s (%s)", out, OUT_KINDS[suffix])
        written.append(write_viewer(dance.joints, out, dance.fps, music, title=title or out.stem,
                                    overwrite=overwrite))
    elif suffix in (".glb", ".bvh"):
        from troupe.outputs.export import export

        log.info("writing %s (%s)", out, OUT_KINDS[suffix])
        written += export(dance, "gltf" if suffix == ".glb" else "bvh", out, overwrite=overwrite)
    return written


def generate_options(args: argparse.Namespace):
    """The :class:`~troupe.generate.options.GenerateOptions` of ``troupe generate``'s flags (checked: a bad value
    or combination raises TroupeError before any file is read)."""
    from troupe.generate.options import GenerateOptions

    return GenerateOptions(seed=args.seed, duration=args.duration, formation_name=args.formation, batch=args.batch,
                           progress=not args.quiet, max_dancers=args.max_dancers, max_seconds=args.max_seconds,
                           foot_lock=not args.no_foot_lock, formations=args.formations, every=args.every,
                           precision=args.precision, beat_snap=not args.no_beat_snap, sway=not args.no_sway,
                           ground=not args.no_ground, steps=not args.no_steps, turns=not args.no_turns,
                           temperature=args.temperature, unison=args.unison, engine=args.engine,
                           database=args.database)


def cmd_generate(args: argparse.Namespace) -> None:
    from troupe.generate.options import check_dancers, check_database
    from troupe.start_positions import load_start_file

    opts = generate_options(args)  # every limit of the flags, in one wording, before any file is read
    check_dancers(args.dancers, opts.max_dancers)
    check_outputs(args.out, args.dancers, args.keep_npz, args.overwrite)  # fail before the long work, not after
    from troupe.music.audio import check_audio_path, check_music_file

    check_audio_path(args.music)
    if opts.database is not None:
        check_database(opts.database)
    start = load_start_file(args.start, args.dancers) if args.start else None
    keys = None
    if args.keyframes:
        from troupe.generate.keyframes import load_keyframes

        keys = load_keyframes(args.keyframes, args.dancers)
    opts = opts.replace(start=start, keyframes=keys)
    check_music_file(args.music, opts.duration, opts.max_seconds)  # not audio, too short, silent: before the model
    t0 = time.perf_counter()
    log.info("loading the model %s", Path(args.checkpoint).name if args.checkpoint else "(the shipped one)")
    from troupe.generate.generator import DanceGenerator

    gen = DanceGenerator.from_checkpoint(args.checkpoint)
    dance = gen.generate(args.music, dancers=args.dancers, options=opts)
    files = write_dance(dance, args.out, Path(args.music), keep_npz=args.keep_npz, overwrite=args.overwrite,
                        progress=not args.quiet, camera=args.camera)
    where = " and ".join(map(str, files)) if len(files) < 3 else f"{len(files)} files ({files[0]} ... {files[-1].name})"
    print(f"wrote {where}: {dance.num_dancers} dancers, {dance.duration_s:.1f} s "
          f"({time.perf_counter() - t0:.1f} s)")


def cmd_demo(args: argparse.Namespace) -> None:
    from troupe.constants import MAX_MUSIC_SECONDS
    from troupe.errors import TroupeError
    from troupe.fileio import check_can_create, check_output_path
    from troupe.generate.options import GenerateOptions, check_dancers
    from troupe.synth import music_synth

    if args.duration > MAX_MUSIC_SECONDS:
        raise TroupeError(f"--duration must be at most {MAX_MUSIC_SECONDS:g} s, got {args.duration:g}")
    opts = GenerateOptions(seed=args.seed, engine=args.engine, progress=not args.quiet)
    check_dancers(args.dancers, opts.max_dancers, raise_with=None)
    out = Path(args.out_dir)
    song, video = out / "demo_song.wav", out / "demo.mp4"
    check_can_create(song, parents=True)  # the folder is made if missing: its nearest existing parent takes files
    if out.is_dir():
        for path in (song, *output_files(video, args.dancers, keep_npz=True)):
            check_output_path(path, overwrite=args.overwrite)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    try:
        track = music_synth.synthesize(args.style, args.duration, seed=args.seed)
    except ValueError as exc:
        raise TroupeError(str(exc)) from None
    music_synth.write_wav(track, song)
    print(f"built-in track: {track.style}, {track.tempo_bpm:.0f} BPM, {args.duration:g} s -> {song}")
    log.info("loading the model %s", Path(args.checkpoint).name if args.checkpoint else "(the shipped one)")
    from troupe.generate.generator import DanceGenerator

    dance = DanceGenerator.from_checkpoint(args.checkpoint).generate(song, dancers=args.dancers, options=opts)
    write_dance(dance, video, song, keep_npz=True, overwrite=args.overwrite, progress=not args.quiet,
                title=f"troupe: {args.dancers} dancers, {track.style}", camera=args.camera)
    print(f"wrote {video} and {video.with_suffix('.npz')} in {time.perf_counter() - t0:.0f} s")


def _formation_list(text: str) -> list[str]:
    from troupe.start_positions import FORMATIONS

    names = [t.strip() for t in text.split(",") if t.strip()]
    bad = [t for t in names if t not in FORMATIONS]
    if not names or bad:
        raise argparse.ArgumentTypeError(f"expected names from {', '.join(FORMATIONS)} separated by commas, "
                                         f"got {text!r}")
    return names


def _every(text: str) -> float | str:
    return "sections" if text == "sections" else seconds(text)


def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe generate`` and ``troupe demo``."""
    from troupe.constants import (
        DECODE_BATCH,
        DEFAULT_UNISON,
        FORMATION_EVERY_S,
        MAX_DANCERS,
        MAX_MUSIC_SECONDS,
        MAX_SEED,
        MAX_SHIFT_S,
        MAX_TEMPERATURE,
        SECTION_S,
    )
    from troupe.generate.options import ENGINE_HELP, ENGINES
    from troupe.generate.precision import PRECISIONS, precision_help
    from troupe.outputs.camera import CAMERA_HELP, CAMERA_NAMES
    from troupe.start_positions import CROWD_DANCERS, FORMATIONS

    engine_help = (f"how each dancer's motion is made: {'; '.join(f'{k} = {v}' for k, v in ENGINE_HELP.items())} "
                   f"(default {ENGINES[0]})")

    p = sub.add_parser("generate", help="generate a group dance for a music file")
    p.add_argument("music", metavar="MUSIC", help="audio file (wav, mp3, ogg, flac)")
    p.add_argument("--dancers", type=whole_number, required=True,
                   help=f"number of dancers, 1 to --max-dancers (default {MAX_DANCERS})")
    p.add_argument("--out", required=True, metavar="OUT.{npz,mp4,html,glb,bvh}",
                   help="what to write, by its suffix: .npz the choreography (what render, view, export and evaluate "
                        "read); .mp4 a video with the music; .html a page that plays it in 3D with the music; .glb "
                        "glTF; .bvh one BVH file per dancer (OUT_00.bvh, ...)")
    p.add_argument("--camera", default="auto", choices=CAMERA_NAMES, help=f"with .mp4: the camera; {CAMERA_HELP}")
    p.add_argument("--keep-npz", action="store_true",
                   help="with .mp4, .html, .glb or .bvh: also write the choreography .npz beside it (same stem)")
    p.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    p.add_argument("--seed", type=seed, default=0,
                   help=f"random seed, 0 to {MAX_SEED}; the same seed gives the same dance")
    p.add_argument("--duration", type=seconds, help="seconds of music to dance to (default: all)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--formation", choices=FORMATIONS,
                       help=f"start formation (default: up to {CROWD_DANCERS} dancers sampled from the training data's "
                            "start positions, a crowd in staggered rows beyond; rows: that crowd)")
    where.add_argument("--start", metavar="FILE.json", help="start positions: a JSON list of [x, z] metres")
    where.add_argument("--keyframes", metavar="FILE.json",
                       help='positions over time: {"keyframes": [{"time": s, "positions": [[x, z], ...]}, ...]}')
    where.add_argument("--formations", type=_formation_list, metavar="NAME,NAME,...",
                       help=f"named formations in turn ({', '.join(FORMATIONS)}), changing --every")
    p.add_argument("--every", type=_every, metavar="SECONDS|sections",
                   help=f"with --formations only: change every SECONDS (default {FORMATION_EVERY_S:g}; under the "
                        f"dance's length) or on the music's section changes (about one per {SECTION_S:g} s, none in "
                        f"a dance under {1.5 * SECTION_S:g} s); the change times are shown as the dance is made")
    p.add_argument("--no-foot-lock", action="store_true", help="leave sliding feet as the model made them")
    p.add_argument("--no-beat-snap", action="store_true",
                   help=f"keep the model's timing (default: each dancer is re-timed, by at most {MAX_SHIFT_S:g} s, so that "
                        "its slowest moments fall on the music's beats; --engine neural only: match's clips keep "
                        "their own timing, chosen for the beat)")
    p.add_argument("--no-sway", action="store_true",
                   help="root paths and heights from the global motion predictor alone (default: plus the fast "
                        "part of the decoder's own root motion, its steps, weight shifts and bounce); --engine neural "
                        "only")
    p.add_argument("--no-ground", action="store_true",
                   help="leave the root height as generated (default: the pelvis stands on the feet in contact, "
                        "the lowest foot joint of a planted leg on the floor; jumps keep their arc)")
    p.add_argument("--no-steps", action="store_true",
                   help="hold the feet as they are while a dancer travels or turns (default: its feet step along its "
                        "path and round its turns on the music's beats, so travel is walked, not glided); --engine "
                        "neural only")
    p.add_argument("--no-turns", action="store_true",
                   help="keep the decoder's own heading (default, with a checkpoint that has a turn plan: the "
                        "dancers turn along headings drawn phrase by phrase from the turns of its training data); "
                        "--engine neural only")
    p.add_argument("--temperature", type=number, default=1.0, metavar="T",
                   help=f"spread of the dancers' sampled styles around the music's mean dance, as a multiple of "
                        f"the model's own (default 1; 0: every dancer the mean dance; above 1, at most "
                        f"{MAX_TEMPERATURE:g}: more varied)")
    p.add_argument("--unison", type=number, default=DEFAULT_UNISON, metavar="U",
                   help=f"how much of their sampled style the dancers share: the correlation between two "
                        f"dancers' draws (default {DEFAULT_UNISON:g}: independent dancers, the paper's sampling; "
                        f"0.9: as alike as the training groups; 1: the whole group one style)")
    p.add_argument("--engine", choices=ENGINES, default=ENGINES[0], help=engine_help)
    p.add_argument("--database", metavar="DB.npz",
                   help="with --engine match: the motion database to search (default: the shipped one)")
    p.add_argument("--precision", choices=PRECISIONS, default="auto", help=precision_help())
    p.add_argument("--batch", type=positive_int, default=DECODE_BATCH,
                   help=f"dancers decoded at once (default {DECODE_BATCH}; more uses more memory)")
    p.add_argument("--max-dancers", type=positive_int, default=MAX_DANCERS,
                   help=f"refuse more dancers than this (default {MAX_DANCERS})")
    p.add_argument("--max-seconds", type=seconds, default=MAX_MUSIC_SECONDS,
                   help=f"refuse music longer than this without --duration (default {MAX_MUSIC_SECONDS:g})")
    p.add_argument("--overwrite", action="store_true", help="replace an existing output file")
    p.add_argument("--quiet", action="store_true", help="no progress bars or stage messages")
    p.set_defaults(func=cmd_generate)

    from troupe.synth.music_synth import STYLES

    d = sub.add_parser("demo", help="built-in track -> generated group dance -> video with the music")
    d.add_argument("--out-dir", default="out", help="folder for demo_song.wav, demo.npz, demo.mp4 (default out)")
    d.add_argument("--dancers", type=whole_number, default=8, help="number of dancers (default 8)")
    d.add_argument("--duration", type=seconds, default=20.0, help="seconds of music (default 20)")
    d.add_argument("--style", default="house", choices=STYLES, help="style of the built-in track (default house)")
    d.add_argument("--seed", type=seed, default=0, help=f"random seed, 0 to {MAX_SEED} (default 0)")
    d.add_argument("--checkpoint", help="model checkpoint (default: the shipped model)")
    d.add_argument("--engine", choices=ENGINES, default=ENGINES[0], help=engine_help)
    d.add_argument("--camera", default="auto", choices=CAMERA_NAMES, help=f"the video's camera: {CAMERA_HELP}")
    d.add_argument("--overwrite", action="store_true", help="replace the demo's earlier outputs")
    d.add_argument("--quiet", action="store_true", help="no progress bars")
    d.set_defaults(func=cmd_demo)
