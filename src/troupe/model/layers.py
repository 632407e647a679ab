"""Transformer building blocks with shareable music keys/values.

Cross-attention splits into :meth:`CrossAttention.project_kv` (run once per track)
and the attention itself, so every dancer of a group reuses the same music keys and
values by broadcasting instead of copying them.

Dropout is applied to every block's residual branches, not to the attention weights:
attention-weight dropout forces PyTorch's slow "math" attention path and drew a
(b, m, h, t, s) random mask per layer, a third of a CPU training step. The residual
dropout itself is :class:`Dropout`, whose mask is cheaper to draw than ``nn.Dropout``'s.

Legend: ``b`` batch (tracks), ``m`` dancers, ``t`` motion frames, ``s`` music frames,
``c`` width, ``h`` heads, ``e`` head size. Queries may carry extra leading dims
(``b, m``); keys/values are (b, h, s, e), one set per track.
"""

from __future__ import annotations

import functools
import math

import torch
import torch.nn.functional as F
from torch import nn


def fp32_layer(layer: nn.Module, x: torch.Tensor) -> torch.Tensor:
    """``layer(x)`` in float32 even under autocast: (..., a) -> float32 (..., b), for a linear layer or an MLP.

    For the thin layers at a model's edges (the inputs that carry measured quantities, the output
    head): bfloat16 keeps 3 significant digits, so a phase curve, a neighbour's trajectory in
    metres or a predicted velocity rounded to it moves the dance by millimetres to centimetres,
    while these layers are about 6 % of the paper preset's FLOPs per dancer-frame (mostly the
    decoder's curve skips). An fp32 input projection also keeps the residual stream that follows
    it in fp32 (autocast's bf16 block outputs are added to it).
    """
    with torch.autocast(x.device.type, enabled=False):
        return layer(x.float())


def sinusoidal_positions(length: int, width: int, device=None, dtype=torch.float32) -> torch.Tensor:
    """Fixed sinusoidal position codes (t, c) (Vaswani et al.), defined for any length.

    Cached per (length, width, device, dtype): generation asks for the same codes in every block
    of every window. The returned tensor is shared: do not modify it in place.
    """
    return _positions(int(length), int(width), torch.device(device) if device is not None else torch.device("cpu"),
                      dtype)


