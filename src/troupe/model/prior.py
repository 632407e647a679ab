"""Conditional prior p(z | music): Transformer encoder (self-attention) over the music, the same
temporal convolutions and phase / spread heads as the encoder; with ``prior_modes`` > 1 also a
mixture of per-dancer frequency / offset candidates (:mod:`troupe.model.modes`): a fitted head's or,
with ``prior_bank``, the nearest training dancers'.

Legend: ``b`` tracks, ``t`` frames, ``c`` width, ``d`` phase channels.
"""

from __future__ import annotations

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import EncoderBlock, TemporalConv
from troupe.model.modes import ModeParams, PriorBank, PriorModes
from troupe.model.phase import PhaseLayer, PhaseParams


class Prior(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.blocks = nn.ModuleList(EncoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout) for _ in range(cfg.blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.conv = TemporalConv(cfg.width, cfg.phase_channels, cfg.conv_kernel)
        self.phase = PhaseLayer(cfg.phase_channels, cfg.window, cfg.width, cfg.siren_hidden, cfg.siren_omega)
        if cfg.prior_modes <= 1:
            self.modes = None
        elif cfg.prior_bank > 0:
            self.modes = PriorBank(cfg.width, cfg.phase_channels, cfg.prior_bank, cfg.prior_modes)
        else:
            self.modes = PriorModes(cfg.width, cfg.phase_channels, cfg.prior_modes, cfg.window)

    def forward(self, music: torch.Tensor) -> PhaseParams:
        """Embedded music (b, t, c) -> p(z | music) with fields (b, d). Runs once per window."""
        return self.with_modes(music)[0]

    def with_modes(self, music: torch.Tensor) -> tuple[PhaseParams, ModeParams | None]:
        """Embedded music (b, t, c) -> p(z | music) (b, d) and its modes (b, K[, d]), None without."""
        prior, summary = self.pooled(music)
        return prior, (self.modes(summary, prior.freq, prior.offset) if self.modes is not None else None)

    def pooled(self, music: torch.Tensor) -> tuple[PhaseParams, torch.Tensor]:
        """Embedded music (b, t, c) -> p(z | music) (b, d) and the pooled features (b, c) the
        spreads and the modes are read from."""
        h = music
        for block in self.blocks:
            h = block(h)
        h = self.norm(h)
        summary = h.mean(-2)
        return self.phase(self.conv(h), summary), summary
