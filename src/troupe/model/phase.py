"""The variational phase manifold: FFT phase layer, Siren spread predictor, periodic curves.

For latent curves L of ``d`` channels over ``t`` frames (c = rFFT over time,
K = floor(t/2), f_j = j / t cycles per frame)::

    p_j = (2/t) |c_j|^2  (j >= 1)     A = sqrt((2/t) sum_j p_j)     F = sum_j f_j p_j / sum_j p_j
    B = Re(c_0) / t                    S = atan2(s_y, s_x) / (2 pi),  (s_y, s_x) = FC_i(L_i)

A and S get Gaussian spreads from a Siren MLP; F and B are deterministic (sampling
them made group motion incoherent, per the paper). The periodic reconstruction is
``A sin(2 pi (F t - S)) + B``, a closed form defined for any t. Units: F in cycles
per frame, S in cycles, t in frames.
Legend: ``...`` batch dims (tracks, dancers), ``d`` phase channels, ``t`` frames.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import nn

LOG_STD_MIN, LOG_STD_MAX = -7.0, 2.0
INIT_LOG_STD = math.log(0.05)


@dataclass
class PhaseParams:
    """A distribution over z = {A, F, B, S}; every field is (..., d).

    ``amp_log_std`` / ``shift_log_std`` are the natural-log standard deviations of A and S.
    """

    amp: torch.Tensor
    freq: torch.Tensor
    offset: torch.Tensor
    shift: torch.Tensor
    amp_log_std: torch.Tensor
    shift_log_std: torch.Tensor

    def sample(self, generator: torch.Generator | None = None, scale: float = 1.0) -> "PhaseParams":
        """Reparameterised sample: A and S drawn, F and B kept; spreads become -inf (a point)."""
        shape, dev, dt = self.amp.shape, self.amp.device, self.amp.dtype
        eps_a = torch.randn(shape, generator=generator, device=dev, dtype=dt)
        eps_s = torch.randn(shape, generator=generator, device=dev, dtype=dt)
        return PhaseParams(
            amp=self.amp + scale * self.amp_log_std.exp() * eps_a,
            freq=self.freq,
            offset=self.offset,
            shift=self.shift + scale * self.shift_log_std.exp() * eps_s,
            amp_log_std=torch.full_like(self.amp, -math.inf),
            shift_log_std=torch.full_like(self.amp, -math.inf),
        )

    def per_dancer(self, n: int) -> "PhaseParams":
        """Fields (..., d) -> (..., n, d) views: the same distribution for each of n dancers."""
        return PhaseParams(*(getattr(self, f).unsqueeze(-2).expand(*self.amp.shape[:-1], n, self.amp.shape[-1])
                             for f in _FIELDS))

    def to(self, dtype: torch.dtype) -> "PhaseParams":
        """Every field in ``dtype``."""
        return PhaseParams(*(getattr(self, f).to(dtype) for f in _FIELDS))

    def index(self, idx) -> "PhaseParams":
        """Index every field along its leading dims."""
        return PhaseParams(*(getattr(self, f)[idx] for f in _FIELDS))


_FIELDS = ("amp", "freq", "offset", "shift", "amp_log_std", "shift_log_std")


def unison_noise(own: torch.Tensor, common: torch.Tensor, unison: float) -> torch.Tensor:
    """Dancers' standard normal draws (n, d) that share ``unison`` of their variance.

    ``sqrt(unison) * common + sqrt(1 - unison) * own``: each row is still N(0, 1) per channel, so
    every dancer alone is drawn exactly as the prior says, while any two dancers' draws now
    correlate by ``unison`` (0: independent, the paper's sampling; 1: one draw for the group).

    Args:
        own: (n, d) each dancer's independent N(0, 1) draws.
        common: (d,) the group's N(0, 1) draw.
        unison: in [0, 1].
    """
    return math.sqrt(unison) * common + math.sqrt(1.0 - unison) * own


def dancer_noise(n: int, d: int, seed: int, temperature: float = 1.0,
                 unison: float = 0.0) -> tuple[torch.Tensor, torch.Tensor]:
    """Generation's standard normal draws (n, d) for the amplitudes and the phase shifts of n dancers over d
    channels, drawn once per dance (a dancer keeps its style from window to window), shared by ``unison``
    (:func:`unison_noise`) and scaled by ``temperature``. The same seed gives the same draws."""
    g = torch.Generator().manual_seed(int(seed))
    eps_a, eps_s = torch.randn(n, d, generator=g), torch.randn(n, d, generator=g)
    if unison > 0:  # drawn after the rest, so that unison 0 is the independent draws bit for bit
        eps_a = unison_noise(eps_a, torch.randn(d, generator=g), unison)
        eps_s = unison_noise(eps_s, torch.randn(d, generator=g), unison)
    return temperature * eps_a, temperature * eps_s


def wrap_cycles(x: torch.Tensor) -> torch.Tensor:
    """Wrap phase differences (cycles) into [-0.5, 0.5)."""
    return torch.remainder(x + 0.5, 1.0) - 0.5


def window_shift(prior: PhaseParams, prev: tuple[PhaseParams, int] | None, s: int, eps_s: torch.Tensor,
                 w: int) -> torch.Tensor:
    """Generation's phase shifts (n, d) for the window of ``w`` frames starting at frame ``s``.

    The first window (``prev`` None): the prior's sample with standard normal draws ``eps_s``
    (n, d). Later ones keep the phase continuous: a window's phase at global frame tau is
    F (tau - s) - S, and the new S makes it equal the previous window's (``prev`` = its latents
    and start frame) at the middle of their overlap.
    """
    if prev is None:
        return prior.shift + prior.shift_log_std.exp() * eps_s
    z0, s0 = prev
    mid = (s + s0 + w) / 2.0
    return wrap_cycles(prior.freq * (mid - s) - z0.freq * (mid - s0) + z0.shift)


def window_latents(prior: PhaseParams, eps_a: torch.Tensor, eps_s: torch.Tensor,
                   prev: tuple[PhaseParams, int] | None, s: int, w: int) -> PhaseParams:
    """The dancers' phase parameters (n, d) of the window starting at frame ``s``: the window's prior (d,)
    sampled with the dancers' draws ``eps_a`` / ``eps_s`` (n, d) (:func:`dancer_noise`), its phase shifts
    continuing the previous window's (:func:`window_shift`)."""
    n = len(eps_a)
    return PhaseParams(amp=prior.amp + prior.amp_log_std.exp() * eps_a, freq=prior.freq.expand(n, -1),
                       offset=prior.offset.expand(n, -1), shift=window_shift(prior, prev, s, eps_s, w),
                       amp_log_std=prior.amp_log_std.expand(n, -1), shift_log_std=prior.shift_log_std.expand(n, -1))


