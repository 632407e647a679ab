"""PDVAE training objective as named terms with weights from :class:`troupe.config.LossConfig`.

    L = L_rec + lambda_KL * KL(q(z|x,a) || p(z|a)) + lambda_csc * L_csc (+ prior_fb) + L_global

L_rec is smooth-L1 over the normalised frame blocks (rotations, root, positions,
velocities, contacts) plus forward-kinematics joint positions and velocities in metres.
``energy`` (off by default) matches each joint's kinetic statistics over the window, whatever
their timing: L1 between the reconstruction's and the data's RMS horizontal speed, RMS vertical
speed (m/s) and mean acceleration magnitude (m/s^2, divided by fps), per joint. Frame-wise
regression under uncertainty averages motion out, so a decoder trained on L_rec alone moves less
than the data; this term puts the missing energy back without asking for the exact phase.
With ``energy_relative`` the error is the log ratio of the statistics (:func:`energy_error`), so slow
joints and directions (knees and feet moving vertically) count as much as fast ones.
L_csc, for every pair (m, n) of real dancers of one group: KL(q^m || q^n) + ||P^m - P^n||^2,
P the 2D phase features. L_global = L_trans + L_vel for the global motion predictor;
``global_energy`` (off by default) is the predictor's counterpart of ``energy``: L1 between its
and the data's RMS horizontal root speed and RMS vertical root speed over the window (m/s), so
that a direction it cannot predict does not make it travel less.
Padded dancer slots (mask False) never contribute.
Legend: ``b`` tracks, ``m`` dancers, ``t`` frames, ``d`` phase channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from troupe.config import LossConfig
from troupe.constants import HORIZONTAL, UP
from troupe.model.global_motion import integrate
from troupe.model.pdvae import PDVAE, PDVAEOutput
from troupe.model.phase import PhaseParams, gaussian_kl, phase_features

#: smooth-L1 transition (metres) for the FK joint terms; errors above 5 cm are penalised linearly.
FK_BETA = 0.05
#: added to both sides' kinetic statistics (m/s) before the log ratio of ``loss.energy_relative``, so that a
#: nearly still joint is not an unbounded error.
ENERGY_FLOOR = 0.02


@dataclass
class LossResult:
    """``total`` is what is optimised; ``terms`` are the unweighted named terms; ``kl_per_channel`` (d,)."""

    total: torch.Tensor
    terms: dict[str, torch.Tensor]
    kl_per_channel: torch.Tensor


def _masked_mean(x: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean of x (b, m, ...) over real dancers (mask (b, m)) and all trailing dims."""
    per = x.reshape(*x.shape[:2], -1).mean(-1)
    w = mask.to(per.dtype)
    return (per * w).sum() / w.sum().clamp_min(1.0)


def _rms(squares: torch.Tensor, dim: int = -1, eps: float = 1e-6) -> torch.Tensor:
    """Root of the mean of squared values over ``dim`` (frames); ``eps`` keeps the gradient finite at 0."""
    return squares.mean(dim).add(eps).sqrt()


def kinetic_stats(joints: torch.Tensor, fps: int, eps: float = 1e-6) -> torch.Tensor:
    """Per-joint kinetic statistics of a window: joints (..., t, j, 3) metres -> (..., j, 3).

    Last axis: RMS horizontal speed (m/s), RMS vertical speed (m/s), mean acceleration
    magnitude divided by fps (m/s per frame), all over the t frames (t >= 3). The square roots
    of the AIST++ kinetic features' energies, so errors are in speed units; ``eps`` keeps the
    gradient of a still joint finite.
    """
    vel = (joints[..., 1:, :, :] - joints[..., :-1, :, :]) * fps
    acc = (vel[..., 1:, :, :] - vel[..., :-1, :, :]) * fps
    horizontal = _rms(vel[..., list(HORIZONTAL)].square().sum(-1), -2, eps)
    vertical = _rms(vel[..., UP].square(), -2, eps)
    expenditure = acc.square().sum(-1).add(eps).sqrt().mean(-2) / fps
    return torch.stack((horizontal, vertical, expenditure), dim=-1)


def energy_error(stats: torch.Tensor, stats_true: torch.Tensor, relative: bool = False) -> torch.Tensor:
    """Per-statistic error of :func:`kinetic_stats` (..., j, 3) against the data's, same shape.

    Absolute: |s - s_true| in m/s, so fast joints (wrists, feet moving horizontally) dominate.
    ``relative``: |log((s + f) / (s_true + f))| with f = :data:`ENERGY_FLOOR`, so a knee whose
    vertical speed is 60 % of the data's counts as much as a wrist at 60 %, however slow it is;
    feature-normalised metrics (FID_k, GMR) weigh the joints that way too.
    """
    if relative:
        return (stats.add(ENERGY_FLOOR).log() - stats_true.add(ENERGY_FLOOR).log()).abs()
    return (stats - stats_true).abs()


def _pair_terms(q: PhaseParams, mask: torch.Tensor) -> torch.Tensor:
    """Group consistency over all ordered pairs of real dancers -> scalar (mean over pairs)."""
    qm = q.index((slice(None), slice(None), None))  # (b, m, 1, d)
    qn = q.index((slice(None), None, slice(None)))  # (b, 1, m, d)
    kl = gaussian_kl(qm, qn).sum(-1)  # (b, m, m)
    pm, pn = phase_features(qm), phase_features(qn)  # (b, m, 1, d, 2), (b, 1, m, d, 2)
    dist = (pm - pn).square().sum((-1, -2))
    m = mask.shape[1]
    pair = mask[:, :, None] & mask[:, None, :] & ~torch.eye(m, dtype=torch.bool, device=mask.device)
    w = pair.to(kl.dtype)
    return ((kl + dist) * w).sum() / w.sum().clamp_min(1.0)


