"""Prior modes: a music-conditioned mixture over each dancer's frequencies and offsets.

PDVAE's prior gives one frequency F and offset B per phase channel for a whole window, and
every dancer of the group shares them (only the amplitudes A and phase shifts S are drawn).
But the dancers of one real group do differ in F and B: mirrored, scaled, half a move apart.
With ``ModelConfig.prior_modes`` = K > 1 a linear head on the prior's pooled features proposes
K candidate (F, B) sets around the prior's own and how likely each is; each dancer takes one.
Off (K <= 1) the prior is the paper's.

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

    ``greedy`` gives every dancer the most likely mode. Generation draws ``u`` once per dancer
    and chooses again in every window, so a dancer keeps to the same part of the mixture as the
    weights shift with the music. Measured on the shipped model (checkpoints/README.md), that is
    better than keeping the first window's mode index: a mode's row of the head does not mean
    the same variation in every window.
    """
    if greedy:
        return modes.logits.argmax(-1, keepdim=True).expand(u.shape)
    cdf = torch.cumsum(torch.softmax(modes.logits.float(), -1), -1)
    return torch.searchsorted(cdf.contiguous(), u.to(cdf.dtype).contiguous()).clamp_max(cdf.shape[-1] - 1)


def pick(modes: ModeParams, k: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """The frequencies and offsets (..., n, d) of modes ``k`` (..., n) (:func:`choose`)."""
    return tuple(torch.take_along_dim(f, k[..., None], dim=-2) for f in (modes.freq, modes.offset))