@functools.lru_cache(maxsize=64)
def _positions(length: int, width: int, device: torch.device, dtype: torch.dtype) -> torch.Tensor:
    pos = torch.arange(length, device=device, dtype=torch.float32)[:, None]
    div = torch.exp(torch.arange(0, width, 2, device=device, dtype=torch.float32) * (-math.log(10000.0) / width))
    out = torch.zeros(length, width, device=device)
    out[:, 0::2] = torch.sin(pos * div)
    out[:, 1::2] = torch.cos(pos * div[: width // 2])
    return out.to(dtype)


class Dropout(nn.Module):
    """Inverted dropout, a drop-in for ``nn.Dropout(p)`` (no parameters, identity in eval mode).

    The keep mask is read from 16-bit slices of 64-bit random integers instead of a Bernoulli
    draw per element: on this project's 2-core CPU, ``nn.Dropout``'s ``bernoulli_`` was a fifth
    of a tiny-preset training step (2.9 ms against 0.85 ms per (48, 120, 64) activation).
    The drop probability is ``p`` rounded to a multiple of 2^-16; kept values are scaled by
    1 / (1 - p) so the expectation is unchanged. Seeded by torch's global generator.
    """

    def __init__(self, p: float):
        super().__init__()
        if not 0.0 <= p < 1.0:
            raise ValueError(f"dropout probability must be in [0, 1), got {p}")
        self.p = float(p)
        self._threshold = int(round(self.p * 65536)) - 32768  # int16 values below it are dropped

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if not self.training or self.p == 0.0:
            return x
        n = x.numel()
        bits = torch.randint(-(2 ** 63), 2 ** 63 - 1, ((n + 3) // 4,), dtype=torch.int64, device=x.device)
        keep = bits.view(torch.int16)[:n].view(x.shape) >= self._threshold
        return x * (keep.to(x.dtype) * (1.0 / (1.0 - self.p)))

    def extra_repr(self) -> str:
        return f"p={self.p}"


def _split_heads(x: torch.Tensor, heads: int) -> torch.Tensor:
    """(..., t, c) -> (..., h, t, e)."""
    *lead, t, c = x.shape
    return x.reshape(*lead, t, heads, c // heads).transpose(-3, -2)


def _merge_heads(x: torch.Tensor) -> torch.Tensor:
    """(..., h, t, e) -> (..., t, c)."""
    *lead, h, t, e = x.shape
    return x.transpose(-3, -2).reshape(*lead, t, h * e)


class SelfAttention(nn.Module):
    """Multi-head self-attention over the frame axis of (..., t, c)."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        if width % heads:
            raise ValueError(f"width {width} is not divisible by {heads} heads")
        self.heads = heads
        self.qkv = nn.Linear(width, 3 * width)
        self.out = nn.Linear(width, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead, (t, c) = x.shape[:-2], x.shape[-2:]
        flat = x.reshape(-1, t, c)  # (B, t, c): 4D attention inputs keep the fused kernel
        q, k, v = (_split_heads(p, self.heads) for p in self.qkv(flat).chunk(3, dim=-1))
        y = F.scaled_dot_product_attention(q, k, v)
        return self.out(_merge_heads(y)).reshape(*lead, t, c)


class CrossAttention(nn.Module):
    """Multi-head attention from queries (..., t, c) to precomputed keys/values."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.kv = nn.Linear(width, 2 * width)
        self.out = nn.Linear(width, width)

    def project_kv(self, memory: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Memory (..., s, c) -> keys and values (..., h, s, e); compute once, reuse for all queries."""
        k, v = self.kv(memory).chunk(2, dim=-1)
        return _split_heads(k, self.heads), _split_heads(v, self.heads)

    def forward(self, x: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        """Queries (b, t, c) or (b, m, t, c) attend to keys/values (b, h, s, e) of their track.

        With dancers, their frames are folded into one query sequence of m * t rows: each
        row attends independently, so this equals per-dancer attention, while sharing
        the track's keys/values without copies and keeping the fast fused kernel.
        """
        if x.dim() == 4:
            b, m, t, c = x.shape
            return self.forward(x.reshape(b, m * t, c), kv).reshape(b, m, t, c)
        q = _split_heads(self.q(x), self.heads)
        return self.out(_merge_heads(F.scaled_dot_product_attention(q, kv[0], kv[1])))


class FeedForward(nn.Sequential):
    """Position-wise MLP c -> ff -> c with GELU."""

    def __init__(self, width: int, ff: int, dropout: float):
        super().__init__(nn.Linear(width, ff), nn.GELU(), Dropout(dropout), nn.Linear(ff, width))


class EncoderBlock(nn.Module):
    """Pre-norm Transformer encoder block: self-attention, feed-forward."""

    def __init__(self, width: int, heads: int, ff: int, dropout: float):
        super().__init__()
        self.norm1, self.norm2 = nn.LayerNorm(width), nn.LayerNorm(width)
        self.attn = SelfAttention(width, heads)
        self.ff = FeedForward(width, ff, dropout)
        self.drop = Dropout(dropout)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = x + self.drop(self.attn(self.norm1(x)))
        return x + self.drop(self.ff(self.norm2(x)))


class DecoderBlock(nn.Module):
    """Pre-norm Transformer decoder block: self-attention, cross-attention to memory, feed-forward.

    Non-causal: the whole window is produced in one pass.
    """

    def __init__(self, width: int, heads: int, ff: int, dropout: float):
        super().__init__()
        self.norm1, self.norm2, self.norm3 = nn.LayerNorm(width), nn.LayerNorm(width), nn.LayerNorm(width)
        self.self_attn = SelfAttention(width, heads)
        self.cross_attn = CrossAttention(width, heads)
        self.ff = FeedForward(width, ff, dropout)
        self.drop = Dropout(dropout)

    def forward(self, x: torch.Tensor, kv: tuple[torch.Tensor, torch.Tensor]) -> torch.Tensor:
        x = x + self.drop(self.self_attn(self.norm1(x)))
        x = x + self.drop(self.cross_attn(self.norm2(x), kv))
        return x + self.drop(self.ff(self.norm3(x)))


#: Beat-phase features per frame: sin and cos of one and of two cycles per beat.
BEAT_PHASE_DIM = 4
#: Beat interval (frames) assumed when a window holds fewer than two beats (120 bpm at 30 fps).
DEFAULT_BEAT_INTERVAL = 15.0


def beat_phase_features(beats: torch.Tensor, default_interval: float = DEFAULT_BEAT_INTERVAL) -> torch.Tensor:
    """Where each frame lies between beats: beat indicators (..., t) -> features (..., t, 4).

    ``beats`` is the music features' beat column (1.0 on beat frames). The beat phase
    ``phi`` is 0 on a beat and rises linearly to 1 at the next one; before the first beat and
    after the last it is extrapolated with the window's mean beat interval. Returns
    ``(sin 2 pi phi, cos 2 pi phi, sin 4 pi phi, cos 4 pi phi)``; all zeros where the window
    has no beat. It depends only on the neighbouring beats, so overlapping windows agree.
    """
    on = beats > 0.5
    t = on.shape[-1]
    dtype = beats.dtype if beats.is_floating_point() else torch.float32
    idx = torch.arange(t, device=beats.device, dtype=dtype).expand(on.shape)
    far = float(10 * t + 10)
    prev = torch.where(on, idx, torch.full_like(idx, -far)).cummax(-1).values
    nxt = torch.where(on, idx, torch.full_like(idx, far)).flip(-1).cummin(-1).values.flip(-1)
    count = on.sum(-1, keepdim=True).to(dtype)
    first = torch.where(on, idx, torch.full_like(idx, far)).amin(-1, keepdim=True)
    last = torch.where(on, idx, torch.full_like(idx, -far)).amax(-1, keepdim=True)
    mean_iv = torch.where(count >= 2, (last - first) / (count - 1).clamp_min(1.0),
                          torch.full_like(count, default_interval))
    has_prev, has_next = prev > -far / 2, nxt < far / 2
    interval = torch.where(has_prev & has_next & (nxt > prev), nxt - prev, mean_iv.expand(on.shape))
    phi = torch.where(has_prev, (idx - prev) / interval, 1.0 - (nxt - idx) / interval)
    ang = 2 * math.pi * phi
    feats = torch.stack((ang.sin(), ang.cos(), (2 * ang).sin(), (2 * ang).cos()), dim=-1)
    return feats * (count > 0).to(dtype)[..., None]


class MusicEmbedding(nn.Module):
    """Normalised music features (b, s, f) -> embeddings (b, s, c) with position codes.

    With ``beat_phase`` the beat-phase features of the raw beat column (see
    :func:`beat_phase_features`) are projected and added too.
    """

    def __init__(self, music_dim: int, width: int, dropout: float, beat_phase: bool = False):
        super().__init__()
        self.proj = nn.Linear(music_dim, width)
        self.beat_proj = nn.Linear(BEAT_PHASE_DIM, width) if beat_phase else None
        self.drop = Dropout(dropout)

    def forward(self, music: torch.Tensor, beats: torch.Tensor | None = None) -> torch.Tensor:
        """``music`` (b, s, f) normalised; ``beats`` (b, s) the raw beat column, needed with ``beat_phase``."""
        h = self.proj(music)
        if self.beat_proj is not None:
            if beats is None:
                raise ValueError("this music embedding reads the beat column: pass beats")
            h = h + self.beat_proj(beat_phase_features(beats).to(h.dtype))
        return self.drop(h + sinusoidal_positions(h.shape[-2], h.shape[-1], h.device, h.dtype))


class TemporalConv(nn.Module):
    """Two 1D convolutions over time (kernel 31, padding 15 in the paper): (..., t, c_in) -> (..., c_out, t)."""

    def __init__(self, width: int, out_channels: int, kernel: int):
        super().__init__()
        self.conv1 = nn.Conv1d(width, width, kernel, padding=kernel // 2)
        self.conv2 = nn.Conv1d(width, out_channels, kernel, padding=kernel // 2)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        lead, (t, c) = x.shape[:-2], x.shape[-2:]
        h = x.reshape(-1, t, c).transpose(1, 2)  # (B, c, t)
        h = self.conv2(F.elu(self.conv1(h)))
        return h.reshape(*lead, h.shape[-2], t)
