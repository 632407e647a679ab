"""Global motion predictor: where each dancer goes, given its local motion and its neighbours.

Three Transformer decoder blocks; queries are the dancer's local motion (6D rotations,
pelvis-relative joint positions and velocities), the cross-attention memory is its
per-frame phase features plus one 512-d token per neighbour (each neighbour trajectory,
relative to the dancer's own start, flattened through a 5-layer MLP). It predicts the
horizontal root velocity (m/s, integrated from the start position:
tau_{t+1} = tau_t + v_t dt) and the root height directly (m). Loss L_trans + L_vel
(L1 norms, averaged over frames).
Legend: ``b`` tracks, ``n`` dancers, ``t`` frames, ``k`` neighbours, ``c`` width, ``d`` phase channels.
"""

from __future__ import annotations

import math

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import DecoderBlock, fp32_layer, sinusoidal_positions
from troupe.motion import MotionLayout


def local_blocks(layout: MotionLayout) -> list[slice]:
    """The frame-vector blocks the predictor reads: rotations, positions, velocities (not the root)."""
    return [layout.slices[k] for k in ("rot6d", "positions", "velocities")]


def integrate(start_xz: torch.Tensor, velocity_xz: torch.Tensor, fps: int) -> torch.Tensor:
    """Floor positions (..., t, 2) from a start (..., 2) and velocities (..., t, 2) in m/s.

    tau_0 = start, tau_{t+1} = tau_t + v_t / fps.
    """
    steps = torch.cumsum(velocity_xz[..., :-1, :] / fps, dim=-2)
    return torch.cat((start_xz.unsqueeze(-2), start_xz.unsqueeze(-2) + steps), dim=-2)


#: Time constant (s) of :func:`integrate_home`'s pull towards a dancer's home: generation lets a
#: dancer's predicted travel take it about |v| x this from its place in the formation, no further.
HOME_TAU_S = 2.0


def integrate_home(start_xz: torch.Tensor, velocity_xz: torch.Tensor, home_xz: torch.Tensor, fps: int,
                   tau_s: float = HOME_TAU_S) -> torch.Tensor:
    """:func:`integrate` on a leash: floor positions (..., t, 2) from a start (..., 2), velocities
    (..., t, 2) m/s and a home (..., 2) m, where each step also goes ``1 - exp(-1 / (tau_s fps))``
    of the way back home (a leaky integrator).

    The global motion predictor is trained to predict a window's path from the window's start;
    generation chains windows over a whole song, which no training loss sees, so a velocity
    slightly off on average (the shipped model's decoded dances read as 5 cm/s of travel on one
    song) adds up without bound (3 m in 60 s). On the leash, a constant velocity v settles
    |v| ``tau_s`` from home, and moves faster than ``tau_s`` (steps, sways, a walk of a second
    or two) are kept nearly whole; where dancers go over a song is their places', and the
    keyframes' or ``--formations``' (followed after, :func:`troupe.generate.keyframes.follow_paths`).
    """
    keep = 1.0 - math.exp(-1.0 / (tau_s * fps))
    x, out = start_xz, [start_xz]
    for i in range(velocity_xz.shape[-2] - 1):
        x = x + velocity_xz[..., i, :] / fps + keep * (home_xz - x)
        out.append(x)
    return torch.stack(out, dim=-2)


#: Seconds over which :func:`root_sway` averages a path's velocity and :func:`root_bounce` a height
#: (their slow parts).
SWAY_WINDOW_S = 1.0
#: Gaussian sigma (s) :func:`root_sway` and :func:`root_bounce` smooth the decoder's root with first,
#: so a one-frame glitch does not become a velocity spike (a 2 Hz sway keeps 82 % of its size).
SWAY_SMOOTH_S = 0.05
#: Sway faster than this (m/s) is scaled down to it; the synthetic training data's fastest is 1.35.
MAX_SWAY_SPEED = 1.5


