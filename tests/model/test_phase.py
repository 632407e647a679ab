import math

import pytest
import torch

from troupe.model.phase import (
    PhaseLayer,
    PhaseParams,
    SirenMLP,
    gaussian_kl,
    periodic_curve,
    phase_features,
    wrap_cycles,
)

T = 120


def _curves(amp, freq, offset, shift):
    t = torch.arange(T, dtype=torch.float64)
    return amp[:, None] * torch.sin(2 * math.pi * (freq[:, None] * t - shift[:, None])) + offset[:, None]


def _layer(d):
    return PhaseLayer(d, T, summary_dim=8, hidden=(16, 16), omega=30.0).double()


def test_spectrum_recovers_amplitude_frequency_offset_of_sinusoids():
    amp = torch.tensor([0.5, 1.0, 2.0, 0.1], dtype=torch.float64)
    freq = torch.tensor([3, 5, 12, 30], dtype=torch.float64) / T  # whole cycles per window
    offset = torch.tensor([0.0, -1.0, 0.3, 2.0], dtype=torch.float64)
    shift = torch.tensor([0.1, 0.25, 0.7, 0.9], dtype=torch.float64)
    a, f, b = _layer(4).spectrum(_curves(amp, freq, offset, shift))
    torch.testing.assert_close(a, amp, atol=1e-9, rtol=1e-7)
    torch.testing.assert_close(f, freq, atol=1e-9, rtol=0)
    torch.testing.assert_close(b, offset, atol=1e-9, rtol=0)


def test_shift_from_the_projection_and_atan2():
    freq = torch.tensor([4, 7, 9], dtype=torch.float64) / T
    shift = torch.tensor([0.05, 0.3, -0.4], dtype=torch.float64)
    layer = _layer(3)
    t = torch.arange(T, dtype=torch.float64)
    with torch.no_grad():  # the analytic projection: s_x = <L, sin>, s_y = -<L, cos>
        layer.shift_weight[..., 0] = -torch.cos(2 * math.pi * freq[:, None] * t)
        layer.shift_weight[..., 1] = torch.sin(2 * math.pi * freq[:, None] * t)
        layer.shift_bias.zero_()
    s = layer.shift(_curves(torch.ones(3, dtype=torch.float64), freq, torch.zeros(3, dtype=torch.float64), shift))
    torch.testing.assert_close(wrap_cycles(s - shift), torch.zeros(3, dtype=torch.float64), atol=1e-9, rtol=0)


def test_shift_projection_is_learnable():
    torch.manual_seed(0)
    layer = _layer(1)
    opt = torch.optim.Adam([layer.shift_weight, layer.shift_bias], lr=1e-2)
    freq = torch.full((64,), 6.0 / T, dtype=torch.float64)
    for _ in range(300):
        shift = torch.rand(64, dtype=torch.float64) - 0.5
        pred = layer.shift(_curves(torch.ones(64, dtype=torch.float64), freq, torch.zeros(64, dtype=torch.float64),
                                   shift)[:, None, :])[:, 0]
        loss = (1 - torch.cos(2 * math.pi * (pred - shift))).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()
    assert float(loss.detach()) < 1e-3


def test_forward_shapes_and_rejects_other_lengths():
    layer = PhaseLayer(5, T, summary_dim=8, hidden=(16, 16), omega=30.0)
    z = layer(torch.randn(2, 3, 5, T), torch.randn(2, 3, 8))
    for name in ("amp", "freq", "offset", "shift", "amp_log_std", "shift_log_std"):
        assert getattr(z, name).shape == (2, 3, 5)
    with pytest.raises(ValueError):
        layer(torch.randn(2, 5, T + 1), torch.randn(2, 8))


def _params(d=4, seed=0):
    g = torch.Generator().manual_seed(seed)
    return PhaseParams(*(torch.randn(2, d, generator=g) for _ in range(6)))


def test_periodic_curve_is_the_closed_form_for_any_frames():
    z = _params()
    curve = periodic_curve(z, 50)
    assert curve.shape == (2, 50, 4)
    t = torch.arange(50.0)[:, None]
    expected = z.amp[:, None] * torch.sin(2 * math.pi * (z.freq[:, None] * t - z.shift[:, None])) + z.offset[:, None]
    torch.testing.assert_close(curve, expected)
    # evaluating past a window continues the same curve
    torch.testing.assert_close(periodic_curve(z, 20, start=30.0), curve[:, 30:50], atol=1e-5, rtol=0)


def test_phase_features():
    z = _params()
    p = phase_features(z)
    assert p.shape == (2, 4, 2)
    torch.testing.assert_close(p.norm(dim=-1), z.amp.abs())
    torch.testing.assert_close(p[..., 0], z.amp * torch.sin(2 * math.pi * z.shift))
    assert phase_features(z, torch.arange(7.0)).shape == (2, 7, 4, 2)
    torch.testing.assert_close(phase_features(z, torch.zeros(1))[:, 0, :, 1], z.amp * torch.cos(2 * math.pi * z.shift))


def test_sampling_keeps_frequency_and_offset_and_is_seeded():
    z = _params()
    a = z.sample(torch.Generator().manual_seed(1))
    b = z.sample(torch.Generator().manual_seed(1))
    c = z.sample(torch.Generator().manual_seed(2))
    assert torch.equal(a.amp, b.amp) and not torch.equal(a.amp, c.amp)
    assert torch.equal(a.freq, z.freq) and torch.equal(a.offset, z.offset)
    assert torch.equal(z.sample(scale=0.0).shift, z.shift)


def test_gaussian_kl_properties():
    z = _params()
    torch.testing.assert_close(gaussian_kl(z, z), torch.zeros(2, 4), atol=1e-6, rtol=0)
    other = _params(seed=3)
    assert bool((gaussian_kl(z, other) > 0).all())
    # phases are circular: 0.99 and 0.01 cycles are close
    near = PhaseParams(z.amp, z.freq, z.offset, torch.full_like(z.shift, 0.99), z.amp_log_std, z.shift_log_std)
    far = PhaseParams(z.amp, z.freq, z.offset, torch.full_like(z.shift, 0.5), z.amp_log_std, z.shift_log_std)
    ref = PhaseParams(z.amp, z.freq, z.offset, torch.full_like(z.shift, 0.01), z.amp_log_std, z.shift_log_std)
    assert bool((gaussian_kl(near, ref) < gaussian_kl(far, ref)).all())


def test_siren_initialisation_bounds():
    mlp = SirenMLP(10, (512, 256), 3, omega=30.0)
    first, second = mlp.body[0].linear.weight, mlp.body[1].linear.weight
    assert float(first.detach().abs().max()) <= 1 / 10
    assert float(second.detach().abs().max()) <= math.sqrt(6 / 512) / 30
    assert mlp(torch.randn(4, 10)).shape == (4, 3)


def test_quadrature_curve_adds_the_cosine_of_the_same_phase():
    z = _params()
    both = periodic_curve(z, 50, quadrature=True)
    assert both.shape == (2, 50, 8)
    torch.testing.assert_close(both[..., :4], periodic_curve(z, 50))
    t = torch.arange(50.0)[:, None]
    cos = z.amp[:, None] * torch.cos(2 * math.pi * (z.freq[:, None] * t - z.shift[:, None]))
    torch.testing.assert_close(both[..., 4:], cos)
    # sin and cos parts (offset removed) lie on a circle of radius A: the paper's phase manifold
    torch.testing.assert_close((both[..., :4] - z.offset[:, None]).hypot(both[..., 4:]), z.amp.abs()[:, None].expand(2, 50, 4))
