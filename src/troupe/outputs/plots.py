"""Figures: the phase manifold, training curves, and the beat alignment of a dance.

Every figure is a matplotlib Agg ``Figure`` (no pyplot, no global state) saved as PNG
through :func:`troupe.fileio.atomic_path`.

Dimension legend: ``g`` groups, ``n`` dancers, ``t`` frames, ``c`` channels.
"""

from __future__ import annotations

import csv
import math
import os
import re
from pathlib import Path
from typing import Sequence

import matplotlib
import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from scipy.ndimage import gaussian_filter1d
from scipy.signal import argrelextrema

from troupe.errors import TroupeError
from troupe.fileio import atomic_path, check_output_path
from troupe.outputs.formats import IMAGE_SUFFIXES

_DPI = 110


def save_png(fig: Figure, out: str | os.PathLike, overwrite: bool = True) -> Path:
    """Save ``fig`` as PNG at ``out`` atomically; returns the path."""
    path = check_output_path(out, overwrite, suffixes=IMAGE_SUFFIXES)
    FigureCanvasAgg(fig)
    with atomic_path(path, overwrite) as tmp:
        fig.savefig(tmp, format="png", dpi=_DPI)
    return path


# ----------------------------------------------------------------------------- phase manifold
def fft_phase_features(signals: Sequence[np.ndarray], channels: int = 8, window: int = 61) -> list[np.ndarray]:
    """Phase features of motion signals by a sliding FFT: a stand-in for the learned
    phase channels of PDVAE's phase layer, computed from data alone.

    Every sequence (t_k, d) (e.g. a dancer's joint angles) is projected on the first
    ``channels`` principal components of all frames together; for each channel and
    frame, the ``window``-frame Hann-windowed FFT around the frame gives the dominant
    non-constant frequency's amplitude ``a`` and phase ``phi`` at the window centre,
    and the feature is ``(a sin phi, a cos phi)``, as in the periodic autoencoder's
    phase manifold (Starke et al. 2022). Returns one (t_k, 2 * channels) array per
    sequence, channel c in columns (2c, 2c + 1).
    """
    if not signals:
        raise TroupeError("no sequences to compute phase features from")
    arrays = [np.asarray(s, dtype=np.float64).reshape(len(s), -1) for s in signals]
    stacked = np.concatenate(arrays)
    mean = stacked.mean(0)
    _, _, vt = np.linalg.svd(stacked - mean, full_matrices=False)
    basis = vt[: min(channels, vt.shape[0])].T  # (d, c)
    half = window // 2
    taper = np.hanning(2 * half + 1)
    freqs = np.fft.rfftfreq(2 * half + 1)  # cycles per frame
    centre_shift = np.exp(-2j * np.pi * freqs * half)  # phase at the window centre, not its start
    out = []
    for arr in arrays:
        z = (arr - mean) @ basis  # (t, c)
        padded = np.pad(z, ((half, half), (0, 0)), mode="reflect" if len(z) > half else "edge")
        win = np.lib.stride_tricks.sliding_window_view(padded, 2 * half + 1, axis=0)  # (t, c, w)
        win = (win - win.mean(-1, keepdims=True)) * taper
        spec = np.fft.rfft(win, axis=-1) * np.conj(centre_shift)  # (t, c, f)
        k = 1 + np.argmax(np.abs(spec[..., 1:]), axis=-1)  # (t, c)
        peak = np.take_along_axis(spec, k[..., None], axis=-1)[..., 0]
        amp = 2 * np.abs(peak) / taper.sum()
        phi = np.angle(peak)
        out.append(np.stack((amp * np.sin(phi), amp * np.cos(phi)), axis=-1).reshape(len(z), -1))
    return out