def _gaussian_smooth(x: torch.Tensor, sigma_frames: float) -> torch.Tensor:
    """``x`` (..., t, c) smoothed along t with a Gaussian; beyond the ends the path is mirrored
    through its end points, so a straight path at constant speed stays exactly as it is."""
    t = x.shape[-2]
    radius = min(int(math.ceil(3 * sigma_frames)), t - 1)
    if radius <= 0:
        return x
    k = torch.exp(-0.5 * (torch.arange(-radius, radius + 1, dtype=x.dtype, device=x.device) / sigma_frames) ** 2)
    k = k / k.sum()
    head = 2 * x[..., :1, :] - x[..., 1:radius + 1, :].flip(-2)
    tail = 2 * x[..., -1:, :] - x[..., -radius - 1:-1, :].flip(-2)
    padded = torch.cat((head, x, tail), dim=-2)
    idx = torch.arange(t, device=x.device)[:, None] + torch.arange(2 * radius + 1, device=x.device)
    return (padded[..., idx, :] * k[:, None]).sum(-2)


def _fast_part(x: torch.Tensor, fps: int, window_s: float) -> torch.Tensor:
    """``x`` (..., t, c) minus its centred moving average over ``window_s`` (near the ends, the
    average of the frames there)."""
    t = x.shape[-2]
    k = max(0, min(int(round(window_s * fps / 2)), t - 1))
    c = torch.nn.functional.pad(torch.cumsum(x, dim=-2), (0, 0, 1, 0))  # c[i] = sum of x[:i]
    idx = torch.arange(t, device=x.device)
    lo, hi = (idx - k).clamp_min(0), (idx + k + 1).clamp_max(t)
    return x - (c[..., hi, :] - c[..., lo, :]) / (hi - lo).to(x.dtype)[:, None]


def root_sway(path_xz: torch.Tensor, fps: int, window_s: float = SWAY_WINDOW_S,
              smooth_s: float = SWAY_SMOOTH_S, max_speed: float = MAX_SWAY_SPEED) -> torch.Tensor:
    """The fast part of a floor path's velocity: path (..., t, 2) m -> (..., t, 2) m/s.

    The path is smoothed with a Gaussian of ``smooth_s``; its backward-difference velocity (frame 0
    copies frame 1) minus that velocity's centred moving average over ``window_s`` (near the
    ends, the average of the frames there) is the sway, scaled down where faster than
    ``max_speed``. Generation adds this part of the decoder's own root path to the predictor's
    velocity: the decoder's root moves with its steps and weight shifts, which a deterministic
    predictor smooths away, while where the dancer travels stays the predictor's.
    """
    if path_xz.shape[-2] < 2:
        return torch.zeros_like(path_xz)
    path_xz = _gaussian_smooth(path_xz, smooth_s * fps)
    v = (path_xz[..., 1:, :] - path_xz[..., :-1, :]) * fps
    sway = _fast_part(torch.cat((v[..., :1, :], v), dim=-2), fps, window_s)
    speed = sway.norm(dim=-1, keepdim=True)
    return sway * (max_speed / speed.clamp_min(max_speed))


def root_bounce(height: torch.Tensor, fps: int, window_s: float = SWAY_WINDOW_S,
                smooth_s: float = SWAY_SMOOTH_S) -> torch.Tensor:
    """The fast part of a root height: (..., t) m -> (..., t) m, averaging 0 over ``window_s``.

    The height smoothed with a Gaussian of ``smooth_s``, minus its centred moving average over
    ``window_s`` (near the ends, the average of the frames there). Generation adds the decoder's
    bounce to the predictor's height, the vertical counterpart of :func:`root_sway`: the
    decoder's pose bends its knees with its own root's bounce, which the predictor's smooth
    height leaves out; the slow level (a crouch held for a while) stays the predictor's.
    """
    if height.shape[-1] < 2:
        return torch.zeros_like(height)
    h = _gaussian_smooth(height.unsqueeze(-1), smooth_s * fps)
    return _fast_part(h, fps, window_s).squeeze(-1)


class NeighbourEncoder(nn.Sequential):
    """Flattened neighbour trajectory (t * 2) -> a ``out`` vector: a 5-layer MLP (the paper's)."""

    def __init__(self, frames: int, hidden: int, out: int, layers: int = 5):
        sizes = [frames * 2] + [hidden] * (layers - 1) + [out]
        mods: list[nn.Module] = []
        for i, (a, b) in enumerate(zip(sizes, sizes[1:])):
            mods.append(nn.Linear(a, b))
            if i < layers - 1:
                mods.append(nn.GELU())
        super().__init__(*mods)


