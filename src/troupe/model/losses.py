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
``energy_grounded`` (off by default) asks the same of both sides' joints with every frame's heights taken
above its lowest foot joint (:func:`above_lowest_foot`): there a foot's vertical speed is how it lifts off while
another stands, and the pelvis's how the legs bend, which a window can otherwise fake by bouncing its
whole body (its root height moves every joint alike).
``prior_energy`` (off by default) asks the same of a decoding of a prior sample
(``PDVAEOutput.prior_recon``): the statistics do not depend on timing, so a dance decoded from the
music alone, as generation decodes, can and should match them too; its gradient reaches the prior.
With ``prior_energy_local`` both sides' floor positions are taken relative to the pelvis's in each
frame (:func:`floor_relative`): a decoding can then only match the data by moving its body, not by
travelling, which the global motion predictor and the root sway already take care of; with
``prior_energy_sway`` as well, the pelvis keeps the sway generation adds to the predictor's travel
(:func:`sway_relative`), so that sway is scored as generation shows it. With
``prior_energy_relative`` its error is the log ratio, as ``energy_relative`` makes ``energy``'s.
``prior_pose_range`` (off by default) keeps that decoding's poses within the batch data's: the hinge of each
joint's local rotation (its 6D components) beyond the range the batch's real frames span
(:func:`pose_range_error`), a joint limit learnt from the data. Matching energy by statistics alone lets a
prior sample reach poses no dancer takes (knees lifted past where any data lift them).
L_csc, for every pair (m, n) of real dancers of one group: KL(q^m || q^n) + ||P^m - P^n||^2,
P the 2D phase features. L_global = L_trans + L_vel for the global motion predictor;
``global_energy`` (off by default) is the predictor's counterpart of ``energy``: L1 between its
and the data's RMS horizontal root speed and RMS vertical root speed over the window (m/s), so
that a direction it cannot predict does not make it travel less. With ``global_from_prior`` the
predictor of some windows reads a decoded prior sample instead (:meth:`PDVAE.forward`); their dancers
(``PDVAEOutput.global_free``) have no true path, so L_global skips them and only ``global_energy``,
which asks for the data's speeds whatever the path, scores them.
Padded dancer slots (mask False) never contribute.
Legend: ``b`` tracks, ``m`` dancers, ``t`` frames, ``d`` phase channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F

from troupe.config import LossConfig
from troupe.metrics.kinetic import HORIZONTAL, UP
from troupe.model.global_motion import integrate, root_sway
from troupe.model.modes import mode_nll
from troupe.model.pdvae import PDVAE, PDVAEOutput
from troupe.model.phase import PhaseParams, gaussian_kl, phase_features
from troupe.skeleton import lowest_foot_height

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


