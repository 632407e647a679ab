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
    they were trained and the ``paper`` preset stays the paper's; the ``tiny`` preset turns both on
    (the experiments that did not ship are in docs/experiments.md):

    * ``quadrature``: the decoder reads each phase channel's curve ``A sin(2 pi (F t - S)) + B``
      together with its quadrature ``A cos(2 pi (F t - S))``, the 2D phase manifold the paper
      plots, so a frame knows locally whether its channel is rising or falling. Measured: a tiny
      model overfitting 8 training windows matched the motion's spread over time after ~150
      steps with it and not after 300 without.
    * ``beat_phase``: the music embedding also reads where each frame lies between the beats of
      the music's beat column (sin and cos of one and two cycles per beat), so beat-locked moves
      need no attention over the beat track to find their timing.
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


@dataclass(frozen=True)
class LossConfig:
    """Weights of the named loss terms (paper: lambda_KL 5e-4, lambda_csc 1e-4).

    Not stated by the paper, chosen here: the split of the reconstruction into
    rotation / root / position / velocity / contact terms and FK joint terms (all
    smooth-L1, as the paper's L_rec), ``prior_fb`` (the prior must also predict the
    deterministic frequency and offset; the posterior's are its detached target),
    ``kl_warmup_steps`` (linear KL annealing, against posterior collapse), ``energy``
    (per-joint kinetic statistics matched over each window; 0 leaves the term out) and
    ``global_energy`` (the same for the global predictor's root speeds);
    ``energy_relative`` makes ``energy``'s error a log ratio, so slow joints count as much as fast ones.
    ``global_from_recon`` (0..1, not a weight) is the fraction of dancers, drawn per window, whose global
    motion predictor reads the decoder's reconstruction instead of the true local motion, scored
    with the reconstruction's bounce added to its height as generation adds the decoder's
    (:meth:`troupe.model.pdvae.PDVAE.forward`); 0, the paper's teacher forcing, by default.
    The shipped model's recipe sets ``energy``, ``energy_relative``, ``global_energy`` and
    ``global_from_recon`` (checkpoints/README.md); the terms tried and dropped are in docs/experiments.md.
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
    energy: float = 0.0
    global_energy: float = 0.0
    energy_relative: bool = False
    global_from_recon: float = 0.0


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
    :data:`troupe.model.pdvae.PARTS`, e.g. ``("prior",)`` to fit the prior to a fixed decoder, or
    modules inside them by dotted path, e.g. ``("decoder.head",)``); empty, the default, trains them all.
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
        """Rebuild from :meth:`to_dict` output; unknown keys raise TroupeError (a :data:`REMOVED` option
        loads at its old default and is dropped)."""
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


#: Options of experiments that did not ship, removed from the config (docs/experiments.md says what each
#: was, what it measured and the commit that had it), with their old defaults. A saved config (a checkpoint's,
#: a run's config.json) that holds one at its default loads, the key dropped: it builds the same model. Any
#: other value names a model or a training this troupe no longer builds, and is refused.
REMOVED: dict[str, dict[str, Any]] = {
    "model": {"global_music": False, "prior_modes": 0, "prior_bank": 0, "mode_group": False, "mode_scale": 1.0,
              "canonical_heading": False, "global_anchor": False, "start_heading": False, "turn_plan": False,
              "turn_layer": False},
    "loss": {"free_bits": 0.0, "prior_energy": 0.0, "prior_energy_local": False, "prior_energy_sway": False,
             "prior_energy_relative": False, "prior_pose_range": 0.0, "energy_grounded": 0.0, "prior_modes": 0.0,
             "global_from_prior": 0.0, "turn_plan": 1.0, "plan_follow": 0.0},
}


class RemovedOption(TroupeError):
    """A saved config sets a :data:`REMOVED` option to something other than its old default."""


def _at_default(value: Any, default: Any) -> bool:
    """``value`` is a removed option's old ``default`` (a bool only as a bool: ``True`` is not 1.0)."""
    return isinstance(value, bool) == isinstance(default, bool) and value == default


def _drop_removed(data: dict[str, Any], where: str) -> dict[str, Any]:
    """``data`` (the mapping of section ``where``, e.g. ``config.model``) without the removed options it
    holds at their old defaults; one at another value raises :class:`RemovedOption` naming it."""
    removed = REMOVED.get(where.rpartition(".")[2], {}) if where.count(".") == 1 else {}
    for name in sorted(set(data) & set(removed)):
        if not _at_default(data[name], removed[name]):
            raise RemovedOption(f"{where}.{name} = {data[name]!r}: an experiment removed from troupe (only its "
                                f"default {removed[name]!r} loads; docs/experiments.md names the commit that has it)")
    return {k: v for k, v in data.items() if k not in removed}


def _build(cls: type, data: dict[str, Any], where: str):
    if not isinstance(data, dict):
        raise TroupeError(f"{where} must be a mapping, got {type(data).__name__}")
    data = _drop_removed(data, where)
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
