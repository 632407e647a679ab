"""Training PDVAE with Lightning: the module, the data module, checkpoints and ``train()``.

A run folder holds::

    RUN_DIR/config.json             the full TrainConfig (plain data)
    RUN_DIR/metrics.csv             training curves: step, epoch, train/*, val/* (kept across resumes)
    RUN_DIR/checkpoints/last.ckpt   the latest state (every ``val_every`` steps and at the end)
    RUN_DIR/checkpoints/best.ckpt   the lowest val/loss
    RUN_DIR/summary.json            final validation figures and the KL per phase channel

Every checkpoint carries the config, the normalisers (model buffers), the start-position mixture and the
turn plan fitted on the train split (:mod:`troupe.model.turn_plan`), and the troupe version, and loads
with ``torch.load(weights_only=True)``: see :func:`load_checkpoint`.
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
import warnings
from dataclasses import dataclass
from pathlib import Path

import lightning as L
import torch
from torch.utils.data import DataLoader

from troupe import __version__
from troupe.config import LossConfig, TrainConfig
from troupe.data import gdance
from troupe.data.windows import GroupWindowDataset, WindowConfig, collate
from troupe.errors import TroupeError
from troupe.fileio import atomic_path
from troupe.model.losses import LossResult, joint_error_m, pdvae_loss
from troupe.model.pdvae import PDVAE, PDVAEOutput, canonicalize, check_parts
from troupe.model.turn_plan import fit_turn_plan
from troupe.train.checkpoint import _first_and_more, load_checkpoint, read_checkpoint
from troupe.train.csvlog import AppendingCSVLogger

log = logging.getLogger(__name__)

#: Windows sampled to fit the motion normaliser (more gives no visible change).
NORMALIZER_WINDOWS = 2048


SCHEDULES: tuple[str, ...] = ("constant", "cosine")


def lr_factor(step: int, schedule: str, warmup: int, total: int, floor: float) -> float:
    """Multiplier of the base learning rate at optimizer step ``step`` (see :class:`OptimConfig`)."""
    if schedule not in SCHEDULES:
        raise TroupeError(f"unknown learning-rate schedule {schedule!r}; choose from {', '.join(SCHEDULES)}")
    if warmup > 0 and step < warmup:
        return (step + 1) / warmup
    if schedule == "constant":
        return 1.0
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return floor + (1.0 - floor) * 0.5 * (1.0 + math.cos(math.pi * progress))


def batch_loss(model: PDVAE, batch: dict, loss_cfg: LossConfig, step: int) -> tuple[PDVAEOutput, LossResult]:
    """One batch's forward pass and :func:`pdvae_loss` -> (PDVAEOutput, LossResult)."""
    out = model(batch["motion"], batch["music"], mask=batch["mask"], global_from_recon=loss_cfg.global_from_recon)
    return out, pdvae_loss(model, out, batch["mask"], loss_cfg, step)


class PDVAEModule(L.LightningModule):
    """Lightning wrapper: the model knows nothing of files, logging or the command line."""

    def __init__(self, config: dict):
        super().__init__()
        self.save_hyperparameters({"config": config})
        self.cfg = TrainConfig.from_dict(config)
        self.model = PDVAE(self.cfg.model)
        self.skipped_steps = 0
        self.start_mixture: dict | None = None  # fitted on the training data's start positions
        self.turn_plan: dict | None = None  # fitted on the training data's turns (troupe.model.turn_plan)

    def training_step(self, batch, batch_idx):
        _, res = batch_loss(self.model, batch, self.cfg.loss, self.global_step)
        if not torch.isfinite(res.total):
            self.skipped_steps += 1
            self.log("train/skipped_steps", float(self.skipped_steps))
            limit = self.cfg.optim.max_nonfinite_steps
            if self.skipped_steps > limit:
                raise TroupeError(f"training diverged: {self.skipped_steps} steps had a non-finite loss (limit "
                                  f"{limit}, --max-bad-steps); lower --lr or --grad-clip, or check the data")
            return None
        bs = batch["motion"].shape[0]
        self.log("train/loss", res.total, prog_bar=True, batch_size=bs)
        for name, value in res.terms.items():
            self.log(f"train/{name}", value, batch_size=bs)
        self.log("train/active_channels", (res.kl_per_channel > 0.01).float().sum(), batch_size=bs)
        return res.total

    def validation_step(self, batch, batch_idx):
        out, res = batch_loss(self.model, batch, self.cfg.loss, self.global_step)
        bs = batch["motion"].shape[0]
        # averaged over devices under DDP, so every process picks the same best.ckpt (a no-op on one device)
        log = functools.partial(self.log, batch_size=bs, sync_dist=True)
        log("val/global_trans", res.terms["global_trans"])
        log("val/loss", res.total, prog_bar=True)
        log("val/rec", res.terms["rec"])
        log("val/kl", res.terms["kl"])
        log("val/joint_error_m", joint_error_m(self.model, out, batch["mask"]))

    def configure_optimizers(self):
        o = self.cfg.optim
        params = self.model.parts_parameters(o.train_only)
        chosen = {id(p) for p in params}
        for p in self.model.parameters():  # frozen parts get no gradient (and cost no backward pass)
            p.requires_grad_(id(p) in chosen)
        opt = torch.optim.Adam(params, lr=o.lr, weight_decay=o.weight_decay)
        if o.schedule == "constant" and o.warmup_steps == 0:
            return opt
        factor = functools.partial(lr_factor, schedule=o.schedule, warmup=o.warmup_steps, total=o.max_steps,
                                   floor=o.min_lr_fraction)
        sched = torch.optim.lr_scheduler.LambdaLR(opt, factor)
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "step"}}

    def on_save_checkpoint(self, checkpoint: dict) -> None:
        checkpoint["troupe"] = {"version": __version__, "config": self.cfg.to_dict(),
                                "start_mixture": self.start_mixture}
        if self.turn_plan is not None:
            checkpoint["troupe"]["turn_plan"] = self.turn_plan