class GlobalMotionPredictor(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.cfg = cfg
        self.layout = MotionLayout(fps=cfg.fps)
        in_dim = sum(s.stop - s.start for s in local_blocks(self.layout))
        self.motion_in = nn.Linear(in_dim, cfg.width)
        self.phase_in = nn.Linear(2 * cfg.phase_channels, cfg.width)
        self.neighbours = NeighbourEncoder(cfg.window, cfg.neighbour_hidden, cfg.neighbour_dim)
        self.neighbour_in = nn.Linear(cfg.neighbour_dim, cfg.width)
        self.blocks = nn.ModuleList(DecoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout)
                                    for _ in range(cfg.global_blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.head = nn.Linear(cfg.width, 3)  # vx, vz (m/s), height (m)

    def forward(self, local: torch.Tensor, phase: torch.Tensor, neighbours: torch.Tensor,
                neighbour_mask: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Predict the root path of each dancer.

        Args:
            local: normalised local motion (..., t, motion_dim); only rotations, positions and
                velocities are read.
            phase: per-frame phase features (..., t, d, 2).
            neighbours: neighbour floor trajectories relative to this dancer's start (..., k, t, 2), m.
            neighbour_mask: (..., k) True where a neighbour exists.
        Returns:
            horizontal velocity (..., t, 2) m/s and root height (..., t) m.
        """
        # the input projections and the head run in fp32 under autocast (see fp32_layer): a
        # neighbour path or a velocity in bf16 drifts the integrated floor path by centimetres
        x = torch.cat([local[..., s] for s in local_blocks(self.layout)], dim=-1)
        h = fp32_layer(self.motion_in, x)
        h = h + sinusoidal_positions(h.shape[-2], h.shape[-1], h.device, h.dtype)
        mem_phase = fp32_layer(self.phase_in, phase.flatten(-2))  # (..., t, c)
        mem_phase = mem_phase + sinusoidal_positions(h.shape[-2], h.shape[-1], h.device, h.dtype)
        nb = fp32_layer(self.neighbour_in, fp32_layer(self.neighbours, neighbours.flatten(-2)))  # (..., k, c)
        nb = nb * neighbour_mask.unsqueeze(-1).to(nb.dtype)  # absent neighbours give zero tokens
        memory = torch.cat((mem_phase, nb), dim=-2)
        lead = h.shape[:-2]
        h, memory = h.reshape(-1, *h.shape[-2:]), memory.reshape(-1, *memory.shape[-2:])
        for block in self.blocks:
            h = block(h, block.cross_attn.project_kv(memory))
        out = fp32_layer(self.head, self.norm(h)).reshape(*lead, -1, 3)
        return out[..., :2], out[..., 2]


def training_neighbours(root_xz: torch.Tensor, mask: torch.Tensor, k: int,
                        generator: torch.Generator | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Neighbour inputs for training that mimic generation order.

    At generation, a dancer sees only neighbours generated before it. Here every window
    draws a random order of its dancers; dancer i gets the k nearest (by start position)
    of the dancers before it in that order.

    Args:
        root_xz: world floor paths (b, m, t, 2), m; mask (b, m) real dancers.
    Returns:
        trajectories relative to each dancer's start (b, m, k, t, 2) and their mask (b, m, k).
    """
    b, m, t, _ = root_xz.shape
    order = torch.argsort(torch.rand(b, m, generator=generator), dim=1)
    rank = torch.argsort(order, dim=1).to(root_xz.device)  # position of each dancer in the order
    start = root_xz[:, :, 0]  # (b, m, 2)
    dist = torch.cdist(start, start)  # (b, m, m)
    allowed = (rank[:, None, :] < rank[:, :, None]) & mask[:, None, :] & mask[:, :, None]
    dist = dist.masked_fill(~allowed, float("inf"))
    kk = min(k, m)
    near = dist.topk(kk, dim=-1, largest=False)
    idx, ok = near.indices, torch.isfinite(near.values)  # (b, m, kk)
    paths = torch.gather(root_xz[:, None].expand(b, m, m, t, 2), 2, idx[..., None, None].expand(b, m, kk, t, 2))
    rel = (paths - start[:, :, None, None, :]) * ok[..., None, None].to(paths.dtype)
    if kk < k:  # fewer dancers than neighbour slots: pad
        rel = torch.cat((rel, rel.new_zeros(b, m, k - kk, t, 2)), dim=2)
        ok = torch.cat((ok, ok.new_zeros(b, m, k - kk)), dim=2)
    return rel, ok
