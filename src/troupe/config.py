"""Typed, nested configuration: one dataclass tree drives the model, losses, data and training.

Presets are named values of :class:`TrainConfig`. A config is saved as plain data in
every checkpoint and rebuilt from it on load; an unknown key is an error, so a
checkpoint can never silently build another architecture.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from troupe.errors import TroupeError


@dataclass(frozen=True)
class ModelConfig:
    """PDVAE sizes. Paper: 5 blocks, width 512, 8 heads, feed-forward 512, dropout 0.1, 256 phase channels,
    conv kernel 31 (padding 15, a one-second receptive field at 30 fps), Siren MLP (512, 256).

    The global motion predictor has 3 decoder blocks and reads ``neighbours`` (k, not stated
    by the paper) neighbour trajectories through a 5-layer MLP to 512-d vectors.

    ``window`` is the frame count the phase layer's per-channel projection is built for:
    the model encodes and decodes windows of exactly this length (longer music is
    generated as overlapping windows).

    Additions to the paper's architecture, off by default so that older checkpoints load as
    they were trained and the ``paper`` preset stays the paper's; the ``tiny`` preset turns on
    the first two:

    * ``quadrature``: the decoder reads each phase channel's curve ``A sin(2 pi (F t - S)) + B``
      together with its quadrature ``A cos(2 pi (F t - S))``, the 2D phase manifold the paper
      plots, so a frame knows locally whether its channel is rising or falling. Measured: a tiny
      model overfitting 8 training windows matched the motion's spread over time after ~150
      steps with it and not after 300 without.
    * ``beat_phase``: the music embedding also reads where each frame lies between the beats of
      the music's beat column (sin and cos of one and two cycles per beat), so beat-locked moves
      need no attention over the beat track to find their timing.
    * ``global_music``: the global motion predictor also reads the music embedding, frame by
      frame (added to its queries through a zero-initialised projection, so a model trained
      without it continues unchanged). Without it, only the local motion and the neighbours'
      paths say when a dancer travels; in data where formations change with the music's
      sections while the legs keep dancing, that leaves the travel unpredictable. Measured on the
      synthetic data (README, Training): validation velocity error 0.221 -> 0.180 m/s, generated
      root speeds unchanged.
    * ``prior_modes``: K > 1 gives the prior a mixture of K candidate frequency / offset sets,
      one taken by each dancer (:mod:`troupe.model.modes`), where the paper's prior gives the
      whole group one. Fitted to a trained model by ``troupe fit-modes`` (or trained with
      ``loss.prior_modes``). Measured on the shipped model with 16 modes (checkpoints/README.md):
      mixed, so not shipped: the held-out set's FID_k and GMR improve, its FID_g and foot
      contact and the validation split's FID_k get worse.
    * ``prior_bank``: M > 0 draws the K = ``prior_modes`` candidates from a memory of M training
      dancer-windows instead of a head: the posterior F and B of the K whose music is nearest
      (:class:`troupe.model.modes.PriorBank`); dancer i takes the (i mod K)-th nearest. Filled by
      ``troupe fit-modes --bank``; a model with a bank is not trained further (its rows are its
      encoder's posteriors). Measured on the shipped model (checkpoints/README.md): better than
      the paper's prior on one 40-group held-out set, worse on a fresh one, so not shipped.
    * ``mode_group`` and ``mode_scale``: how generation samples a model with modes (training and
      ``troupe fit-modes``'s fit ignore them; ``troupe fit-modes --group --scale`` sets them).
      ``mode_group``: the whole group draws one place in the mixture, so its dancers take the same
      mode in every window (a real group's dancers share their moves), instead of one draw per
      dancer. ``mode_scale``: each chosen mode's F and B are taken that fraction of the way from the
      prior's own to the mode's (1: the mode's; 0: the paper's prior). Measured on the shipped
      model (checkpoints/README.md): a group draw restores the data's spread from group to group,
      which per-dancer draws average out, but at full scale sends the pelvises sideways; at 0.5 it is
      better than the paper's prior on two held-out sets, worse on a third and the validation split:
      not shipped.
    """

    width: int = 512
    blocks: int = 5
    heads: int = 8
    ff: int = 512
    dropout: float = 0.1
    phase_channels: int = 256
    conv_kernel: int = 31
    siren_hidden: tuple[int, ...] = (512, 256)
    siren_omega: float = 30.0
    window: int = 240
    global_blocks: int = 3
    neighbours: int = 4
    neighbour_hidden: int = 512
    neighbour_dim: int = 512
    motion_dim: int = 295
    music_dim: int = 35
    fps: int = 30
    quadrature: bool = False
    beat_phase: bool = False
    global_music: bool = False
    prior_modes: int = 0
    prior_bank: int = 0
    mode_group: bool = False
    mode_scale: float = 1.0


@dataclass(frozen=True)
class LossConfig:
    """Weights of the named loss terms (paper: lambda_KL 5e-4, lambda_csc 1e-4).

    Not stated by the paper, chosen here: the split of the reconstruction into
    rotation / root / position / velocity / contact terms and FK joint terms (all
    smooth-L1, as the paper's L_rec), ``prior_fb`` (the prior must also predict the
    deterministic frequency and offset; the posterior's are its detached target),
    ``kl_warmup_steps`` (linear KL annealing) and ``free_bits`` (nats per channel
    below which the KL is not pushed down), both against posterior collapse, and ``energy``
    (per-joint kinetic statistics matched over each window; 0 leaves the term out) and
    ``global_energy`` (the same for the global predictor's root speeds) and ``prior_energy`` (the
    same for a decoding of a prior sample; costs a second decoder pass per step), with
    ``prior_energy_local`` on joints whose floor position is taken relative to the pelvis's in
    every frame (heights stay absolute), so that matching it cannot be done by travelling (with
    ``prior_energy_sway`` too, the pelvis keeps the sway generation adds, which is then scored);
    ``energy_relative`` makes ``energy``'s error a log ratio, so slow joints count as much as fast ones
    (and ``energy_grounded``'s), ``prior_energy_relative`` ``prior_energy``'s; ``prior_pose_range`` weighs how far
    that prior decoding's local joint rotations leave the range the batch's data span
    (:func:`troupe.model.losses.pose_range_error`); ``energy_grounded`` weighs
    the same statistics on joints whose heights are taken above each frame's lowest foot joint (:func:`troupe.model.losses.above_lowest_foot`);
    ``prior_modes`` weighs the prior modes' mixture likelihood of each dancer's posterior frequencies
    and offsets (:func:`troupe.model.modes.mode_nll`; needs ``model.prior_modes`` > 1).
    ``global_from_recon`` (0..1, not a weight) is the fraction of dancers, drawn per window, whose global
    motion predictor reads the decoder's reconstruction instead of the true local motion, scored
    with the reconstruction's bounce added to its height as generation adds the decoder's
    (:meth:`troupe.model.pdvae.PDVAE.forward`); 0, the paper's teacher forcing, by default.
    ``global_from_prior`` (0..1, not a weight) is the fraction of windows whose predictor reads a
    decoding of a prior sample drawn as generation draws it (prior modes included): motion it meets
    at generation time and never in teacher forcing. Such motion has no true path, so only
    ``global_energy`` (which must then be > 0) scores those windows, asking for the data's root speeds.
    """

    rot: float = 1.0
    root: float = 1.0
    positions: float = 1.0
    velocities: float = 1.0
    contacts: float = 0.5
    fk_joints: float = 1.0
    fk_velocity: float = 1.0
    kl: float = 5e-4
    csc: float = 1e-4
    prior_fb: float = 0.1
    global_trans: float = 1.0
    global_vel: float = 1.0
    kl_warmup_steps: int = 1000
    free_bits: float = 0.0
    energy: float = 0.0
    global_energy: float = 0.0
    prior_energy: float = 0.0
    prior_energy_local: bool = False
    prior_energy_sway: bool = False
    energy_relative: bool = False
    prior_energy_relative: bool = False
    prior_pose_range: float = 0.0
    energy_grounded: float = 0.0
    prior_modes: float = 0.0
    global_from_recon: float = 0.0
    global_from_prior: float = 0.0


@dataclass(frozen=True)
class DataConfig:
    """Training windows: ``max_dancers`` per group window (GCD used up to 5), stride defaults to half a window."""

    max_dancers: int = 5
    stride: int | None = None
    val_split: str = "val"


@dataclass(frozen=True)
class OptimConfig:
    """Adam (paper: a fixed learning rate of 1e-4, batch 32 per GPU).

    ``schedule`` ``"constant"`` keeps ``lr`` (the paper's); ``"cosine"`` warms up linearly over
    ``warmup_steps`` and then decays along a half cosine to ``min_lr_fraction * lr`` at ``max_steps``.
    ``train_only`` names the parts of the model the optimizer updates (of
    :data:`troupe.model.pdvae.PARTS`, e.g. ``("prior",)`` to fit the prior to a fixed decoder);
    empty, the default, trains them all.
    """

    lr: float = 1e-4
    batch_size: int = 32
    weight_decay: float = 0.0
    grad_clip: float = 1.0  # gradient-norm clip; 0 turns clipping off
    max_nonfinite_steps: int = 20  # stop the run when more steps than this had a NaN / inf loss
    max_steps: int = 100_000
    val_every: int = 500
    num_workers: int = 0
    schedule: str = "constant"
    warmup_steps: int = 0
    min_lr_fraction: float = 0.1
    train_only: tuple[str, ...] = ()


@dataclass(frozen=True)
class TrainConfig:
    """Everything a run needs besides the data path."""

    model: ModelConfig = field(default_factory=ModelConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    data: DataConfig = field(default_factory=DataConfig)
    optim: OptimConfig = field(default_factory=OptimConfig)
    seed: int = 0
    preset: str = "paper"

    def to_dict(self) -> dict[str, Any]:
        """Plain nested dict (lists instead of tuples), safe for ``torch.load(weights_only=True)``."""
        return _plain(dataclasses.asdict(self))

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainConfig":
        """Rebuild from :meth:`to_dict` output; unknown keys raise TroupeError."""
        return _build(cls, data, "config")

    def replace(self, **sections: Any) -> "TrainConfig":
        """A copy with whole sections or fields replaced, e.g. ``cfg.replace(seed=3)``."""
        return dataclasses.replace(self, **sections)


def _plain(value: Any) -> Any:
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value


def _build(cls: type, data: dict[str, Any], where: str):
    if not isinstance(data, dict):
        raise TroupeError(f"{where} must be a mapping, got {type(data).__name__}")
    fields = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - set(fields))
    if unknown:
        raise TroupeError(f"unknown {where} key(s): {', '.join(unknown)}")
    kwargs = {}
    for name, value in data.items():
        default = getattr(cls(), name)
        if dataclasses.is_dataclass(default):
            kwargs[name] = _build(type(default), value, f"{where}.{name}")
        elif isinstance(default, tuple):
            kwargs[name] = tuple(value)
        else:
            kwargs[name] = value
    return cls(**kwargs)


#: The sections of a :class:`TrainConfig` that :func:`override` may set.
SECTIONS: tuple[str, ...] = ("model", "loss", "data", "optim")


def _parse_value(text: str, default: Any, key: str) -> Any:
    """``text`` read as the type of ``default`` (bool, int, float, str or a tuple of those; a field
    whose default is None, such as ``data.stride``, takes an int or ``none``)."""
    try:
        if default is None:
            return None if text.lower() == "none" else int(text)
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            return text.lower() in ("true", "1")
        if isinstance(default, int):
            return int(text)
        if isinstance(default, float):
            return float(text)
        if isinstance(default, tuple):
            items = [t for t in text.replace(" ", "").split(",") if t]
            return tuple(_parse_value(t, default[0], key) for t in items) if default else tuple(items)
    except ValueError:
        kind = "int or none" if default is None else type(default).__name__
        raise TroupeError(f"--set {key}: {text!r} is not a valid {kind}") from None
    return text


def override(cfg: TrainConfig, assignments: list[str]) -> TrainConfig:
    """``cfg`` with fields set from ``SECTION.FIELD=VALUE`` strings (``troupe train --set``), e.g.
    ``loss.kl=5e-3`` or ``model.siren_hidden=64,64``; each value is read as the field's type."""
    for item in assignments:
        key, eq, text = item.partition("=")
        section, dot, name = key.strip().partition(".")
        if not eq or not dot:
            raise TroupeError(f"--set takes SECTION.FIELD=VALUE (e.g. loss.kl=5e-3), got {item!r}")
        if section not in SECTIONS:
            raise TroupeError(f"--set {key}: no section {section!r}; choose from {', '.join(SECTIONS)}")
        part = getattr(cfg, section)
        names = [f.name for f in dataclasses.fields(part)]
        if name not in names:
            raise TroupeError(f"--set {key}: {section} has no field {name!r}; it has {', '.join(names)}")
        value = _parse_value(text.strip(), getattr(part, name), key)
        cfg = cfg.replace(**{section: dataclasses.replace(part, **{name: value})})
    return cfg


def preset(name: str) -> TrainConfig:
    """A named configuration: ``paper`` (the paper's sizes) or ``tiny`` (trains in minutes on 2 CPU cores)."""
    if name == "paper":
        return TrainConfig(preset="paper")
    if name == "tiny":
        return TrainConfig(
            model=ModelConfig(width=64, blocks=2, heads=4, ff=128, dropout=0.1, phase_channels=32,
                              siren_hidden=(64, 64), window=120, neighbour_hidden=64, neighbour_dim=64,
                              quadrature=True, beat_phase=True),
            loss=LossConfig(kl_warmup_steps=300),
            data=DataConfig(max_dancers=3),
            optim=OptimConfig(lr=1e-3, batch_size=16, max_steps=2000, val_every=200, schedule="cosine",
                              warmup_steps=200),
            preset="tiny",
        )
    raise TroupeError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")


PRESETS: tuple[str, ...] = ("tiny", "paper")
