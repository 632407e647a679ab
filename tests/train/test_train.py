import dataclasses
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from troupe import __version__
from troupe.cli.main import main
from troupe.config import preset
from troupe.errors import TroupeError
from troupe.train.checkpoint import load_checkpoint
from troupe.train.trainer import train

TINY = preset("tiny")
FAST = TINY.replace(model=dataclasses.replace(TINY.model, window=64, width=32, ff=64, phase_channels=16),
                    optim=dataclasses.replace(TINY.optim, batch_size=4, max_steps=6, val_every=3))


@pytest.fixture(scope="module")
def run(small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs") / "run"
    return train(small_dataset, out, FAST, progress=False)


def test_run_folder_contents(run):
    out = run.run_dir
    assert json.loads((out / "config.json").read_text()) == FAST.to_dict()
    assert run.last_checkpoint.is_file() and run.best_checkpoint is not None
    rows = (out / "metrics.csv").read_text().splitlines()
    header = rows[0].split(",")
    assert "train/loss" in header and "val/loss" in header and "train/kl" in header and len(rows) >= 3
    summary = json.loads((out / "summary.json").read_text())
    assert summary["steps"] == 6
    assert len(summary["kl_per_channel"]) == FAST.model.phase_channels
    assert summary["val_rec"] > 0 and summary["troupe_version"] == __version__


def test_checkpoint_rebuilds_the_exact_model(run, small_dataset):
    model, cfg, ckpt = load_checkpoint(run.last_checkpoint)
    assert cfg == FAST and ckpt["troupe"]["version"] == __version__
    assert not model.training
    # the normalisers travel with the checkpoint (fitted, not identity)
    assert not torch.allclose(model.motion_norm.std, torch.ones_like(model.motion_norm.std))
    again, _, _ = load_checkpoint(run.last_checkpoint)
    music = torch.randn(1, cfg.model.window, cfg.model.music_dim)
    a = model.sample(music, 2, torch.Generator().manual_seed(0))
    b = again.sample(music, 2, torch.Generator().manual_seed(0))
    assert torch.equal(a, b)


def test_bad_checkpoints_are_refused(run, tmp_path):
    junk = tmp_path / "junk.ckpt"
    junk.write_bytes(os.urandom(256))
    with pytest.raises(TroupeError, match="not a troupe checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(TroupeError, match="not found"):
        load_checkpoint(tmp_path / "missing.ckpt")
    foreign = tmp_path / "foreign.ckpt"
    torch.save({"state_dict": {}}, foreign)
    with pytest.raises(TroupeError, match="not a troupe checkpoint"):
        load_checkpoint(foreign)
    old = torch.load(run.last_checkpoint, weights_only=True)
    old["troupe"]["version"] = "99.0.0"
    future = tmp_path / "future.ckpt"
    torch.save(old, future)
    with pytest.raises(TroupeError, match="99.0.0"):
        load_checkpoint(future)


def test_averaged_checkpoint_is_the_weighted_mean_and_refuses_other_lineages(run, tmp_path):
    """average_checkpoints (the shipped model is one): floats averaged with the given weights,
    normalisers kept, a mixed-up pair refused before anything is written."""
    from troupe.train.checkpoint import average_checkpoints

    src = torch.load(run.last_checkpoint, weights_only=True)
    moved = {k: (v + 1.0 if v.is_floating_point() and "_norm." not in k else v) for k, v in src["state_dict"].items()}
    other = tmp_path / "other.ckpt"
    torch.save({**src, "state_dict": moved}, other)
    out = average_checkpoints([run.last_checkpoint, other], tmp_path / "soup.ckpt", weights=[3, 1], half=False)
    soup = torch.load(out, weights_only=True)
    key = next(k for k in src["state_dict"] if k.endswith("weight") and "_norm." not in k)
    torch.testing.assert_close(soup["state_dict"][key], src["state_dict"][key] + 0.25)
    assert torch.equal(soup["state_dict"]["model.motion_norm.std"], src["state_dict"]["model.motion_norm.std"])
    assert [a["weight"] for a in soup["troupe"]["averaged_from"]] == [0.75, 0.25]
    model, cfg, _ = load_checkpoint(out)
    assert cfg == FAST and not model.training
    half = average_checkpoints([run.last_checkpoint, other], tmp_path / "half.ckpt")
    assert torch.load(half, weights_only=True)["state_dict"][key].dtype == torch.float16

    renorm = {k: (v * 2 if k == "model.motion_norm.std" else v) for k, v in src["state_dict"].items()}
    torch.save({**src, "state_dict": renorm}, tmp_path / "renorm.ckpt")
    model_cfg = src["troupe"]["config"]["model"]  # same weights' shapes, another model
    other_cfg = {**src["troupe"], "config": {**src["troupe"]["config"],
                                             "model": {**model_cfg, "dropout": model_cfg["dropout"] + 0.1}}}
    torch.save({**src, "troupe": other_cfg}, tmp_path / "other_cfg.ckpt")
    for bad, match in (([run.last_checkpoint, tmp_path / "renorm.ckpt"], "normalisation"),
                       ([run.last_checkpoint, tmp_path / "other_cfg.ckpt"], "model config"),
                       ([run.last_checkpoint], "at least two")):
        with pytest.raises(TroupeError, match=match):
            average_checkpoints(bad, tmp_path / "bad.ckpt")
        assert not (tmp_path / "bad.ckpt").exists()
    with pytest.raises(TroupeError, match="weight"):
        average_checkpoints([run.last_checkpoint, other], tmp_path / "bad.ckpt", weights=[1, -1])
    with pytest.raises(TroupeError, match="exists"):
        average_checkpoints([run.last_checkpoint, other], out)


class _Payload:
    def __init__(self, path):
        self.path = path

    def __reduce__(self):
        return (os.system, (f"touch {self.path}",))


def test_checkpoint_with_code_does_not_run_it(tmp_path):
    marker = tmp_path / "pwned"
    evil = tmp_path / "evil.ckpt"
    torch.save({"troupe": _Payload(marker), "state_dict": {}}, evil)
    with pytest.raises(TroupeError):
        load_checkpoint(evil)
    assert not marker.exists()


def test_cli_refuses_to_reuse_a_run_folder(run, small_dataset, capsys):
    code = main(["train", "--data", str(small_dataset), "--out", str(run.run_dir), "--quiet"])
    assert code == 2
    assert "--resume" in capsys.readouterr().err


def test_resume_after_sigkill_continues_from_the_last_checkpoint(small_dataset, tmp_path):
    out = tmp_path / "killed"
    cfg = FAST.replace(optim=dataclasses.replace(FAST.optim, max_steps=10_000, val_every=2))
    script = (
        "import sys; from troupe.config import TrainConfig; from troupe.train.trainer import train;"
        f"train({str(small_dataset)!r}, {str(out)!r}, TrainConfig.from_dict({cfg.to_dict()!r}), progress=False)"
    )
    proc = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    last = out / "checkpoints" / "last.ckpt"
    deadline = time.time() + 240
    try:
        while time.time() < deadline:
            if last.is_file() and torch.load(last, weights_only=True)["global_step"] >= 4:
                break
            time.sleep(0.5)
        else:
            pytest.fail("no checkpoint was written in time")
    finally:
        proc.send_signal(signal.SIGKILL)
        proc.wait()
    saved = torch.load(last, weights_only=True)["global_step"]
    target = saved + 3
    resumed = train(small_dataset, out, cfg.replace(optim=dataclasses.replace(cfg.optim, max_steps=target)),
                    resume=True, progress=False)
    assert resumed.summary["steps"] == target
    steps = [int(r.split(",")[0]) for r in (out / "metrics.csv").read_text().splitlines()[1:] if r]
    assert min(steps) < saved <= max(steps)  # curves from before the kill are kept


def test_a_run_that_keeps_diverging_skips_bad_steps_then_stops_with_a_clear_message(small_dataset, tmp_path, capsys):
    # lr 1e30 throws the weights to ~1e30 after the first step: every later loss is NaN / inf
    code = main(["train", "--data", str(small_dataset), "--out", str(tmp_path / "run"), "--lr", "1e30",
                 "--grad-clip", "0", "--max-bad-steps", "3", "--max-steps", "50", "--batch-size", "2", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2
    assert "training diverged: 4 steps had a non-finite loss" in err and "Traceback" not in err


@pytest.mark.parametrize("flag", [["--lr", "nan"], ["--lr", "-1"], ["--grad-clip", "-0.5"], ["--grad-clip", "inf"]])
def test_bad_optimiser_numbers_are_refused(small_dataset, tmp_path, capsys, flag):
    with pytest.raises(SystemExit) as exc:
        main(["train", "--data", str(small_dataset), "--out", str(tmp_path / "run"), *flag])
    assert exc.value.code == 2


def test_init_starts_a_new_run_from_a_checkpoint(run, small_dataset, tmp_path, capsys):
    """--init: the weights and normalisers of a checkpoint start a run of a preset that adds a part (here
    the beat-phase projection, to the run's checkpoint saved without it)."""
    from troupe.model.pdvae import PDVAE
    from troupe.train.checkpoint import read_checkpoint
    from troupe.train.trainer import init_from

    without = FAST.replace(model=dataclasses.replace(FAST.model, beat_phase=False))
    ckpt = read_checkpoint(run.last_checkpoint)
    ckpt["state_dict"] = {k: v for k, v in ckpt["state_dict"].items() if ".beat_proj." not in k}
    ckpt["troupe"] = {**ckpt["troupe"], "config": without.to_dict()}
    plain = tmp_path / "plain.ckpt"
    torch.save(ckpt, plain)
    source, _, _ = load_checkpoint(plain)
    with_beats = FAST.replace(optim=dataclasses.replace(FAST.optim, max_steps=2, val_every=2))
    fresh = PDVAE(with_beats.model)
    report = init_from(fresh, plain)
    assert report["new"] == ["music.beat_proj.bias", "music.beat_proj.weight"]
    for k, v in source.state_dict().items():  # every source tensor, normalisers included, copied
        assert torch.equal(fresh.state_dict()[k], v), k
    result = train(small_dataset, tmp_path / "ft", with_beats, init=plain, progress=False)
    assert result.summary["steps"] == 2  # a new run: its own step count
    assert json.loads((tmp_path / "ft" / "init.json").read_text())["new_tensors"] == report["new"]
    tuned, cfg, _ = load_checkpoint(result.last_checkpoint)
    assert cfg.model.beat_phase
    assert torch.equal(tuned.motion_norm.std, source.motion_norm.std)  # normalisers kept, not refitted
    # a checkpoint that does not fit the preset, and --init with --resume, are refused
    wider = FAST.replace(model=dataclasses.replace(FAST.model, width=64))
    with pytest.raises(TroupeError, match="use the preset it was trained with"):
        init_from(PDVAE(wider.model), run.last_checkpoint)
    with pytest.raises(TroupeError, match="use the preset it was trained with"):
        init_from(PDVAE(without.model), result.last_checkpoint)  # it has a part this one lacks
    code = main(["train", "--data", str(small_dataset), "--out", str(run.run_dir), "--resume", "--init",
                 str(run.last_checkpoint), "--quiet"])
    assert code == 2 and "pick one" in capsys.readouterr().err


def test_ddp_on_two_cpu_processes(small_dataset, tmp_path):
    """`--devices 2 --strategy ddp`: Lightning re-runs the command in a second process, which must
    not take the run folder the first one made for someone else's run."""
    out = tmp_path / "ddp"
    cmd = [sys.executable, "-m", "troupe", "train", "--data", str(small_dataset), "--out", str(out), "--preset", "tiny",
           "--max-steps", "2", "--val-every", "2", "--batch-size", "4", "--accelerator", "cpu", "--devices", "2",
           "--strategy", "ddp", "--quiet"]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=600,
                          env={**os.environ, "OMP_NUM_THREADS": "1"})
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.count("trained 2 steps") == 1  # one report, from the primary process
    for name in ("config.json", "metrics.csv", "summary.json", "checkpoints/last.ckpt", "checkpoints/best.ckpt"):
        assert (out / name).is_file(), name
    model, cfg, ckpt = load_checkpoint(out / "checkpoints" / "last.ckpt")
    assert ckpt["global_step"] == 2 and cfg.optim.batch_size == 4


def test_primary_process_from_launcher_variables(monkeypatch):
    from troupe.train.trainer import RANK_VARIABLES, is_primary_process

    for v in RANK_VARIABLES:
        monkeypatch.delenv(v, raising=False)
    assert is_primary_process()
    monkeypatch.setenv("LOCAL_RANK", "0")
    monkeypatch.setenv("NODE_RANK", "0")
    assert is_primary_process()
    for v in RANK_VARIABLES:
        monkeypatch.setenv(v, "1")
        assert not is_primary_process(), v
        monkeypatch.setenv(v, "0")


def test_set_overrides_any_config_field_and_rejects_bad_ones():
    from troupe.config import override, preset

    cfg = override(preset("tiny"), ["loss.kl=5e-3", "optim.warmup_steps=50", "model.siren_hidden=32,32",
                                    "data.stride=none", "model.quadrature=false"])
    assert cfg.loss.kl == 5e-3 and cfg.optim.warmup_steps == 50 and cfg.model.siren_hidden == (32, 32)
    assert cfg.data.stride is None and cfg.model.quadrature is False
    assert preset("tiny").loss.kl == 5e-4  # the preset itself is unchanged
    for bad, words in (("loss.kl", "SECTION.FIELD=VALUE"), ("nope.kl=1", "no section"),
                       ("loss.kk=1", "no field"), ("loss.kl=abc", "not a valid float"),
                       ("loss.kl_warmup_steps=1.5", "not a valid int")):
        with pytest.raises(TroupeError, match=words):
            override(preset("tiny"), [bad])


def test_cli_set_reaches_the_run_config_and_resume_refuses_to_change_the_loss(small_dataset, tmp_path, capsys):
    out = tmp_path / "run"
    args = ["train", "--data", str(small_dataset), "--out", str(out), "--max-steps", "2", "--val-every", "2",
            "--batch-size", "2", "--quiet", "--set", "loss.kl=0.002", "--set", "optim.warmup_steps=1"]
    assert main(args) == 0
    saved = json.loads((out / "config.json").read_text())
    assert saved["loss"]["kl"] == 0.002 and saved["optim"]["warmup_steps"] == 1
    capsys.readouterr()
    assert main(args + ["--resume"]) == 2 and "only optim" in capsys.readouterr().err


def test_cli_resume_keeps_the_runs_own_optimizer_settings(small_dataset, tmp_path):
    """A bare --resume continues with the run's steps, learning rate and warm-up, not the preset's
    defaults (which silently cut a 12000-step run to the tiny preset's 2000); given options still win."""
    out = tmp_path / "run"
    base = ["train", "--data", str(small_dataset), "--out", str(out), "--batch-size", "2", "--quiet"]
    assert main(base + ["--max-steps", "2", "--val-every", "2", "--lr", "5e-4", "--set", "optim.warmup_steps=1"]) == 0
    assert main(base + ["--resume"]) == 0
    saved = json.loads((out / "config.json").read_text())["optim"]
    assert (saved["max_steps"], saved["lr"], saved["warmup_steps"]) == (2, 5e-4, 1)
    assert main(base + ["--resume", "--max-steps", "4"]) == 0
    saved = json.loads((out / "config.json").read_text())["optim"]
    assert (saved["max_steps"], saved["lr"]) == (4, 5e-4)


def test_train_only_updates_the_named_parts_and_refuses_unknown_ones(run, small_dataset, tmp_path):
    """optim.train_only=prior: a fine-tuning that fits the prior to a fixed decoder changes the
    prior's weights and nothing else."""
    from troupe.config import override

    cfg = override(FAST, ["optim.train_only=prior", "optim.max_steps=2", "optim.val_every=2"])
    assert cfg.optim.train_only == ("prior",)
    source, _, _ = load_checkpoint(run.last_checkpoint)
    result = train(small_dataset, tmp_path / "ft", cfg, init=run.last_checkpoint, progress=False)
    tuned, _, _ = load_checkpoint(result.last_checkpoint)
    before, after = source.state_dict(), tuned.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved and all(k.startswith("prior.") for k in moved), sorted(moved)[:5]
    from troupe.model.pdvae import PARTS

    assert {name.split(".")[0] for name, _ in tuned.named_parameters()} <= set(PARTS)  # no part left out
    bad = override(FAST, ["optim.train_only=prior,decodr"])
    with pytest.raises(TroupeError, match="no model part 'decodr'"):
        train(small_dataset, tmp_path / "bad", bad, progress=False)
    assert not (tmp_path / "bad").exists()
    with pytest.raises(TroupeError, match="no model part 'decoder.heads' in this model"):
        train(small_dataset, tmp_path / "bad", override(FAST, ["optim.train_only=decoder.heads"]), progress=False)
    assert not (tmp_path / "bad").exists()
    with pytest.raises(TroupeError, match="cannot change on --resume"):
        train(small_dataset, tmp_path / "ft", override(cfg, ["optim.train_only=decoder"]), resume=True,
              progress=False)


def test_train_only_takes_a_module_inside_a_part_by_its_dotted_path(run, small_dataset, tmp_path):
    """optim.train_only=decoder.head: only the decoder's output layer moves."""
    from troupe.config import override

    cfg = override(FAST, ["optim.train_only=decoder.head", "optim.max_steps=2", "optim.val_every=2"])
    source, _, _ = load_checkpoint(run.last_checkpoint)
    assert [p.shape for p in source.parts_parameters(("decoder.head",))] == [source.decoder.head.weight.shape,
                                                                             source.decoder.head.bias.shape]
    assert len(source.parts_parameters(("decoder", "decoder.head"))) == len(list(source.decoder.parameters()))
    result = train(small_dataset, tmp_path / "ft", cfg, init=run.last_checkpoint, progress=False)
    tuned, _, _ = load_checkpoint(result.last_checkpoint)
    before, after = source.state_dict(), tuned.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    assert moved == {"decoder.head.weight", "decoder.head.bias"}, sorted(moved)
