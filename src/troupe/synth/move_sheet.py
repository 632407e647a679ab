"""Pictures of the step vocabulary: every move danced alone, as stick figures.

:func:`dance_move` realises one move of :mod:`troupe.synth.moves` for a lone dancer on a
steady beat (a groove before and after it); :func:`contact_sheet` draws a few frames of
every move from the front and the side, the figure behind ``docs/images/moves.png``;
:func:`move_table` writes the vocabulary's table in ``docs/moves.md``. Both are made by
``python -m troupe.synth.move_sheet docs/images/moves.png``, which prints the table.
"""

from __future__ import annotations

import numpy as np
from matplotlib.figure import Figure
from scipy.spatial.transform import Rotation

from troupe import skeleton
from troupe.constants import FPS
from troupe.synth import choreo_synth as cs
from troupe.synth import moves as mv
from troupe.synth import performer

LEAD_COUNTS = 4  # groove counts before the move


def dance_move(move: mv.Move, tempo_bpm: float = 110.0, fps: int = FPS, mirror: bool = False,
               scale: float = 1.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, performer.BeatClock]:
    """A lone dancer doing ``move`` after a 4-count groove, then grooving 4 counts.

    Returns (smpl_poses (t, 72), root_trans (t, 3), move_ids (t,), the beat clock).
    """
    counts = LEAD_COUNTS + move.counts + 4
    beats = np.arange(counts + 2) * 60.0 / tempo_bpm
    clock = performer.BeatClock(beats, tempo_bpm)
    placements = [performer.Placement(0, cs.groove(LEAD_COUNTS)),
                  performer.Placement(LEAD_COUNTS, move, mirror=mirror, scale=scale),
                  performer.Placement(LEAD_COUNTS + move.counts, cs.groove(4))]
    timeline = performer.score(placements, clock, np.zeros(2), 0.0)
    n_frames = int(np.ceil(clock.time(counts) * fps)) + 1
    dancer = performer.realise(timeline, n_frames, fps)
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


def contact_sheet(move_list: tuple[mv.Move, ...] = mv.MOVES, frames_per_move: int = 6, columns: int = 2) -> Figure:
    """A figure of every move in ``move_list``: ``frames_per_move`` frames evenly over the move's
    counts (between the counts, where knees and arms are on their way), from the front (the dancer's left on the right) and from the side (facing right),
    ``columns`` moves a row, the floor at y = 0."""
    rows = int(np.ceil(len(move_list) / columns))
    fig = Figure(figsize=(8.0 * columns, 1.55 * rows), dpi=72)
    axes = fig.subplots(rows, 2 * columns, squeeze=False)
    step = 1.1
    for k in range(rows * columns):
        row, col = divmod(k, columns)
        pair = axes[row, 2 * col:2 * col + 2]
        for ax in pair:
            ax.set_axis_off()
        if k >= len(move_list):
            continue
        move = move_list[k]
        poses, trans, _, clock = dance_move(move)
        joints = skeleton.smpl_to_joints(poses, trans)
        counts = LEAD_COUNTS + (np.arange(frames_per_move) + 0.5) * move.counts / frames_per_move
        frames = np.clip(np.round(clock.time(counts) * FPS).astype(int), 0, len(joints) - 1)
        centre = joints[frames][:, 0].mean(0)
        for ax, view in zip(pair, ("front", "side")):
            for i, f in enumerate(frames):
                pose = joints[f].copy()
                pose[:, [0, 2]] -= centre[[0, 2]]
                draw_figure(ax, pose, view, offset=i * step)
            ax.plot([-0.7, (frames_per_move - 1) * step + 0.7], [0, 0], color="#999999", lw=0.8)
            ax.set_xlim(-0.7, (frames_per_move - 1) * step + 0.7)
            ax.set_ylim(-0.05, 2.0)
            ax.set_aspect("equal")
        styles = ", ".join(move.styles[:3]) + (", ..." if len(move.styles) > 3 else "")
        pair[0].set_title(f"{move.name}: {move.counts} counts ({styles})", fontsize=9, loc="left")
        pair[1].set_title("side", fontsize=8, loc="left", color="#666666")
    fig.subplots_adjust(left=0.005, right=0.995, top=0.985, bottom=0.005, hspace=0.3, wspace=0.02)
    return fig


def move_table(move_list: tuple[mv.Move, ...] = mv.MOVES) -> str:
    """The vocabulary as a markdown table: name, styles, counts, energy and what it exercises."""
    energy = ("calm", "medium", "big")
    lines = ["| move | styles | counts | energy | what it exercises |", "|---|---|---|---|---|"]
    for m in move_list:
        extra = [word for flag, word in ((m.airborne, "airborne"), (m.turning, "turns"),
                                         (m.travel > 0.45, f"travels {m.travel:.1f} m")) if flag]
        lines.append(f"| `{m.name}` | {', '.join(m.styles)} | {m.counts} | {energy[m.energy]} | {m.exercises}"
                     + (f" ({'; '.join(extra)})" if extra else "") + " |")
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    import sys

    contact_sheet().savefig(sys.argv[1] if len(sys.argv) > 1 else "moves.png")
    print(move_table(), end="")
