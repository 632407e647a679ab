"""Prior modes: a music-conditioned mixture over each dancer's frequencies and offsets.

PDVAE's prior gives one frequency F and offset B per phase channel for a whole window, and
every dancer of the group shares them (only the amplitudes A and phase shifts S are drawn).
But the dancers of one real group do differ in F and B: mirrored, scaled, half a move apart.
With ``ModelConfig.prior_modes`` = K > 1 a linear head on the prior's pooled features proposes
K candidate (F, B) sets around the prior's own and how likely each is; each dancer takes one.
With ``ModelConfig.prior_bank`` = M > 0 the K candidates are instead real dancers' (F, B): the
encoder's posteriors of M training dancer-windows, of which the K whose windows' music is nearest
(:class:`PriorBank`), equally likely. Off (K <= 1) the prior is the paper's.

Legend: ``...`` batch dims (windows), ``K`` modes, ``d`` phase channels, ``n`` dancers.
F is in cycles per frame (the head's output is in cycles per window), B in the latent's units.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

#: std of the head's initial biases: K distinct starting points, so the modes can separate
INIT_SPREAD = 0.05


@dataclass
class ModeParams:
    """K candidate frequency / offset sets: ``logits`` (..., K), ``freq`` and ``offset`` (..., K, d)."""

    logits: torch.Tensor
    freq: torch.Tensor
    offset: torch.Tensor

    def index(self, idx) -> "ModeParams":
        """Index every field along its leading (window) dims."""
        return ModeParams(self.logits[idx], self.freq[idx], self.offset[idx])


class PriorModes(nn.Module):
    """Pooled prior features (..., c) and the prior's F and B (..., d) -> :class:`ModeParams`.

    Zero weights at the start: every mode is the prior's (F, B) plus a small constant (std
    ``INIT_SPREAD``, in cycles per window and offset units), so a trained model given an unfitted
    head dances nearly as it did, and the modes start apart.
    """

    def __init__(self, width: int, channels: int, modes: int, window: int):
        super().__init__()
        self.modes, self.channels, self.window = modes, channels, window
        self.head = nn.Linear(width, modes * (1 + 2 * channels))
        nn.init.zeros_(self.head.weight)
        nn.init.normal_(self.head.bias, std=INIT_SPREAD)
        with torch.no_grad():
            self.head.bias.view(modes, -1)[:, 0] = 0.0  # equal mode weights

    def forward(self, summary: torch.Tensor, freq: torch.Tensor, offset: torch.Tensor) -> ModeParams:
        d = self.channels
        out = self.head(summary.float()).view(*summary.shape[:-1], self.modes, 1 + 2 * d)
        return ModeParams(logits=out[..., 0], freq=freq.unsqueeze(-2) + out[..., 1:1 + d] / self.window,
                          offset=offset.unsqueeze(-2) + out[..., 1 + d:])


class PriorBank(nn.Module):
    """A memory of M training dancer-windows: pooled prior features -> the K nearest rows' (F, B).

    Buffers (filled by ``troupe fit-modes --bank``; zeros until then): ``keys`` (M, c), the
    windows' pooled prior features standardised by ``key_mean`` and ``key_std`` (c); ``freq`` and
    ``offset`` (M, d), each dancer's posterior mean F (cycles per frame) and B. Distances are
    Euclidean between standardised features; every one of the K nearest is equally likely, listed
    nearest first (a window's dancers side by side: they share its features), and each dancer
    keeps its rank of nearness from window to window (:func:`dancer_draws`).
    """

    def __init__(self, width: int, channels: int, rows: int, modes: int):
        super().__init__()
        self.modes = modes
        self.register_buffer("keys", torch.zeros(rows, width))
        self.register_buffer("key_mean", torch.zeros(width))
        self.register_buffer("key_std", torch.ones(width))
        self.register_buffer("freq", torch.zeros(rows, channels))
        self.register_buffer("offset", torch.zeros(rows, channels))

    @torch.no_grad()
    def fill(self, summary: torch.Tensor, freq: torch.Tensor, offset: torch.Tensor) -> None:
        """Store M rows: pooled features (M, c), posterior F and B (M, d)."""
        if summary.shape != self.keys.shape or freq.shape != self.freq.shape or offset.shape != self.offset.shape:
            raise ValueError(f"the bank holds {tuple(self.keys.shape)} keys and {tuple(self.freq.shape)} "
                             f"frequencies and offsets, got {tuple(summary.shape)}, {tuple(freq.shape)} "
                             f"and {tuple(offset.shape)}")
        mean, std = summary.mean(0), summary.std(0).clamp_min(1e-6)
        self.key_mean.copy_(mean)
        self.key_std.copy_(std)
        self.keys.copy_((summary - mean) / std)
        self.freq.copy_(freq)
        self.offset.copy_(offset)

    def forward(self, summary: torch.Tensor, freq: torch.Tensor, offset: torch.Tensor) -> ModeParams:
        """Pooled features (..., c) -> the K nearest rows as :class:`ModeParams` (..., K[, d]).
        ``freq`` and ``offset`` (the prior's own) are not used; the signature is :class:`PriorModes`'."""
        q = (summary.float() - self.key_mean.float()) / self.key_std.float()
        dist = torch.cdist(q.reshape(-1, q.shape[-1]), self.keys.float()).reshape(*q.shape[:-1], -1)  # (..., M)
        idx = dist.topk(min(self.modes, len(self.keys)), dim=-1, largest=False).indices  # nearest first
        return ModeParams(logits=torch.zeros(idx.shape, device=summary.device),
                          freq=self.freq.float()[idx], offset=self.offset.float()[idx])


def mode_errors(modes: ModeParams, freq: torch.Tensor, offset: torch.Tensor, window: int) -> torch.Tensor:
    """How far each mode is from dancers' (F, B) (..., n, d): (..., n, K), summed over channels.

    The prior's own ``prior_fb`` error, per mode: smooth-L1 on F in cycles per window and on B.
    ``modes`` has fields (..., K[, d]) and broadcasts over the dancers.
    """
    mf, f = torch.broadcast_tensors(modes.freq.unsqueeze(-3), freq.unsqueeze(-2))  # (..., n, K, d)
    mo, o = torch.broadcast_tensors(modes.offset.unsqueeze(-3), offset.unsqueeze(-2))
    err = (F.smooth_l1_loss(mf * window, f * window, reduction="none")
           + F.smooth_l1_loss(mo, o, reduction="none"))
    return err.sum(-1)


def mode_nll(modes: ModeParams, freq: torch.Tensor, offset: torch.Tensor, window: int) -> torch.Tensor:
    """The mixture's negative log-likelihood of each dancer's (F, B) (..., n, d) -> (..., n).

    Each mode is a Laplace-like density ``exp(-error)`` (:func:`mode_errors`); the loss is
    ``-log sum_k pi_k exp(-error_k)``, so the best-fitting mode of each dancer learns from it.
    """
    logpi = torch.log_softmax(modes.logits.float(), dim=-1).unsqueeze(-2)  # (..., 1, K)
    return -torch.logsumexp(logpi - mode_errors(modes, freq, offset, window), dim=-1)


def choose(modes: ModeParams, u: torch.Tensor, greedy: bool = False) -> torch.Tensor:
    """Each dancer's mode: fields (..., K[, d]) and uniforms ``u`` (..., n) in [0, 1) -> mode
    indices (..., n): the mode whose share of the cumulative mode weights holds ``u``.

    ``greedy`` gives every dancer the most likely mode. Generation draws ``u`` once per dancer (or
    once per group: ``ModelConfig.mode_group``) and chooses again in every window, so a dancer
    keeps to the same part of the mixture as the weights shift with the music. Measured on the
    shipped model (checkpoints/README.md), that is better than keeping the first window's mode
    index: a mode's row of the head does not mean the same variation in every window.
    """
    if greedy:
        return modes.logits.argmax(-1, keepdim=True).expand(u.shape)
    cdf = torch.cumsum(torch.softmax(modes.logits.float(), -1), -1)
    return torch.searchsorted(cdf.contiguous(), u.to(cdf.dtype).contiguous()).clamp_max(cdf.shape[-1] - 1)


def dancer_draws(shape: tuple[int, ...], modes: int, bank: bool,
                 generator: torch.Generator | None = None, group: bool = False) -> torch.Tensor:
    """Each dancer's place in a mixture of ``modes`` candidates, for :func:`choose`: ``shape``
    (..., n) in [0, 1), the last dim the dancers (:func:`model_draws` reads ``modes``, ``bank``
    and ``group`` from a model's config).

    A fitted head's modes: uniform draws, so dancers take modes as likely as the weights say. A
    bank's (:class:`PriorBank`, nearest first): dancer i takes the (i mod K)-th nearest row, so a
    group takes the dancers of the nearest real group in turn, then the next group's, and its
    dancers vary as a real group's do. Measured with a bank on the shipped model
    (checkpoints/README.md): GMR and GMC both better than with uniform draws from the same bank.
    ``group``: one uniform draw for all the dancers (of each leading index), head or bank alike,
    so the whole group takes the same mode (``ModelConfig.mode_group``).
    """
    if group:
        return torch.rand(shape[:-1] + (1,), generator=generator).expand(shape)
    if bank:
        return ((torch.arange(shape[-1]) % modes + 0.5) / modes).expand(shape)
    return torch.rand(shape, generator=generator)


def model_draws(cfg, shape: tuple[int, ...], generator: torch.Generator | None = None) -> torch.Tensor | None:
    """:func:`dancer_draws` for a model of ``cfg`` (a ``ModelConfig``); None when it has no modes."""
    if cfg.prior_modes <= 1:
        return None
    return dancer_draws(shape, cfg.prior_modes, cfg.prior_bank > 0, generator, group=cfg.mode_group)


def pick(modes: ModeParams, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The frequencies and offsets (..., n, d) of modes ``k`` (..., n) (:func:`choose`)."""
    return tuple(torch.take_along_dim(f, k[..., None], dim=-2) for f in (modes.freq, modes.offset))


def sample_modes(modes: ModeParams, u: torch.Tensor, prior_freq: torch.Tensor, prior_offset: torch.Tensor,
                 scale: float = 1.0, greedy: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Each dancer's F and B (..., n, d) for generation: the mode :func:`choose` gives it (``u``
    (..., n), ``greedy`` as there), taken ``scale`` of the way from the prior's own F and B
    (``prior_freq``, ``prior_offset``: (..., d)) to the mode's (``ModelConfig.mode_scale``: 1 the
    mode's, 0 the prior's)."""
    freq, offset = pick(modes, choose(modes, u, greedy=greedy))
    if scale == 1.0:  # the modes themselves, bit for bit
        return freq, offset
    return torch.lerp(prior_freq.unsqueeze(-2), freq, scale), torch.lerp(prior_offset.unsqueeze(-2), offset, scale)
