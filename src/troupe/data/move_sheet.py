"""Pictures of the step vocabulary: every move danced alone, as stick figures.

:func:`dance_move` realises one move of :mod:`troupe.data.moves` for a lone dancer on a
steady beat (a groove before and after it); :func:`contact_sheet` draws a few frames of
every move from the front and the side, the figure behind ``docs/images/moves.png``.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from troupe import skeleton
from troupe.constants import FPS
from troupe.data import choreo_synth as cs
from troupe.data import moves as mv

LEAD_COUNTS = 4  # groove counts before the move


def dance_move(move: mv.Move, tempo_bpm: float = 110.0, fps: int = FPS, mirror: bool = False,
               scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, cs.BeatClock]:
    """A lone dancer doing ``move`` after a 4-count groove, then grooving 4 counts.

    Returns (smpl_poses (t, 72), root_trans (t, 3), move_ids (t,), the beat clock).
    """
    counts = LEAD_COUNTS + move.counts + 4
    beats = np.arange(counts + 2) * 60.0 / tempo_bpm
    clock = cs.BeatClock(beats, tempo_bpm)
    placements = [cs.Placement(0, cs.groove(LEAD_COUNTS)),
                  cs.Placement(LEAD_COUNTS, move, mirror=mirror, scale=scale),
                  cs.Placement(LEAD_COUNTS + move.counts, cs.groove(4))]
    score = cs._score(placements, clock, np.zeros(2), 0.0)
    n_frames = int(np.ceil(clock.time(counts) * fps)) + 1
    dancer = cs.realise(score, n_frames, fps)
    poses = Rotation.from_matrix(dancer.rotations.reshape(-1, 3, 3)).as_rotvec().reshape(n_frames, -1)
    return poses.astype(np.float32), dancer.root.astype(np.float32), dancer.move_ids, clock


_LEFT = {j for j, name in enumerate(skeleton.JOINT_NAMES) if name.startswith("l_")}
_RIGHT = {j for j, name in enumerate(skeleton.JOINT_NAMES) if name.startswith("r_")}


def draw_figure(ax, joints: np.ndarray, view: str, offset: float = 0.0, alpha: float = 1.0) -> None:
    """Draw one skeleton (24, 3) on ``ax``: ``view`` "front" (x, y; the dancer's left on the
    picture's right) or "side" (z, y; facing right), shifted right by ``offset`` metres."""
    h = joints[:, 0] if view == "front" else joints[:, 2]
    for parent, child in skeleton.BONES:
        colour = "#2c7bb6" if child in _LEFT else ("#d7191c" if child in _RIGHT else "#333333")
        ax.plot([h[parent] + offset, h[child] + offset], [joints[parent, 1], joints[child, 1]],
                color=colour, lw=1.6, alpha=alpha, solid_capstyle="round")
    ax.plot([h[15] + offset], [joints[15, 1]], "o", color="#333333", ms=4, alpha=alpha)


def contact_sheet(move_list: tuple[mv.Move, ...] = mv.MOVES, frames_per_move: int = 5) -> Figure:
    """A figure with one row per move: ``frames_per_move`` frames over the move's counts, from
    the front (left panel) and the side (right panel), the floor at y = 0."""
    fig = Figure(figsize=(14, 1.45 * len(move_list)), dpi=80)
    axes = fig.subplots(len(move_list), 2, squeeze=False)
    step = 0.9
    for row, move in enumerate(move_list):
        poses, trans, _, clock = dance_move(move)
        joints = skeleton.smpl_to_joints(poses, trans)
        counts = np.linspace(LEAD_COUNTS, LEAD_COUNTS + move.counts, frames_per_move)
        frames = np.clip(np.round(clock.time(counts) * FPS).astype(int), 0, len(joints) - 1)
        for col, view in enumerate(("front", "side")):
            ax = axes[row, col]
            for k, f in enumerate(frames):
                pose = joints[f].copy()
                centre = np.mean(joints[frames][:, 0], axis=0)
                pose[:, [0, 2]] -= centre[[0, 2]]
                draw_figure(ax, pose, view, offset=k * step * 1.6)
            ax.axhline(0.0, color="#999999", lw=0.8)
            ax.set_xlim(-0.9, (frames_per_move - 1) * step * 1.6 + 0.9)
            ax.set_ylim(-0.05, 2.05)
            ax.set_aspect("equal")
            ax.set_xticks([])
            ax.set_yticks([])
            for spine in ax.spines.values():
                spine.set_visible(False)
            label = f"{move.name}  ({move.counts} counts; {', '.join(move.styles[:3])})" if col == 0 else "side"
            ax.set_title(label, fontsize=8, loc="left")
    fig.subplots_adjust(left=0.01, right=0.99, top=0.99, bottom=0.005, hspace=0.35, wspace=0.03)
    return fig