def _pca_2d(x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows (m, c) -> their first two principal coordinates (m, 2) and the variance share (2,)."""
    centred = x - x.mean(0)
    _, s, vt = np.linalg.svd(centred, full_matrices=False)
    comps = vt[:2]
    if comps.shape[0] < 2:
        comps = np.vstack((comps, np.zeros((2 - comps.shape[0], x.shape[1]))))
    var = s ** 2
    share = var[:2] / max(var.sum(), 1e-12)
    return centred @ comps.T, np.pad(share, (0, 2 - len(share)))


def phase_manifold_figure(features: np.ndarray | Sequence[np.ndarray], groups: Sequence | None = None,
                          title: str = "Phase manifold", standardize: bool = True) -> Figure:
    """The phase manifold (the paper's Fig. 2): a 2D PCA of phase features, one point per
    frame and dancer, coloured by group.

    ``features``: an array (g, n, t, c) (groups x dancers x frames x channels; the group
    is the first index), or a list of (t_k, c) arrays with ``groups`` giving each one's
    group label. ``standardize`` scales every channel to unit variance over all frames
    first, so channels of small amplitude count as much as large ones.
    """
    if isinstance(features, np.ndarray) and features.ndim == 4:
        g, n = features.shape[:2]
        seqs = [features[i, j] for i in range(g) for j in range(n)]
        labels = [i for i in range(g) for _ in range(n)] if groups is None else [groups[i] for i in range(g)
                                                                                 for _ in range(n)]
    else:
        seqs = [np.asarray(f, dtype=np.float64) for f in features]
        if groups is None or len(groups) != len(seqs):
            raise TroupeError("give one group label per phase sequence")
        labels = list(groups)
    if not seqs or any(s.ndim != 2 or len(s) == 0 for s in seqs) or len({s.shape[1] for s in seqs}) != 1:
        raise TroupeError("phase features must be (frames, channels) sequences with the same channel count")
    stacked = np.concatenate(seqs)
    if not np.isfinite(stacked).all():
        raise TroupeError("phase features contain NaN or inf")
    if standardize:
        stacked = stacked / np.maximum(stacked.std(0), 1e-12)
    xy, share = _pca_2d(stacked)
    names = list(dict.fromkeys(labels))
    cmap = matplotlib.colormaps["tab10" if len(names) <= 10 else "tab20"]
    legend = len(names) <= 12
    fig = Figure(figsize=(8.6 if legend else 6.4, 5.6))
    ax = fig.add_subplot()
    rows = np.repeat(np.arange(len(seqs)), [len(s) for s in seqs])  # sequence of every point
    order = np.random.default_rng(0).permutation(len(xy))  # no group is painted over all others
    colour = np.array([cmap(names.index(labels[r]) % cmap.N) for r in range(len(seqs))])[rows]
    ax.scatter(xy[order, 0], xy[order, 1], s=3, c=colour[order], alpha=0.6, edgecolors="none", rasterized=True)
    scaled = "standardized " if standardize else ""
    ax.set_xlabel(f"PC 1 of {scaled}phase features ({100 * share[0]:.0f}% of variance)")
    ax.set_ylabel(f"PC 2 ({100 * share[1]:.0f}% of variance)")
    ax.set_title(title)
    ax.set_aspect("equal", adjustable="datalim")
    if legend:
        for name in names:
            ax.scatter([], [], s=12, color=cmap(names.index(name) % cmap.N), label=str(name))
        ax.legend(title="group", fontsize=7, title_fontsize=8, loc="upper left", bbox_to_anchor=(1.02, 1.0),
                  frameon=False)
    fig.tight_layout()
    return fig


def read_phase_file(path: str | os.PathLike) -> tuple[np.ndarray | list[np.ndarray], list | None]:
    """Phase features from an .npz: ``phase`` (g, n, t, c) [with optional ``groups`` (g,)],
    or ``phase_0``, ``phase_1``, ... (t_k, c) with ``groups`` (one label each)."""
    path = Path(path)
    if not path.is_file():
        raise TroupeError(f"{path} not found")
    try:
        with np.load(path, allow_pickle=False) as z:
            groups = z["groups"].tolist() if "groups" in z.files else None
            if "phase" in z.files:
                phase = z["phase"].astype(np.float64)
                if phase.ndim != 4:
                    raise TroupeError(f"{path}: phase must be (groups, dancers, frames, channels), got {phase.shape}")
                return phase, groups
            keys = sorted((k for k in z.files if re.fullmatch(r"phase_\d+", k)), key=lambda k: int(k[6:]))
            if not keys:
                raise TroupeError(f"{path} has neither 'phase' nor 'phase_0', 'phase_1', ... arrays")
            return [z[k].astype(np.float64) for k in keys], groups
    except (OSError, ValueError) as exc:
        raise TroupeError(f"{path} is not a readable .npz file ({type(exc).__name__})") from None


# ----------------------------------------------------------------------------- training curves
def _metric_panel(name: str) -> str:
    """The panel a metric column belongs to: 'train/loss', 'val/loss', 'val_loss_epoch' -> 'loss'."""
    base = re.sub(r"^(train|val|valid|validation|test)[/_]", "", name)
    return re.sub(r"_(step|epoch)$", "", base)


def read_metrics(run_dir: str | os.PathLike) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Every metric of ``RUN_DIR/**/metrics.csv`` (Lightning's CSVLogger) -> {name: (steps, values)},
    rows of all files merged and sorted by step; blank cells are skipped."""
    root = Path(run_dir)
    if not root.is_dir():
        raise TroupeError(f"run folder {root} not found")
    files = sorted(root.rglob("metrics.csv"))
    if not files:
        raise TroupeError(f"no metrics.csv under {root}; is it a training run folder (CSVLogger)?")
    series: dict[str, list[tuple[float, float]]] = {}
    for file in files:
        with open(file, newline="") as fh:
            reader = csv.DictReader(fh)
            if not reader.fieldnames or "step" not in reader.fieldnames:
                raise TroupeError(f"{file} has no 'step' column; is it a Lightning CSVLogger file?")
            for row in reader:
                try:
                    step = float(row["step"])
                except (TypeError, ValueError):
                    continue
                for key, cell in row.items():
                    if key in ("step", "epoch") or key is None or cell in (None, ""):
                        continue
                    try:
                        series.setdefault(key, []).append((step, float(cell)))
                    except ValueError:
                        continue
    if not series:
        raise TroupeError(f"no metric values in {', '.join(map(str, files))}")
    out = {}
    for key, pairs in series.items():
        arr = np.array(sorted(pairs))
        out[key] = (arr[:, 0], arr[:, 1])
    return out


def training_curves_figure(metrics: dict[str, tuple[np.ndarray, np.ndarray]], names: Sequence[str] | None = None,
                           log_y: bool = False, title: str | None = None) -> Figure:
    """One panel per metric family (train/val of the same name share one), value against step."""
    if names:
        missing = [m for m in names if m not in metrics]
        if missing:
            raise TroupeError(f"no metric {', '.join(missing)}; the run has: {', '.join(sorted(metrics))}")
        metrics = {m: metrics[m] for m in names}
    panels: dict[str, list[str]] = {}
    for name in sorted(metrics):
        panels.setdefault(_metric_panel(name), []).append(name)
    cols = min(3, len(panels))
    rows = math.ceil(len(panels) / cols)
    fig = Figure(figsize=(4.2 * cols, 3.2 * rows))
    for i, (panel, members) in enumerate(panels.items()):
        ax = fig.add_subplot(rows, cols, i + 1)
        for name in members:
            steps, values = metrics[name]
            style = "o-" if len(steps) < 30 else "-"
            ax.plot(steps, values, style, ms=3, lw=1.2, label=name)
        if log_y and all((metrics[m][1] > 0).all() for m in members):
            ax.set_yscale("log")
        ax.set_title(panel)
        ax.set_xlabel("step")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, frameon=False)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    return fig


# ----------------------------------------------------------------------------- beats
def joint_speed(joints: np.ndarray, fps: int, smooth_frames: float = 2.0) -> np.ndarray:
    """Mean joint speed (t,) m/s of joints (n, t, 24, 3) metres over dancers and joints,
    Gaussian-smoothed over ``smooth_frames`` frames (0: raw); frame 0 copies frame 1."""
    j = np.asarray(joints, dtype=np.float64)
    if j.shape[1] < 2:
        raise TroupeError("the beat plot needs at least two frames")
    speed = np.linalg.norm(np.diff(j, axis=1), axis=-1).mean(axis=(0, 2)) * fps  # (t - 1,)
    speed = np.concatenate((speed[:1], speed))
    return gaussian_filter1d(speed, smooth_frames) if smooth_frames > 0 else speed


def motion_beats(speed: np.ndarray) -> np.ndarray:
    """Motion beats: frames (k,) where the joint speed (t,) has a local minimum."""
    return argrelextrema(np.asarray(speed), np.less)[0]


def beat_alignment_figure(joints: np.ndarray, fps: int, music_beats: np.ndarray, title: str | None = None,
                          start_s: float = 0.0, sections: np.ndarray | None = None) -> Figure:
    """Joint speed over time with motion beats (its local minima) and the music's beats
    ``music_beats`` (frame indices of ``joints``) as vertical lines; the time axis starts at ``start_s``
    (where frame 0 is in the music). ``sections``: the music's section changes (s in the music, those
    ``--every sections`` changes formation at) drawn as solid lines where they fall in the plot."""
    speed = joint_speed(joints, fps)
    beats = motion_beats(speed)
    t = start_s + np.arange(len(speed)) / fps
    seconds = len(speed) / fps
    fig = Figure(figsize=(min(24.0, max(8.0, 0.6 * seconds)), 3.6))
    ax = fig.add_subplot()
    music_beats = np.asarray(music_beats, dtype=np.int64)
    music_beats = music_beats[(music_beats >= 0) & (music_beats < len(speed))]
    for k, b in enumerate(music_beats):
        ax.axvline(start_s + b / fps, color="#9a948a", lw=0.9, ls="--", label="music beat" if k == 0 else None,
                   zorder=1)
    changes = np.asarray(sections if sections is not None else [], dtype=np.float64)
    changes = changes[(changes > start_s) & (changes < start_s + seconds)]
    for k, c in enumerate(changes):
        ax.axvline(c, color="#2ca02c", lw=2.0, label="section change (--every sections)" if k == 0 else None,
                   zorder=1.5)
        ax.annotate(f"{c:.1f} s", (c, 1.0), xycoords=("data", "axes fraction"), xytext=(3, -10),
                    textcoords="offset points", fontsize=8, color="#2ca02c")
    ax.plot(t, speed, color="#1f77b4", lw=1.4, label="mean joint speed", zorder=2)
    ax.plot(start_s + beats / fps, speed[beats], "o", color="#d62728", ms=4, label="motion beat (speed minimum)",
            zorder=3)
    ax.set_xlabel("time (s)")
    ax.set_ylabel("joint speed (m/s)")
    ax.set_xlim(start_s, start_s + max(seconds, 1.0 / fps))
    ax.set_title(title or f"Beat alignment: {len(beats)} motion beats, {len(music_beats)} music beats"
                 + (f", {len(changes)} section change{'s' if len(changes) > 1 else ''}" if len(changes) else ""))
    ax.legend(loc="upper left", bbox_to_anchor=(1.005, 1.0), fontsize=8, frameon=False)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    return fig

