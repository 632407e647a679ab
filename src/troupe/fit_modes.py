"""``troupe fit-modes``: fit prior modes (:mod:`troupe.model.modes`) to a trained model.

The encoder's posterior says what frequencies and offsets each dancer of each training window
really has; the modes head learns to propose them from the prior's pooled music features. The
rest of the model stays as it is, so this is minutes of CPU, not a training run: each training
window is encoded once (the posterior means, as :meth:`troupe.generate.DanceGenerator.encode`
gives them), and the head alone is fitted to those targets with Adam. The result is a new
checkpoint with ``model.prior_modes`` set; ``troupe generate --checkpoint`` reads it.

With ``--bank`` nothing is fitted: the collected posteriors themselves are stored in the model
(:class:`troupe.model.modes.PriorBank`, ``model.prior_bank`` rows), and each window's candidates
are the ``--modes`` training dancer-windows whose music is nearest.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

from troupe.constants import MAX_MODE_SCALE
from troupe.errors import TroupeError

#: the collected tensors, one row per dancer-window: pooled prior features (c), the prior's F and
#: B (d each) and the posterior's F and B (d each)
TARGET_FIELDS = ("summary", "prior_freq", "prior_offset", "freq", "offset")


@torch.no_grad()
def collect_targets(model, seqs, progress: bool = True) -> dict[str, torch.Tensor]:
    """Every dancer-window of ``seqs`` (loaded :mod:`troupe.data.gdance` sequences) -> tensors
    of :data:`TARGET_FIELDS`, each (N, c) or (N, d) for N dancer-windows, fp32."""
    from troupe.generate import DanceGenerator
    from troupe.generation_windows import window_starts

    gen = DanceGenerator(model)
    w = model.cfg.window
    rows = {k: [] for k in TARGET_FIELDS}
    for seq in tqdm(seqs, desc="encoding", unit="group", disable=not progress):
        if seq.smpl_poses.shape[1] < w:
            continue
        post = gen.encode(seq.smpl_poses, seq.root_trans, seq.music)
        feats = torch.from_numpy(np.ascontiguousarray(seq.music.features, dtype=np.float32))
        for q, s in zip(post, window_starts(seq.smpl_poses.shape[1], w)):
            prior, summary = model.prior.pooled(model.embed_music(feats[None, s:s + w]))
            n = q.freq.shape[0]  # the window's music side (1, .) is the same for each of its n dancers
            for k, v in (("summary", summary.expand(n, -1)), ("prior_freq", prior.freq.expand(n, -1)),
                         ("prior_offset", prior.offset.expand(n, -1)), ("freq", q.freq), ("offset", q.offset)):
                rows[k].append(v.float())
    if not rows["summary"]:
        raise TroupeError(f"no sequence of at least {w} frames to fit the prior modes to")
    return {k: torch.cat(v) for k, v in rows.items()}


def _nll(head, targets: dict[str, torch.Tensor], window: int) -> torch.Tensor:
    """The head's mixture negative log-likelihood of each collected dancer-window (N,)."""
    from troupe.model.modes import mode_nll

    modes = head(targets["summary"], targets["prior_freq"], targets["prior_offset"])  # fields (N, K[, d])
    return mode_nll(modes, targets["freq"][:, None], targets["offset"][:, None], window)[:, 0]  # one dancer each


def fit_head(head, targets: dict[str, torch.Tensor], window: int, steps: int = 2000, batch: int = 512,
             lr: float = 3e-3, seed: int = 0, progress: bool = True) -> None:
    """Fit a :class:`troupe.model.modes.PriorModes` head to collected targets in place with Adam."""
    g = torch.Generator().manual_seed(seed)
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    total = len(targets["summary"])
    for _ in tqdm(range(steps), desc="fitting modes", unit="step", disable=not progress):
        idx = torch.randint(0, total, (min(batch, total),), generator=g)
        loss = _nll(head, {k: v[idx] for k, v in targets.items()}, window).mean()
        opt.zero_grad()
        loss.backward()
        opt.step()


@torch.no_grad()
def mean_nll(head, targets: dict[str, torch.Tensor], window: int) -> tuple[float, float]:
    """The mixture's mean negative log-likelihood of ``targets`` and, for comparison, the mean
    error of the prior's own (F, B) (the one-mode prior, :func:`troupe.model.modes.mode_errors`)."""
    from troupe.model.modes import ModeParams, mode_errors

    f, o = targets["prior_freq"], targets["prior_offset"]
    one = ModeParams(torch.zeros(len(f), 1), f[:, None], o[:, None])
    err = mode_errors(one, targets["freq"][:, None], targets["offset"][:, None], window)
    return float(_nll(head, targets, window).mean()), float(err.mean())


