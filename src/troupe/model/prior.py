"""Conditional prior p(z | music): Transformer encoder (self-attention) over the music, the same
temporal convolutions and phase / spread heads as the encoder.

Legend: ``b`` tracks, ``t`` frames, ``c`` width, ``d`` phase channels.
"""

from __future__ import annotations

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import EncoderBlock, TemporalConv
from troupe.model.phase import PhaseLayer, PhaseParams


class Prior(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.blocks = nn.ModuleList(EncoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout) for _ in range(cfg.blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.conv = TemporalConv(cfg.width, cfg.phase_channels, cfg.conv_kernel)
        self.phase = PhaseLayer(cfg.phase_channels, cfg.window, cfg.width, cfg.siren_hidden, cfg.siren_omega)

    def forward(self, music: torch.Tensor) -> PhaseParams:
        """Embedded music (b, t, c) -> p(z | music) with fields (b, d), the spreads read from the
        pooled features. Runs once per window."""
        h = music
        for block in self.blocks:
            h = block(h)
        h = self.norm(h)
        return self.phase(self.conv(h), h.mean(-2))