class GroupDataModule(L.LightningDataModule):
    """Train / validation windows of a dataset in the AIOZ-GDance layout."""

    def __init__(self, root: str | Path, cfg: TrainConfig, progress: bool = True):
        super().__init__()
        self.root, self.cfg, self.progress = Path(root), cfg, progress
        wcfg = WindowConfig(length=cfg.model.window, stride=cfg.data.stride, max_dancers=cfg.data.max_dancers)
        train = gdance.load_split(self.root, "train", fps=cfg.model.fps, min_frames=wcfg.length, progress=progress)
        val = gdance.load_split(self.root, cfg.data.val_split, fps=cfg.model.fps, min_frames=wcfg.length,
                                progress=progress)
        self.train_set = GroupWindowDataset(train, wcfg, seed=cfg.seed)
        self.val_set = GroupWindowDataset(val, wcfg, seed=cfg.seed + 1)

    def _loader(self, ds, shuffle: bool) -> DataLoader:
        o = self.cfg.optim
        return DataLoader(ds, batch_size=o.batch_size, shuffle=shuffle, collate_fn=collate,
                          num_workers=o.num_workers, drop_last=shuffle and len(ds) >= o.batch_size,
                          persistent_workers=o.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        return self._loader(self.train_set, shuffle=True)

    def val_dataloader(self) -> DataLoader:
        return self._loader(self.val_set, shuffle=False)


class _EpochSetter(L.Callback):
    """Draw new dancer subsets from large groups every epoch."""

    def on_train_epoch_start(self, trainer, pl_module):
        trainer.datamodule.train_set.set_epoch(trainer.current_epoch)


@torch.no_grad()
def fit_normalizers(model: PDVAE, dataset: GroupWindowDataset, max_windows: int = NORMALIZER_WINDOWS,
                    seed: int = 0) -> None:
    """Fit the model's motion and music normalisers on (up to ``max_windows``) training windows."""
    g = torch.Generator().manual_seed(seed)
    pick = torch.randperm(len(dataset), generator=g)[:max_windows].tolist()
    items = collate([dataset[i] for i in pick])
    model.motion_norm.fit(canonicalize(items["motion"], model.layout), items["mask"][..., None].expand(
        *items["mask"].shape, items["motion"].shape[2]))
    model.music_norm.fit(items["music"])


def init_from(model: PDVAE, path: str | Path) -> dict[str, list[str]]:
    """Copy a checkpoint's weights and normalisers into ``model`` (in place).

    Every tensor of the checkpoint must exist in ``model`` with the same shape; tensors of
    ``model`` that the checkpoint lacks (parts a newer preset adds, such as the beat-phase
    projection of ``ModelConfig.beat_phase``) keep their initialisation. Returns
    {"loaded": names, "new": names}. Raises TroupeError when the architectures do not fit.
    """
    source, _, _ = load_checkpoint(path)
    theirs, ours = source.state_dict(), model.state_dict()
    extra = sorted(set(theirs) - set(ours))
    if extra:
        raise TroupeError(f"--init {path}: its model has parts this preset lacks ({_first_and_more(extra)}); "
                          "use the preset it was trained with")
    wrong = [k for k, v in theirs.items() if v.shape != ours[k].shape]
    if wrong:
        k = wrong[0]
        raise TroupeError(f"--init {path}: {k} is {tuple(theirs[k].shape)} there but {tuple(ours[k].shape)} in this "
                          "preset; use the preset it was trained with")
    model.load_state_dict(theirs, strict=False)
    return {"loaded": sorted(theirs), "new": sorted(set(ours) - set(theirs))}


#: Environment variables that launchers set to a process's rank (Lightning's DDP launcher, torchrun, SLURM).
RANK_VARIABLES = ("LOCAL_RANK", "NODE_RANK", "RANK", "SLURM_PROCID")


def is_primary_process() -> bool:
    """True unless a distributed launcher marked this process as anything but global rank 0."""
    return all(os.environ.get(v, "0") in ("", "0") for v in RANK_VARIABLES)


def _check_run_dir(out: Path, resume: bool, overwrite: bool) -> Path | None:
    """Validate the run folder; return the checkpoint to resume from, if any. (``overwrite`` only
    lets a fresh run use a folder that holds files; nothing is deleted.)"""
    last = out / "checkpoints" / "last.ckpt"
    if resume:
        if not last.is_file():
            raise TroupeError(f"nothing to resume: {last} does not exist")
        return last
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise TroupeError(f"{out} already holds a run; pass --resume to continue it or --overwrite to start over")
    return None


def load_run_config(out: str | Path) -> TrainConfig | None:
    """The saved configuration of the run in folder ``out`` (its config.json), or None if it has none.
    Raises TroupeError when the file is not a troupe run configuration."""
    path = Path(out) / "config.json"
    if not path.is_file():
        return None
    try:
        return TrainConfig.from_dict(json.loads(path.read_text()))
    except (ValueError, TypeError, KeyError) as e:
        raise TroupeError(f"cannot resume: {path} is not a troupe run configuration ({e})") from None


@dataclass
class TrainResult:
    run_dir: Path
    best_checkpoint: Path | None
    last_checkpoint: Path
    summary: dict


def train(data: str | Path, out: str | Path, cfg: TrainConfig, *, resume: bool = False, overwrite: bool = False,
          init: str | Path | None = None, devices: str | int = "auto", num_nodes: int = 1, strategy: str = "auto",
          accelerator: str = "auto", precision: str = "32-true", progress: bool = True) -> TrainResult:
    """Train (or resume) a PDVAE run in folder ``out`` on the dataset at ``data``.

    ``init``: a troupe checkpoint whose weights and normalisers start a new run (fine-tuning,
    or continuing a model under a preset that adds parts: see :func:`init_from`); the optimizer
    and the step count start afresh.
    """
    out = Path(out)
    lr_factor(0, cfg.optim.schedule, cfg.optim.warmup_steps, cfg.optim.max_steps, cfg.optim.min_lr_fraction)
    try:
        check_parts(cfg.optim.train_only)
    except ValueError as exc:
        raise TroupeError(f"optim.train_only: {exc}") from None
    if not 0.0 <= cfg.loss.global_from_recon <= 1.0:
        raise TroupeError(f"loss.global_from_recon is a fraction of dancers, 0 to 1; got {cfg.loss.global_from_recon}")
    if init is not None and resume:
        raise TroupeError("--init starts a new run from a checkpoint's weights; --resume continues a run: pick one")
    primary = is_primary_process()
    # only the launching process checks and writes the run folder: DDP re-runs this command in one
    # process per extra device (and on every node), and those find the folder already made
    ckpt_path = _check_run_dir(out, resume, overwrite or not primary)
    if resume:
        saved = load_run_config(out)
        if saved is None:
            raise TroupeError(f"nothing to resume: {out / 'config.json'} does not exist")
        if tuple(saved.optim.train_only) != tuple(cfg.optim.train_only):
            raise TroupeError("optim.train_only cannot change on --resume (the optimizer state holds the run's "
                              "own parameters); start a new run from its checkpoint with --init")
        cfg = saved.replace(optim=cfg.optim)  # the architecture is the run's own
    for name in ("lightning.pytorch", "lightning.fabric"):  # hardware banners and tips are noise here
        logging.getLogger(name).setLevel(logging.WARNING)
    L.seed_everything(cfg.seed, workers=True, verbose=False)
    dm = GroupDataModule(data, cfg, progress=progress)
    if len(dm.train_set) == 0:
        raise TroupeError(f"no training windows of {cfg.model.window} frames in {data}")
    module = PDVAEModule(cfg.to_dict())
    try:  # a dotted path inside a part, e.g. decoder.head, must exist in this model
        module.model.parts_parameters(cfg.optim.train_only)
    except ValueError as exc:
        raise TroupeError(f"optim.train_only: {exc}") from None
    module.start_mixture = start_mixture_of(dm.train_set.sequences, cfg.seed)
    module.turn_plan = fit_turn_plan(dm.train_set.sequences, cfg.model.fps)  # where its dancers will turn (generation)
    report = init_from(module.model, init) if init is not None else None
    if report is None and ckpt_path is None:
        fit_normalizers(module.model, dm.train_set, seed=cfg.seed)
    out.mkdir(parents=True, exist_ok=True)
    if report is not None and primary:  # where the run's weights came from, for its model card
        with atomic_path(out / "init.json") as tmp:
            tmp.write_text(json.dumps({"init": str(init), "new_tensors": report["new"]}, indent=2) + "\n")
    if primary:
        with atomic_path(out / "config.json") as tmp:
            tmp.write_text(json.dumps(cfg.to_dict(), indent=2) + "\n")
    o = cfg.optim
    ckpt_dir = out / "checkpoints"
    callbacks = [
        L.pytorch.callbacks.ModelCheckpoint(dirpath=ckpt_dir, filename="last", every_n_train_steps=o.val_every,
                                            save_top_k=1, enable_version_counter=False),
        L.pytorch.callbacks.ModelCheckpoint(dirpath=ckpt_dir, filename="best", monitor="val/loss", mode="min",
                                            save_top_k=1, auto_insert_metric_name=False,
                                            enable_version_counter=False),
        _EpochSetter(),
    ]
    resume_step = int(read_checkpoint(ckpt_path, mmap=True).get("global_step", 0)) if ckpt_path else None
    logger = AppendingCSVLogger(out, resume_step=resume_step)
    trainer = L.Trainer(
        max_steps=o.max_steps, accelerator=accelerator, devices=devices, num_nodes=num_nodes, strategy=strategy,
        precision=precision, gradient_clip_val=o.grad_clip or None, logger=logger, callbacks=callbacks,
        val_check_interval=o.val_every,
        check_val_every_n_epoch=None, log_every_n_steps=min(10, o.val_every), enable_progress_bar=progress,
        enable_model_summary=False, num_sanity_val_steps=0, default_root_dir=str(out),
    )
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*does not have many workers.*")
        warnings.filterwarnings("ignore", message=".*resuming from a checkpoint that ended before the epoch.*")
        warnings.filterwarnings("ignore", message=".*LeafSpec.*")
        warnings.filterwarnings("ignore", message=".*training_step. returned .None.*")
        warnings.filterwarnings("ignore", message=".*Checkpoint directory .* exists and is not empty.*")
        trainer.fit(module, datamodule=dm, ckpt_path=str(ckpt_path) if ckpt_path else None, weights_only=True)
    last = ckpt_dir / "last.ckpt"
    trainer.save_checkpoint(last, weights_only=False)
    summary = _summarise(module, dm, trainer)
    if primary:
        with atomic_path(out / "summary.json") as tmp:
            tmp.write_text(json.dumps(summary, indent=2) + "\n")
    best = ckpt_dir / "best.ckpt"
    return TrainResult(out, best if best.is_file() else None, last, summary)


@torch.no_grad()
def _summarise(module: PDVAEModule, dm: GroupDataModule, trainer: L.Trainer) -> dict:
    """Validation figures of the final model, with the KL of each phase channel (posterior collapse check)."""
    model = module.model.eval()
    kl, rec, err, n = 0.0, 0.0, 0.0, 0
    for batch in dm.val_dataloader():
        out, res = batch_loss(model, batch, module.cfg.loss, trainer.global_step)
        kl = kl + res.kl_per_channel
        rec += float(res.terms["rec"])
        err += float(joint_error_m(model, out, batch["mask"]))
        n += 1
    kl = kl / max(n, 1)
    return {
        "troupe_version": __version__,
        "steps": int(trainer.global_step),
        "val_rec": rec / max(n, 1),
        "val_joint_error_m": err / max(n, 1),
        "kl_per_channel": [round(float(v), 5) for v in kl],
        "active_channels": int((kl > 0.01).sum()),
        "phase_channels": int(kl.numel()),
        "skipped_steps": module.skipped_steps,
    }


def start_mixture_of(sequences, seed: int = 0) -> dict:
    """The start-position mixture (plain data) of a list of GroupSequence."""
    from troupe.start_positions import fit_start_mixture

    return fit_start_mixture([seq.root_trans[:, 0][:, [0, 2]] for seq in sequences], seed=seed)
