"""Decoder p(motion | z, music): Transformer decoder blocks with the periodic curve as query and the
music as keys/values, a skip connection of the phase curve into every block, non-autoregressive
(a whole window in one pass), and a linear head to the frame vector.

The music keys/values of every block are computed once per track (:meth:`Decoder.music_kv`)
and shared by all dancers by broadcasting.
Legend: ``b`` tracks, ``m`` dancers, ``t`` frames, ``c`` width, ``d`` phase channels, ``h`` heads.
"""

from __future__ import annotations

import torch
from torch import nn

from troupe.config import ModelConfig
from troupe.model.layers import DecoderBlock, fp32_layer, sinusoidal_positions

KV = tuple[torch.Tensor, torch.Tensor]


class Decoder(nn.Module):
    def __init__(self, cfg: ModelConfig):
        super().__init__()
        curve_dim = cfg.phase_channels * (2 if cfg.quadrature else 1)  # see ModelConfig.quadrature
        self.curve_in = nn.Linear(curve_dim, cfg.width)
        self.skips = nn.ModuleList(nn.Linear(curve_dim, cfg.width) for _ in range(cfg.blocks))
        self.blocks = nn.ModuleList(DecoderBlock(cfg.width, cfg.heads, cfg.ff, cfg.dropout) for _ in range(cfg.blocks))
        self.norm = nn.LayerNorm(cfg.width)
        self.head = nn.Linear(cfg.width, cfg.motion_dim)

    def music_kv(self, music: torch.Tensor) -> list[KV]:
        """Embedded music (b, t, c) -> per block keys/values (b, h, t, e), shared by every dancer."""
        return [block.cross_attn.project_kv(music) for block in self.blocks]

    def forward(self, curve: torch.Tensor, music_kv: list[KV]) -> torch.Tensor:
        """Periodic curve (b, m, t, d), or (b, m, t, 2d) with its quadrature -> normalised motion (b, m, t, motion_dim)."""
        # the curve's projections and the head run in fp32 under autocast (see fp32_layer)
        h = fp32_layer(self.curve_in, curve)
        h = h + sinusoidal_positions(h.shape[-2], h.shape[-1], h.device, h.dtype)
        for block, skip, kv in zip(self.blocks, self.skips, music_kv):
            h = block(h + fp32_layer(skip, curve), kv)
        return fp32_layer(self.head, self.norm(h))