def periodic_curve(z: PhaseParams, frames: int | torch.Tensor, start: float = 0.0,
                   quadrature: bool = False) -> torch.Tensor:
    """``A sin(2 pi (F t - S)) + B`` at t = start, start+1, ... -> (..., t, d).

    ``frames`` is a frame count or an explicit tensor of times (frames), so a window
    can be evaluated anywhere on the curve (e.g. past the training window). With
    ``quadrature`` the curve is followed by ``A cos(2 pi (F t - S))``: (..., t, 2d).
    """
    t = frames if torch.is_tensor(frames) else torch.arange(frames, device=z.amp.device, dtype=z.amp.dtype) + start
    t = t.to(z.amp.dtype)[:, None]  # (t, 1)
    arg = 2 * math.pi * (z.freq.unsqueeze(-2) * t - z.shift.unsqueeze(-2))
    amp = z.amp.unsqueeze(-2)
    curve = amp * torch.sin(arg) + z.offset.unsqueeze(-2)
    return torch.cat((curve, amp * torch.cos(arg)), dim=-1) if quadrature else curve


def phase_features(z: PhaseParams, t: torch.Tensor | None = None) -> torch.Tensor:
    """2D phase features (..., d, 2) = (A sin 2 pi S, A cos 2 pi S).

    With ``t`` (frames, shape (t,)) the phase advances with the curve:
    (A sin 2 pi (F t - S), A cos 2 pi (F t - S)) -> (..., t, d, 2), the manifold the
    paper plots (Fig. 2).
    """
    if t is None:
        ang = 2 * math.pi * z.shift
        return torch.stack((z.amp * torch.sin(ang), z.amp * torch.cos(ang)), dim=-1)
    ang = 2 * math.pi * (z.freq.unsqueeze(-2) * t.to(z.amp.dtype)[:, None] - z.shift.unsqueeze(-2))
    amp = z.amp.unsqueeze(-2)
    return torch.stack((amp * torch.sin(ang), amp * torch.cos(ang)), dim=-1)


class SineLayer(nn.Module):
    """``sin(omega * (W x + b))`` with Siren's initialisation (Sitzmann et al. 2020)."""

    def __init__(self, fan_in: int, fan_out: int, omega: float, first: bool):
        super().__init__()
        self.omega = omega
        self.linear = nn.Linear(fan_in, fan_out)
        bound = 1.0 / fan_in if first else math.sqrt(6.0 / fan_in) / omega
        nn.init.uniform_(self.linear.weight, -bound, bound)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return torch.sin(self.omega * self.linear(x))


