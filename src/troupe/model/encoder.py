"""Posterior q(z | motion, music): Transformer decoder blocks (motion queries, music keys/values),
temporal convolutions, then the phase layer.

Legend: ``b`` tracks, ``m`` dancers, ``t`` frames, ``c`` width, ``d`` phase channels.
"""

from __future__ import annotations

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import DecoderBlock, TemporalConv, sinusoidal_positions
from troupe.model.phase import PhaseLayer, PhaseParams


class Encoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        self.motion_in = nn.Linear(cfg.motion_dim, cfg.width)
        self.blocks = nn.ModuleList(DecoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout) for _ in range(cfg.blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.conv = TemporalConv(cfg.width, cfg.phase_channels, cfg.conv_kernel)
        self.phase = PhaseLayer(cfg.phase_channels, cfg.window, cfg.width, cfg.siren_hidden, cfg.siren_omega)

    def forward(self, motion: torch.Tensor, music: torch.Tensor) -> PhaseParams:
        """Normalised motion (b, m, t, motion_dim) and embedded music (b, t, c) -> q(z) with fields (b, m, d)."""
        h = self.motion_in(motion)
        h = h + sinusoidal_positions(h.shape[-2], h.shape[-1], h.device, h.dtype)
        for block in self.blocks:
            h = block(h, block.cross_attn.project_kv(music))  # keys/values (b, h, t, e) shared by dancers
        h = self.norm(h)
        return self.phase(self.conv(h), h.mean(-2))