def fit_prior_modes(checkpoint: str | Path, data: list[str | Path], out: str | Path, modes: int = 16,
                    steps: int = 2000, lr: float = 3e-3, seed: int = 0, overwrite: bool = False,
                    progress: bool = True, bank: bool = False, group: bool = False, scale: float = 1.0) -> dict:
    """Fit ``modes`` prior modes to ``checkpoint`` on the train splits of ``data`` (and report
    on the first one's validation split, if it has one); write the model with them to ``out``.
    With ``bank`` store the train splits' posteriors instead (``steps`` and ``lr`` unused) and
    report the validation split only (a training row would find itself).

    Returns the fit's figures (also stored in the checkpoint's ``prior_modes_fit``).
    """
    from troupe.checkpoint import load_checkpoint
    from troupe.data import gdance
    from troupe.fileio import atomic_path, check_output_path
    from troupe.model.pdvae import PDVAE

    if modes < 2:
        raise TroupeError(f"--modes must be at least 2 (1 is the prior without modes), got {modes}")
    if not (isinstance(scale, (int, float)) and 0 <= scale <= MAX_MODE_SCALE):
        raise TroupeError(f"--scale must be between 0 and {MAX_MODE_SCALE:g}, got {scale}")
    check_output_path(out, overwrite)  # before minutes of work, not after
    model, cfg, ckpt = load_checkpoint(checkpoint)
    if cfg.model.prior_modes > 1:
        raise TroupeError(f"{checkpoint} already has {cfg.model.prior_modes} prior modes; fit them to the "
                          f"checkpoint they were added to")
    train = [s for root in data for s in gdance.load_split(root, "train", fps=cfg.model.fps,
                                                           min_frames=cfg.model.window, progress=progress)]
    targets = collect_targets(model.eval(), train, progress)  # the encoder's and the prior's, unchanged by modes
    rows = len(targets["summary"])
    cfg = cfg.replace(model=dataclasses.replace(cfg.model, prior_modes=modes, prior_bank=rows if bank else 0,
                                                mode_group=bool(group), mode_scale=float(scale)))
    with torch.random.fork_rng():  # the head's initial spread, seeded without touching the caller's generator
        torch.manual_seed(seed)
        fitted = PDVAE(cfg.model)
    missing, unexpected = fitted.load_state_dict(model.state_dict(), strict=False)
    if unexpected or any(not k.startswith("prior.modes.") for k in missing):
        raise TroupeError(f"{checkpoint}: weights do not match its own config")  # load_checkpoint checked it
    fitted.eval()
    head = fitted.prior.modes
    report = {"modes": modes, "seed": seed, "dancer_windows": rows, "data": [str(d) for d in data],
              "group": bool(group), "scale": float(scale)}
    if bank:
        head.fill(targets["summary"], targets["freq"], targets["offset"])
        report.update(bank=True)
    else:
        with torch.enable_grad():
            fit_head(head, targets, cfg.model.window, steps=steps, lr=lr, seed=seed, progress=progress)
        nll, one = mean_nll(head, targets, cfg.model.window)
        report.update(steps=steps, lr=lr, train_nll_all=round(nll, 4), train_error_one_mode=round(one, 4))
    try:
        val = gdance.load_split(data[0], cfg.data.val_split, fps=cfg.model.fps, min_frames=cfg.model.window,
                                progress=False)
    except TroupeError:
        val = []
    if val:
        vt = collect_targets(fitted, val, progress=False)
        nll, one = mean_nll(head, vt, cfg.model.window)
        report.update(val_nll=round(nll, 4), val_error_one_mode=round(one, 4))
    half = any(v.dtype == torch.float16 for v in ckpt["state_dict"].values())
    state = {f"model.{k}": (v.half() if half and v.is_floating_point() else v)
             for k, v in fitted.state_dict().items()}
    info = dict(ckpt["troupe"])
    info["config"] = cfg.to_dict()
    info["prior_modes_fit"] = {**report, "from": Path(checkpoint).name}
    with atomic_path(out, overwrite=overwrite) as tmp:
        torch.save({"state_dict": state, "troupe": info, "global_step": int(ckpt.get("global_step", 0))}, tmp)
    return report
