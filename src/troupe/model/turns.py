"""The turn plan (``ModelConfig.turn_plan``): where each window starts facing and how far it turns.

A window of ``t`` frames is cut into two halves; a *half-turn* is the net change of the root's
heading (the yaw of its z axis, :func:`troupe.skeleton.sixd_heading`) over one half, unwrapped, so a
full spin is 2 pi and not 0. The decoder reads the window's start heading and its two half-turns
(:func:`plan_features`); the prior predicts a categorical distribution over each half-turn, in bins of
:data:`TURN_STEP_DEG` (:func:`turn_bins`), so a turn that happens on some phrases and not on others is
a probability and not a regressed slow spin. Generation draws one half-turn per half-window of the
track and hands each window the heading the windows before left its dancer at.
Legend: ``t`` frames; angles in radians unless named ``_deg``.
"""

from __future__ import annotations

import math

import torch

from troupe import skeleton

#: width of a turn bin (degrees): a quarter of a quarter turn's neighbours apart, so facing changes of 45, 90,
#: 180 and 360 degrees each have their own bin.
TURN_STEP_DEG = 45.0
#: the largest half-turn a bin holds, in steps (16 x 45 = two full turns in one half-window); beyond it, the
#: outermost bin.
TURN_MAX_STEPS = 16
#: the number of bins: -TURN_MAX_STEPS .. +TURN_MAX_STEPS steps.
NUM_TURN_BINS = 2 * TURN_MAX_STEPS + 1
#: the chance that a dancer takes its group's draw of a half-window's turn rather than one of its own: on the
#: train split of ``troupe data synth --groups 100 --seed 0``, over the half-windows where any dancer turns,
#: 0.67 of a group's dancers turn by their group's most common bin (unison and mirror; canon and call and
#: response split the others).
TURN_UNISON = 0.67
#: the length of :func:`plan_features`' vector.
PLAN_DIM = 4


def unwrapped_heading(rot6d_root: torch.Tensor) -> torch.Tensor:
    """Root 6D rotations (..., t, 6) -> heading (..., t), continuous from frame to frame (the first
    frame's in (-pi, pi]; each later frame adds the wrapped change from the one before)."""
    yaw = skeleton.sixd_heading(rot6d_root)
    step = torch.diff(yaw, dim=-1)
    step = torch.atan2(torch.sin(step), torch.cos(step))
    return torch.cat((yaw[..., :1], yaw[..., :1] + torch.cumsum(step, dim=-1)), dim=-1)


def half_turns(heading: torch.Tensor) -> torch.Tensor:
    """Unwrapped heading (..., t) -> net turn of each half of the window (..., 2): frames 0 to t // 2,
    then t // 2 to t - 1."""
    mid = heading.shape[-1] // 2
    return torch.stack((heading[..., mid] - heading[..., 0], heading[..., -1] - heading[..., mid]), dim=-1)


def turn_bins(turns: torch.Tensor) -> torch.Tensor:
    """Half-turns (...) radians -> bin indices (...) int64 in [0, NUM_TURN_BINS): the nearest multiple of
    :data:`TURN_STEP_DEG`, clamped to +-:data:`TURN_MAX_STEPS` steps."""
    steps = torch.round(torch.rad2deg(turns) / TURN_STEP_DEG).clamp(-TURN_MAX_STEPS, TURN_MAX_STEPS)
    return steps.long() + TURN_MAX_STEPS


def bin_turns(bins: torch.Tensor) -> torch.Tensor:
    """Bin indices (...) -> the half-turn (...) radians each bin stands for (its centre)."""
    return (bins.float() - TURN_MAX_STEPS) * math.radians(TURN_STEP_DEG)


def plan_features(start_heading: torch.Tensor, turns: torch.Tensor) -> torch.Tensor:
    """The decoder's plan input (..., PLAN_DIM): sin and cos of the start heading (...), and the two
    half-turns (..., 2) in units of half a turn (so a spin of one turn in a half-window is 2)."""
    return torch.cat((torch.sin(start_heading)[..., None], torch.cos(start_heading)[..., None], turns / math.pi),
                     dim=-1).float()


def window_turns(segment_turns: torch.Tensor, start: int, hop: int) -> torch.Tensor:
    """The two half-turns (n, 2) of a window that starts at frame ``start``, from a plan of one turn per
    segment of ``hop`` frames (n, segments; segment j spans frames j * hop to (j + 1) * hop): each half
    takes every segment's turn in proportion to the frames of it that the half covers (all of one segment
    when the window starts on the grid)."""
    out = torch.zeros(segment_turns.shape[0], 2, dtype=segment_turns.dtype)
    for half in range(2):
        lo, hi = start + half * hop, start + (half + 1) * hop
        for j in range(lo // hop, (hi - 1) // hop + 1):
            share = (min(hi, (j + 1) * hop) - max(lo, j * hop)) / hop
            out[:, half] += share * segment_turns[:, j]
    return out


def segments_of(start: int, window: int, hop: int) -> list[tuple[int, int]]:
    """The plan segments (j, half) that a window starting at ``start`` covers: each segment j with any
    frame in the window, and the half of the window whose turn distribution should draw it (the half that
    holds most of its frames)."""
    out = []
    for j in range(start // hop, (start + window - 1) // hop + 1):
        offset = j * hop - start
        out.append((j, 0 if offset < hop // 2 else 1))
    return out
