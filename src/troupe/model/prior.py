"""Conditional prior p(z | music): Transformer encoder (self-attention) over the music, the same
temporal convolutions and phase / spread heads as the encoder. With ``ModelConfig.turn_plan`` a second
head reads the same features, pooled over each half of the window, as logits over the half's net turn
(:mod:`troupe.model.turns`).

Legend: ``b`` tracks, ``t`` frames, ``c`` width, ``d`` phase channels.
"""

from __future__ import annotations

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import EncoderBlock, TemporalConv
from troupe.model.phase import PhaseLayer, PhaseParams
from troupe.model.turns import NUM_TURN_BINS


class Prior(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.blocks = nn.ModuleList(EncoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout) for _ in range(cfg.blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.conv = TemporalConv(cfg.width, cfg.phase_channels, cfg.conv_kernel)
        self.phase = PhaseLayer(cfg.phase_channels, cfg.window, cfg.width, cfg.siren_hidden, cfg.siren_omega)
        self.turn_head = None
        if cfg.turn_plan:
            self.turn_head = nn.Sequential(nn.Linear(cfg.width, cfg.width), nn.GELU(),
                                           nn.Linear(cfg.width, NUM_TURN_BINS))

    def features(self, music: torch.Tensor) -> torch.Tensor:
        """Embedded music (b, t, c) -> the prior's features (b, t, c), which both heads read."""
        h = music
        for block in self.blocks:
            h = block(h)
        return self.norm(h)

    def phase_of(self, h: torch.Tensor) -> PhaseParams:
        """Features (b, t, c) -> p(z | music) with fields (b, d), the spreads read from the pooled features."""
        return self.phase(self.conv(h), h.mean(-2))

    def turn_logits(self, h: torch.Tensor) -> torch.Tensor:
        """Features (b, t, c) -> logits (b, 2, NUM_TURN_BINS) over each window half's net turn
        (:func:`troupe.model.turns.turn_bins`); only with ``ModelConfig.turn_plan``."""
        if self.turn_head is None:
            raise ValueError("this model has no turn plan (ModelConfig.turn_plan)")
        mid = h.shape[-2] // 2
        return self.turn_head(torch.stack((h[..., :mid, :].mean(-2), h[..., mid:, :].mean(-2)), dim=-2))

    def forward(self, music: torch.Tensor) -> PhaseParams:
        """Embedded music (b, t, c) -> p(z | music) with fields (b, d). Runs once per window."""
        return self.phase_of(self.features(music))