class SirenMLP(nn.Module):
    """The paper's MLP phase predictor: sine-activated hidden layers (512, 256), then a linear head."""

    def __init__(self, fan_in: int, hidden: tuple[int, ...], fan_out: int, omega: float = 30.0):
        super().__init__()
        sizes = (fan_in, *hidden)
        self.body = nn.Sequential(*(SineLayer(a, b, omega, first=i == 0) for i, (a, b) in enumerate(zip(sizes, sizes[1:]))))
        self.head = nn.Linear(sizes[-1], fan_out)
        bound = math.sqrt(6.0 / sizes[-1]) / omega
        nn.init.uniform_(self.head.weight, -bound, bound)
        nn.init.zeros_(self.head.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.body(x))


class PhaseLayer(nn.Module):
    """Latent curves (..., d, t) plus a summary (..., c) -> :class:`PhaseParams` over d channels.

    The phase shift uses a per-channel linear map FC_i: R^t -> R^2, applied to all
    channels at once with one einsum. The spreads come from a Siren MLP over the
    summary vector (the pooled Transformer features).
    """

    def __init__(self, channels: int, frames: int, summary_dim: int, hidden: tuple[int, ...], omega: float):
        super().__init__()
        self.channels, self.frames = channels, frames
        self.shift_weight = nn.Parameter(torch.empty(channels, frames, 2))
        self.shift_bias = nn.Parameter(torch.zeros(channels, 2))
        nn.init.uniform_(self.shift_weight, -1 / math.sqrt(frames), 1 / math.sqrt(frames))
        self.spread = SirenMLP(summary_dim, hidden, 2 * channels, omega)
        # start with narrow spreads (std 0.05): with std 1 a sampled S is uniform noise over the
        # cycle and the decoder first learns to ignore z, a path to posterior collapse
        nn.init.constant_(self.spread.head.bias, INIT_LOG_STD)

    def spectrum(self, curves: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Amplitude, frequency and offset (..., d) of curves (..., d, t) from the rFFT (method.md)."""
        t = curves.shape[-1]
        work = curves.float() if curves.dtype in (torch.float16, torch.bfloat16) else curves  # rFFT needs fp32+
        coeffs = torch.fft.rfft(work, dim=-1)
        power = (2.0 / t) * coeffs[..., 1:].abs().square()  # (..., d, K)
        amp = torch.sqrt((2.0 / t) * power.sum(-1) + 1e-12)
        freqs = torch.arange(1, power.shape[-1] + 1, device=power.device, dtype=power.dtype) / t  # f_j = j / t
        freq = (freqs * power).sum(-1) / (power.sum(-1) + 1e-12)
        offset = coeffs[..., 0].real / t
        return amp.to(curves.dtype), freq.to(curves.dtype), offset.to(curves.dtype)

    def shift(self, curves: torch.Tensor) -> torch.Tensor:
        """Phase shift S (..., d) in cycles, from the per-channel projection and atan2."""
        sy_sx = torch.einsum("...dt,dtk->...dk", curves, self.shift_weight) + self.shift_bias
        return torch.atan2(sy_sx[..., 0], sy_sx[..., 1]) / (2 * math.pi)

    def forward(self, curves: torch.Tensor, summary: torch.Tensor) -> PhaseParams:
        if curves.shape[-2:] != (self.channels, self.frames):
            raise ValueError(f"phase layer expects (..., {self.channels}, {self.frames}) curves, got {tuple(curves.shape)}")
        amp, freq, offset = self.spectrum(curves)
        log_std = self.spread(summary).clamp(LOG_STD_MIN, LOG_STD_MAX)
        amp_ls, shift_ls = log_std.chunk(2, dim=-1)
        return PhaseParams(amp=amp, freq=freq, offset=offset, shift=self.shift(curves),
                           amp_log_std=amp_ls, shift_log_std=shift_ls)


def gaussian_kl(q: PhaseParams, p: PhaseParams) -> torch.Tensor:
    """KL(q || p) per channel (..., d) over the stochastic parts A and S (nats).

    The S difference is wrapped to [-0.5, 0.5) cycles: phases are circular.
    """
    def kl(mu_q, ls_q, mu_p, ls_p):
        return ls_p - ls_q + (torch.exp(2 * ls_q) + mu_q.sub(mu_p).square()) / (2 * torch.exp(2 * ls_p)) - 0.5

    return (kl(q.amp, q.amp_log_std, p.amp, p.amp_log_std)
            + kl(wrap_cycles(q.shift - p.shift), q.shift_log_std, torch.zeros_like(p.shift), p.shift_log_std))
