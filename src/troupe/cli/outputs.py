"""``troupe render | export | view | plot``: outputs people watch and use.

Every command that takes a dance accepts the same INPUT: a choreography ``.npz``
(:mod:`troupe.outputs.choreography`), an AIOZ-GDance motion ``.pkl`` (its music is looked up
in the dataset's ``music/`` folder), or a whole dataset folder (``--sequence NAME``,
or the first sequence of ``--split``).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from troupe.cli.main import non_negative_float, seconds, whole_number
from troupe.errors import TroupeError


# ----------------------------------------------------------------------------- input
def load_dance(path: str | Path, sequence: str | None = None, split: str = "test"):
    """Resolve a dance INPUT -> (Choreography, its music Path or None, a display name)."""
    from troupe.data import gdance
    from troupe.outputs.choreography import Choreography

    path = Path(path)
    if not path.exists():
        raise TroupeError(f"{path} not found")
    if path.is_dir():
        name = sequence or gdance.read_split(path, split)[0]
        poses, trans, meta = gdance.read_motion(path / "motions_smpl" / f"{name}.pkl")
        music = gdance.find_music(path, name)
        return Choreography.from_smpl(poses, trans, int(meta.get("fps", 30)), music=music.name), music, name
    if sequence:
        raise TroupeError("--sequence applies only when INPUT is a dataset folder")
    if path.suffix == ".pkl":
        poses, trans, meta = gdance.read_motion(path)
        try:
            music = gdance.find_music(path.parent.parent, path.stem)
        except TroupeError:
            music = None
        chor = Choreography.from_smpl(poses, trans, int(meta.get("fps", 30)), music=music.name if music else "")
        return chor, music, path.stem
    chor = Choreography.load(path)
    music = None
    if chor.meta.get("music"):
        for candidate in (Path(chor.meta["music"]), path.parent / Path(chor.meta["music"]).name):
            if candidate.is_file():
                music = candidate
                break
    return chor, music, path.stem


def _music_choice(args: argparse.Namespace, default: Path | None) -> Path | None:
    if getattr(args, "no_music", False):
        return None
    return Path(args.music) if args.music else default


def load_window(args: argparse.Namespace):
    """The dance INPUT (:func:`load_dance`) cut to the window ``--from`` and ``--duration`` pick,
    [from, from + duration), in whole frames -> (Choreography, music Path or None, display name, the
    window's start in seconds: where its frame 0 is in the music)."""
    chor, music, name = load_dance(args.input, args.sequence, args.split)
    start = int(round(args.start * chor.fps))  # the frame nearest --from: frame k is shown at k / fps s
    if start >= chor.num_frames:
        last = chor.num_frames - 1
        raise TroupeError(f"--from {args.start:g} s is after the dance's last frame ({last / chor.fps:.3f} s; --from "
                          f"picks the nearest of its {chor.num_frames} frames at {chor.fps} fps); give at most "
                          f"{math.floor(last / chor.fps * 100) / 100:g}")
    stop = start + max(1, int(round(args.duration * chor.fps))) if args.duration else chor.num_frames
    if start > 0 or stop < chor.num_frames:
        window = slice(start, stop)
        chor = type(chor)(chor.smpl_poses[:, window], chor.root_trans[:, window], chor.joints[:, window],
                          chor.fps, chor.meta)
    return chor, music, name, start / chor.fps


def _add_input(p: argparse.ArgumentParser) -> None:
    """INPUT, the sequence to take from a dataset, and the window ``--from`` / ``--duration``."""
    p.add_argument("input", metavar="INPUT",
                   help="a choreography .npz, an AIOZ-GDance motion .pkl, or a dataset folder")
    p.add_argument("--sequence", help="with a dataset folder: the sequence to use (default: first of --split)")
    p.add_argument("--split", default="test", choices=("train", "val", "test"),
                   help="with a dataset folder: the split whose first sequence is used (default test)")
    p.add_argument("--from", dest="start", type=non_negative_float, default=0.0, metavar="SECONDS",
                   help="start this far into the dance, the music cut to match (default 0)")
    p.add_argument("--duration", type=seconds, metavar="SECONDS",
                   help="only SECONDS of the dance from --from (default: to its end)")


# ----------------------------------------------------------------------------- render / view
def cmd_render(args: argparse.Namespace) -> None:
    from troupe.fileio import check_output_path
    from troupe.outputs.formats import VIDEO_SUFFIXES, check_video_size

    check_output_path(args.out, args.overwrite, suffixes=VIDEO_SUFFIXES)  # before the dance is read
    check_video_size(args.width, args.height)
    from troupe.outputs.render import render_video
    chor, music, _, start = load_window(args)
    joints = chor.joints
    music = _music_choice(args, music)
    out = render_video(joints, args.out, fps=chor.fps, music_path=music, camera=args.camera, width=args.width,
                       height=args.height, title=args.title, progress=not args.quiet, overwrite=args.overwrite,
                       music_start=start, numbers=args.numbers)
    print(f"wrote {out} ({joints.shape[0]} dancers, {joints.shape[1] / chor.fps:.1f} s, "
          f"{'music ' + music.name if music else 'no music'})")


def cmd_view(args: argparse.Namespace) -> None:
    from troupe.fileio import check_output_path
    from troupe.outputs.formats import PAGE_SUFFIXES

    check_output_path(args.out, args.overwrite, suffixes=PAGE_SUFFIXES)  # before the dance is read
    from troupe.outputs.viewer import write_viewer
    chor, music, name, start = load_window(args)
    joints = chor.joints
    music = _music_choice(args, music)
    out = write_viewer(joints, args.out, chor.fps, music, title=args.title or name, overwrite=args.overwrite,
                       music_start=start)
    print(f"wrote {out} ({joints.shape[0]} dancers, {joints.shape[1] / chor.fps:.1f} s, "
          f"{out.stat().st_size / 1e6:.1f} MB, {'music ' + music.name if music else 'no music'})")


# ----------------------------------------------------------------------------- export
def cmd_export(args: argparse.Namespace) -> None:
    from troupe.outputs.export import check_export_path, export

    check_export_path(args.format, args.out, one_file=args.one_file, overwrite=args.overwrite)
    chor, _, _, _ = load_window(args)
    paths = export(chor, args.format, args.out, overwrite=args.overwrite, one_file=args.one_file,
                   units=args.units or "cm")
    where = paths[0] if len(paths) == 1 else f"{len(paths)} files ({paths[0]} ... {paths[-1].name})"
    print(f"wrote {where}: {chor.num_dancers} dancers, {chor.num_frames} frames at {chor.fps} fps")


# ----------------------------------------------------------------------------- plots
def _dataset_phase(root: Path):
    """FFT phase features of every dancer's body joint angles in a dataset folder, labelled by sequence."""
    from troupe.data import gdance
    from troupe.outputs.plots import fft_phase_features

    files = sorted((root / "motions_smpl").glob("*.pkl"))
    if not files:
        raise TroupeError(f"{root} has no motions_smpl/*.pkl; is it a dataset in the AIOZ-GDance layout?")
    signals, labels = [], []
    for file in files:
        poses, _, _ = gdance.read_motion(file)
        for dancer in poses:
            signals.append(dancer[:, 3:])  # body joints' axis-angle, without the global orientation
            labels.append(file.stem)
    return fft_phase_features(signals), labels


def _model_phase(root: Path, checkpoint: str, split: str):
    """The model's own phase manifold: posterior phase features (A sin 2pi(Ft - S), A cos ...) of every
    dancer of a dataset split, window after window, labelled by sequence (the paper's Fig. 2)."""
    import numpy as np
    import torch

    from troupe.data import gdance
    from troupe.model.pdvae import canonicalize
    from troupe.model.phase import phase_features
    from troupe.train.checkpoint import load_checkpoint

    model, cfg, _ = load_checkpoint(checkpoint)
    w = cfg.model.window
    features, labels = [], []
    for seq in gdance.load_split(root, split, min_frames=w, progress=False):
        per_window = []
        for s in range(0, seq.num_frames - w + 1, w):
            motion = model.layout.pack(torch.from_numpy(seq.smpl_poses[:, s:s + w]),
                                       torch.from_numpy(seq.root_trans[:, s:s + w]))[None]
            music = torch.from_numpy(seq.music.features[s:s + w])[None]
            with torch.no_grad():
                z = model.encoder(model.motion_norm.normalize(canonicalize(motion, model.layout)),
                                  model.embed_music(music))
                per_window.append(phase_features(z, torch.arange(w))[0].flatten(-2).numpy())  # (n, w, 2d)
        for dancer in np.concatenate(per_window, axis=1):
            features.append(dancer)
            labels.append(seq.name)
    if not features:
        raise TroupeError(f"no sequence of the {split} split of {root} is as long as the model's window ({w} frames)")
    return features, labels


def _check_image(args: argparse.Namespace) -> None:
    """Refuse a plot's ``--out`` before the figure's work (a model's phase features can take minutes)."""
    from troupe.fileio import check_output_path
    from troupe.outputs.formats import IMAGE_SUFFIXES

    check_output_path(args.out, args.overwrite, suffixes=IMAGE_SUFFIXES)


def cmd_plot_phase(args: argparse.Namespace) -> None:
    from troupe.outputs import plots

    _check_image(args)
    path = Path(args.input)
    if path.is_dir() and args.checkpoint:
        features, groups = _model_phase(path, args.checkpoint, args.split)
        title = args.title or "Phase manifold (the model's posterior phase features)"
    elif args.checkpoint:
        raise TroupeError("--checkpoint needs a dataset folder as INPUT")
    elif path.is_dir():
        features, groups = _dataset_phase(path)
        title = args.title or "Phase manifold (FFT phase features of joint angles)"
    else:
        features, groups = plots.read_phase_file(path)
        title = args.title or "Phase manifold"
    out = plots.save_png(plots.phase_manifold_figure(features, groups, title), args.out, args.overwrite)
    print(f"wrote {out}")


def cmd_plot_curves(args: argparse.Namespace) -> None:
    from troupe.outputs import plots

    _check_image(args)
    metrics = plots.read_metrics(args.run_dir)
    fig = plots.training_curves_figure(metrics, args.metrics, args.log_y, args.title)
    print(f"wrote {plots.save_png(fig, args.out, args.overwrite)} ({len(args.metrics or metrics)} metrics)")


def cmd_plot_beats(args: argparse.Namespace) -> None:
    _check_image(args)
    from troupe.generate.keyframes import section_times
    from troupe.music.feature_cache import cached_music_features
    from troupe.outputs import plots

    chor, music, name, start = load_window(args)
    music = Path(args.music) if args.music else music
    if music is None:
        raise TroupeError("no music known for this dance; pass --music")
    if not music.is_file():
        raise TroupeError(f"music file {music} not found")
    joints = chor.joints
    if args.dancer is not None:
        if not 0 <= args.dancer < chor.num_dancers:
            raise TroupeError(f"--dancer must be in 0..{chor.num_dancers - 1}, got {args.dancer}")
        joints = joints[args.dancer : args.dancer + 1]
    first = int(round(start * chor.fps))  # the window's beats, counted from its first frame
    feats = cached_music_features(music, fps=chor.fps)
    beats = feats.beat_frames - first
    # the sections --every sections finds for the whole dance (from the music's start), not for the window
    whole = load_dance(args.input, args.sequence, args.split)[0] if start or args.duration else chor
    sections = section_times(feats.features[:whole.num_frames], chor.fps)[1:]
    fig = plots.beat_alignment_figure(joints, chor.fps, beats, args.title, start_s=start, sections=sections)
    print(f"wrote {plots.save_png(fig, args.out, args.overwrite)} ({name}, {joints.shape[0]} dancers)")


# ----------------------------------------------------------------------------- parser
def register(sub: argparse._SubParsersAction) -> None:
    """Add ``troupe render``, ``export``, ``view`` and ``plot``."""
    from troupe.constants import MAX_VIDEO_SIDE
    from troupe.outputs.camera import CAMERA_HELP, CAMERA_NAMES
    from troupe.outputs.export import FORMATS

    render = sub.add_parser("render", help="render a dance to an .mp4 video with its music")
    _add_input(render)
    render.add_argument("--out", required=True, metavar="OUT.mp4",
                        help="video file to write: .mp4 (H.264 with the music as AAC); other suffixes are refused")
    render.add_argument("--music", help="audio to mux in (default: the dance's own music, if known)")
    render.add_argument("--no-music", action="store_true", help="write a silent video")
    render.add_argument("--camera", default="auto", choices=CAMERA_NAMES, help=CAMERA_HELP)
    render.add_argument("--width", type=whole_number, default=960,
                        help=f"pixels, even, 16 to {MAX_VIDEO_SIDE} (default 960)")
    render.add_argument("--height", type=whole_number, default=540,
                        help=f"pixels, even, 16 to {MAX_VIDEO_SIDE} (default 540)")
    render.add_argument("--title", help="text in the top-left corner")
    render.add_argument("--numbers", action="store_true", help="write each dancer's index (0, 1, ...) above its head")
    render.add_argument("--overwrite", action="store_true", help="replace an existing video")
    render.add_argument("--quiet", action="store_true", help="no progress bar")
    render.set_defaults(func=cmd_render)

    export = sub.add_parser("export", help="export a dance as BVH, glTF (.glb) or an AIOZ-GDance pickle")
    _add_input(export)
    export.add_argument("--format", required=True, choices=FORMATS, help="bvh, gltf (.glb) or gdance (.pkl)")
    export.add_argument("--out", required=True,
                        help="bvh: a folder, NAME.bvh (-> NAME_00.bvh, ...) or a pattern with {i}; with "
                             "--one-file the .bvh file; gltf: FILE.glb; gdance: FILE.pkl")
    export.add_argument("--one-file", action="store_true", help="bvh: all dancers in one file, one hierarchy (ROOT group)")
    export.add_argument("--units", choices=("cm", "m"), help="bvh: length unit (default cm)")
    export.add_argument("--overwrite", action="store_true", help="replace existing files")
    export.set_defaults(func=cmd_export)

    view = sub.add_parser("view", help="write a self-contained HTML page that plays the dance in 3D with its music")
    _add_input(view)
    view.add_argument("--out", required=True, help="page to write (.html)")
    view.add_argument("--music", help="audio to embed (default: the dance's own music, if known)")
    view.add_argument("--no-music", action="store_true", help="no audio; the page keeps its own clock")
    view.add_argument("--title", help="heading of the page (default: the input's name)")
    view.add_argument("--overwrite", action="store_true", help="replace an existing page")
    view.set_defaults(func=cmd_view)

    plot = sub.add_parser("plot", help="figures: phase manifold, training curves, beat alignment")
    plot_sub = plot.add_subparsers(dest="plot_command", required=True, metavar="PLOT")
    phase = plot_sub.add_parser("phase", help="the phase manifold: a 2D PCA of phase features coloured by group")
    phase.add_argument("input", metavar="INPUT",
                       help="an .npz with 'phase' (groups, dancers, frames, channels) or 'phase_0', 'phase_1', ... "
                            "(frames, channels) plus 'groups'; or a dataset folder (FFT phase features of its "
                            "joint angles, or with --checkpoint the model's own phase features)")
    phase.add_argument("--checkpoint", help="with a dataset folder: plot this model's posterior phase features")
    phase.add_argument("--split", default="test", choices=("train", "val", "test"),
                       help="with --checkpoint: the dataset split (default test)")
    curves = plot_sub.add_parser("curves", help="training curves from a run folder's metrics.csv files")
    curves.add_argument("run_dir", metavar="RUN_DIR", help="folder searched for **/metrics.csv (Lightning CSVLogger)")
    curves.add_argument("--metrics", nargs="+", metavar="NAME", help="columns to plot (default: all)")
    curves.add_argument("--log-y", action="store_true", help="logarithmic value axis (for positive metrics)")
    beats = plot_sub.add_parser("beats", help="joint speed with motion beats against the music's beats and "
                                             "section changes")
    _add_input(beats)
    beats.add_argument("--music", help="the music (default: the dance's own, if known)")
    beats.add_argument("--dancer", type=int, help="one dancer's index (default: the mean over all dancers)")
    for p, func in ((phase, cmd_plot_phase), (curves, cmd_plot_curves), (beats, cmd_plot_beats)):
        p.add_argument("--out", required=True, help="image to write (.png)")
        p.add_argument("--title", help="figure title")
        p.add_argument("--overwrite", action="store_true", help="replace an existing image")
        p.set_defaults(func=func)