def pose_range_error(rot6d: torch.Tensor, rot6d_true: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """How far poses leave the data's range: rot6d (b, m, t, c) and rot6d_true (b, m, t, c), the
    denormalised 6D local rotations (c = 6 per joint), mask (b, m) real dancers -> (b, m, t).

    Per component, the range is the minimum and maximum over all the real dancers' frames of
    ``rot6d_true`` (constants: no gradient reaches the data); a frame's error is the sum over
    components of how far it lies outside, 0 inside.
    """
    real = rot6d_true[mask]  # (n, t, c)
    if real.numel() == 0:
        return rot6d.new_zeros(rot6d.shape[:-1])
    flat = real.detach().reshape(-1, real.shape[-1])
    lo, hi = flat.min(0).values, flat.max(0).values
    return (F.relu(rot6d - hi) + F.relu(lo - rot6d)).sum(-1)


def floor_relative(joints: torch.Tensor) -> torch.Tensor:
    """Joints (..., t, j, 3) m with each frame's floor coordinates taken relative to the pelvis's
    (joint 0); heights are left as they are."""
    out = joints.clone()
    out[..., list(HORIZONTAL)] = joints[..., list(HORIZONTAL)] - joints[..., :1, list(HORIZONTAL)]
    return out


def sway_relative(joints: torch.Tensor, fps: int) -> torch.Tensor:
    """Joints (..., t, j, 3) m with the pelvis's floor path replaced by its sway, as generation composes it:
    every frame's floor coordinates taken relative to the pelvis's, plus the integrated fast part of the
    pelvis's velocity (:func:`troupe.model.global_motion.root_sway`, from 0 at the first frame); heights are
    left as they are. Travel is gone, the steps' and weight shifts' sway that generation adds to the global
    predictor's travel is kept."""
    pelvis = joints[..., 0, list(HORIZONTAL)]  # (..., t, 2)
    sway = integrate(torch.zeros_like(pelvis[..., 0, :]), root_sway(pelvis, fps), fps)
    out = joints.clone()
    out[..., list(HORIZONTAL)] = joints[..., list(HORIZONTAL)] - (pelvis - sway)[..., None, :]
    return out


def above_lowest_foot(joints: torch.Tensor) -> torch.Tensor:
    """Joints (..., t, j, 3) m with each frame's heights taken above that frame's lowest foot joint
    (:func:`troupe.skeleton.lowest_foot_height`), floor coordinates left as they are: the frame in which the
    synthetic data are made (the pelvis height solved from the lowest foot) and real dancers stand."""
    out = joints.clone()
    out[..., UP] = joints[..., UP] - lowest_foot_height(joints)[..., None]
    return out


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
    if cfg.energy > 0 or (cfg.prior_energy > 0 and not cfg.prior_energy_local):
        stats_true = kinetic_stats(joints_true, layout.fps)
    if cfg.energy > 0:
        terms["energy"] = _masked_mean(energy_error(kinetic_stats(joints, layout.fps), stats_true,
                                                    cfg.energy_relative), mask)
    if cfg.energy_grounded > 0:
        terms["energy_grounded"] = _masked_mean(energy_error(kinetic_stats(above_lowest_foot(joints), layout.fps),
                                                             kinetic_stats(above_lowest_foot(joints_true), layout.fps),
                                                             cfg.energy_relative), mask)
    if cfg.prior_energy > 0:
        if out.prior_recon is None:
            raise ValueError("loss.prior_energy needs the forward pass run with decode_prior=True")
        joints_prior = layout.to_joints(model.motion_norm.denormalize(out.prior_recon))
        if cfg.prior_energy_local and cfg.prior_energy_sway:
            joints_prior = sway_relative(joints_prior, layout.fps)
            stats_prior_true = kinetic_stats(sway_relative(joints_true, layout.fps), layout.fps)
        elif cfg.prior_energy_local:
            joints_prior = floor_relative(joints_prior)
            stats_prior_true = kinetic_stats(floor_relative(joints_true), layout.fps)
        else:
            stats_prior_true = stats_true
        terms["prior_energy"] = _masked_mean(energy_error(kinetic_stats(joints_prior, layout.fps), stats_prior_true,
                                                          cfg.prior_energy_relative), mask)
    if cfg.prior_pose_range > 0:
        if out.prior_recon is None:
            raise ValueError("loss.prior_pose_range needs the forward pass run with decode_prior=True")
        rot = layout.slices["rot6d"]
        prior_raw = model.motion_norm.denormalize(out.prior_recon)
        terms["prior_pose_range"] = _masked_mean(pose_range_error(prior_raw[..., rot], target_raw[..., rot], mask),
                                                 mask)

    prior = out.prior.index((slice(None), None))  # (b, 1, d) broadcasts over dancers
    kl_map = gaussian_kl(out.posterior, prior)  # (b, m, d)
    w = mask.to(kl_map.dtype)[..., None]
    kl_per_channel = (kl_map * w).sum((0, 1)) / w.sum().clamp_min(1.0)
    terms["kl"] = kl_per_channel.clamp_min(cfg.free_bits).sum() if cfg.free_bits > 0 else kl_per_channel.sum()
    terms["csc"] = _pair_terms(out.posterior, mask)
    t = model.cfg.window
    # F in cycles per window so both parts are O(1); smooth-L1 keeps early gradients bounded
    fb = (F.smooth_l1_loss(prior.freq.mul(t).expand_as(out.posterior.freq), out.posterior.freq.detach().mul(t),
                           reduction="none")
          + F.smooth_l1_loss(prior.offset.expand_as(out.posterior.offset), out.posterior.offset.detach(),
                             reduction="none"))
    terms["prior_fb"] = _masked_mean(fb, mask)
    if cfg.prior_modes > 0:
        if out.prior_modes is None:
            raise ValueError("loss.prior_modes needs a model with model.prior_modes > 1")
        # the posterior's F and B are the targets, as for prior_fb: (b, m, d) against modes (b, K[, d])
        terms["prior_modes"] = _masked_mean(mode_nll(out.prior_modes, out.posterior.freq.detach(),
                                                     out.posterior.offset.detach(), t), mask)

    # global motion predictor: L_trans (integrated path and height) + L_vel, L1 norms
    fps = layout.fps
    v_true = (out.root_path[..., 1:, :] - out.root_path[..., :-1, :]) * fps
    v_true = torch.cat((v_true, v_true[..., -1:, :]), dim=-2)
    # dancers whose predictor read a decoded prior sample have no true path: only global_energy scores them
    path_mask = mask if out.global_free is None else mask & ~out.global_free
    terms["global_vel"] = _masked_mean((out.root_velocity - v_true).abs().sum(-1), path_mask)
    path = integrate(torch.zeros_like(out.root_path[..., 0, :]), out.root_velocity, fps)
    terms["global_trans"] = _masked_mean((path - out.root_path).abs().sum(-1)
                                         + (out.root_height - out.root_y).abs(), path_mask)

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
               "global_energy": cfg.global_energy, "energy_grounded": cfg.energy_grounded,
               "prior_energy": cfg.prior_energy, "prior_pose_range": cfg.prior_pose_range,
               "prior_modes": cfg.prior_modes}
    total = sum(weights[k] * v for k, v in terms.items())
    terms["rec"] = sum(terms[k] * weights[k] for k in ("rot", "root", "positions", "velocities", "contacts",
                                                        "fk_joints", "fk_velocity"))
    return LossResult(total=total, terms=terms, kl_per_channel=kl_per_channel.detach())


def joint_error_m(model: PDVAE, out: PDVAEOutput, mask: torch.Tensor) -> torch.Tensor:
    """Mean per-joint position error (m) of the reconstruction, over real dancers."""
    joints = model.layout.to_joints(model.motion_norm.denormalize(out.recon))
    joints_true = model.layout.to_joints(model.motion_norm.denormalize(out.target))
    return _masked_mean((joints - joints_true).norm(dim=-1), mask)