def pdvae_loss(model: PDVAE, out: PDVAEOutput, mask: torch.Tensor, cfg: LossConfig, step: int) -> LossResult:
    """All terms for one batch. ``mask`` (b, m) marks real dancers; ``step`` drives KL annealing."""
    layout = model.layout
    err = F.smooth_l1_loss(out.recon, out.target, reduction="none")  # (b, m, t, D)
    terms = {}
    for name, key in (("rot", "rot6d"), ("root", "root_trans"), ("positions", "positions"),
                      ("velocities", "velocities"), ("contacts", "contacts")):
        terms[name] = _masked_mean(err[..., layout.slices[key]], mask)

    recon_raw = model.motion_norm.denormalize(out.recon)
    target_raw = model.motion_norm.denormalize(out.target)
    joints = layout.to_joints(recon_raw)
    joints_true = layout.to_joints(target_raw)  # (b, m, t, 24, 3)
    terms["fk_joints"] = _masked_mean(F.smooth_l1_loss(joints, joints_true, reduction="none", beta=FK_BETA), mask)
    vel, vel_true = layout.velocity(joints), layout.velocity(joints_true)
    terms["fk_velocity"] = _masked_mean(
        F.smooth_l1_loss(vel, vel_true, reduction="none", beta=FK_BETA * layout.fps), mask) / layout.fps
    if cfg.energy > 0:
        terms["energy"] = _masked_mean(energy_error(kinetic_stats(joints, layout.fps),
                                                    kinetic_stats(joints_true, layout.fps), cfg.energy_relative), mask)

    prior = out.prior.index((slice(None), None))  # (b, 1, d) broadcasts over dancers
    kl_map = gaussian_kl(out.posterior, prior)  # (b, m, d)
    w = mask.to(kl_map.dtype)[..., None]
    kl_per_channel = (kl_map * w).sum((0, 1)) / w.sum().clamp_min(1.0)
    terms["kl"] = kl_per_channel.sum()
    terms["csc"] = _pair_terms(out.posterior, mask)
    t = model.cfg.window
    # F in cycles per window so both parts are O(1); smooth-L1 keeps early gradients bounded
    fb = (F.smooth_l1_loss(prior.freq.mul(t).expand_as(out.posterior.freq), out.posterior.freq.detach().mul(t),
                           reduction="none")
          + F.smooth_l1_loss(prior.offset.expand_as(out.posterior.offset), out.posterior.offset.detach(),
                             reduction="none"))
    terms["prior_fb"] = _masked_mean(fb, mask)

    # global motion predictor: L_trans (integrated path and height) + L_vel, L1 norms
    fps = layout.fps
    v_true = (out.root_path[..., 1:, :] - out.root_path[..., :-1, :]) * fps
    v_true = torch.cat((v_true, v_true[..., -1:, :]), dim=-2)
    terms["global_vel"] = _masked_mean((out.root_velocity - v_true).abs().sum(-1), mask)
    path = integrate(torch.zeros_like(out.root_path[..., 0, :]), out.root_velocity, fps)
    terms["global_trans"] = _masked_mean((path - out.root_path).abs().sum(-1)
                                         + (out.root_height - out.root_y).abs(), mask)

    if cfg.global_energy > 0:
        h_vel = (out.root_height[..., 1:] - out.root_height[..., :-1]) * fps  # (b, m, t - 1) m/s
        h_true = (out.root_y[..., 1:] - out.root_y[..., :-1]) * fps
        speeds = torch.stack((_rms(out.root_velocity.square().sum(-1)) - _rms(v_true.square().sum(-1)),
                              _rms(h_vel.square()) - _rms(h_true.square())), dim=-1)
        terms["global_energy"] = _masked_mean(speeds.abs(), mask)

    anneal = min(1.0, (step + 1) / cfg.kl_warmup_steps) if cfg.kl_warmup_steps > 0 else 1.0
    weights = {"rot": cfg.rot, "root": cfg.root, "positions": cfg.positions, "velocities": cfg.velocities,
               "contacts": cfg.contacts, "fk_joints": cfg.fk_joints, "fk_velocity": cfg.fk_velocity,
               "kl": cfg.kl * anneal, "csc": cfg.csc, "prior_fb": cfg.prior_fb,
               "global_trans": cfg.global_trans, "global_vel": cfg.global_vel, "energy": cfg.energy,
               "global_energy": cfg.global_energy}
    total = sum(weights[k] * v for k, v in terms.items())
    terms["rec"] = sum(terms[k] * weights[k] for k in ("rot", "root", "positions", "velocities", "contacts",
                                                        "fk_joints", "fk_velocity"))
    return LossResult(total=total, terms=terms, kl_per_channel=kl_per_channel.detach())


def joint_error_m(model: PDVAE, out: PDVAEOutput, mask: torch.Tensor) -> torch.Tensor:
    """Mean per-joint position error (m) of the reconstruction, over real dancers."""
    joints = model.layout.to_joints(model.motion_norm.denormalize(out.recon))
    joints_true = model.layout.to_joints(model.motion_norm.denormalize(out.target))
    return _masked_mean((joints - joints_true).norm(dim=-1), mask)

