"""Prior modes (troupe.model.modes): the mixture, its loss term, troupe fit-modes and generation with it."""

import dataclasses

import numpy as np
import pytest
import torch

from cli_helpers import assert_one_line_error, run_cli
from troupe import audio
from troupe.checkpoint import load_checkpoint
from troupe.config import preset
from troupe.data import gdance, music_synth
from troupe.errors import TroupeError
from troupe.fit_modes import collect_targets, fit_prior_modes
from troupe.generate import DanceGenerator
from troupe.model.losses import pdvae_loss
from troupe.model.modes import (ModeParams, PriorBank, choose, dancer_draws, mode_errors, mode_nll, model_draws,
                                sample_modes)
from troupe.model.pdvae import PDVAE
from troupe.train import train as train_run
from test_model import _batch

TINY = preset("tiny")


def _two_modes():
    """Two modes of 3 channels at offsets 0 and 5, weights 0.25 / 0.75."""
    freq = torch.full((2, 3), 0.05)
    offset = torch.stack((torch.zeros(3), torch.full((3,), 5.0)))
    return ModeParams(torch.log(torch.tensor([0.25, 0.75])), freq, offset)


def test_mode_likelihood_follows_the_nearest_mode_and_each_dancer_keeps_its_mode():
    modes, window = _two_modes(), 32
    freq = torch.full((2, 3), 0.05)
    offset = torch.stack((torch.zeros(3), torch.full((3,), 4.9)))  # dancer 0 on mode 0, dancer 1 near mode 1
    err = mode_errors(modes, freq, offset, window)  # (n, K)
    assert err.shape == (2, 2)
    assert err[0, 0] == 0 and err[1, 1] < err[1, 0]
    nll = mode_nll(modes, freq, offset, window)
    # exact at a mode's centre when the other mode is far: -log pi_0
    assert nll[0].item() == pytest.approx(-np.log(0.25), abs=0.05)
    assert nll[1].item() < nll[0].item() + 1.0
    assert choose(modes, torch.tensor([0.1, 0.2499, 0.26, 0.99])).tolist() == [0, 0, 1, 1]
    assert choose(modes, torch.tensor([0.1, 0.5]), greedy=True).tolist() == [1, 1]


def test_prior_modes_loss_trains_the_modes_head_and_needs_modes():
    cfg = dataclasses.replace(TINY.model, window=32, conv_kernel=7, prior_modes=3)
    model = PDVAE(cfg)
    motion, music = _batch(cfg)
    mask = torch.ones(2, 3, dtype=torch.bool)
    out = model(motion, music)
    assert out.prior_modes.freq.shape == (2, 3, cfg.phase_channels) and out.prior_modes.logits.shape == (2, 3)
    res = pdvae_loss(model, out, mask, dataclasses.replace(TINY.loss, prior_modes=1.0), step=0)
    assert torch.isfinite(res.terms["prior_modes"])
    model.zero_grad()
    res.terms["prior_modes"].backward()
    assert model.prior.modes.head.weight.grad.abs().sum() > 0
    assert all(p.grad is None for p in model.encoder.parameters())  # the posterior is the target, detached
    plain = PDVAE(dataclasses.replace(cfg, prior_modes=0))
    assert plain.prior.modes is None
    with pytest.raises(ValueError, match="prior_modes"):
        pdvae_loss(plain, plain(motion, music), mask, dataclasses.replace(TINY.loss, prior_modes=1.0), step=0)


def test_group_draws_give_a_group_one_mode_and_the_scale_moves_from_the_prior_to_it():
    g = torch.Generator().manual_seed(0)
    u = dancer_draws((500, 6), 4, bank=False, generator=g, group=True)  # 500 groups of 6 dancers
    assert u.shape == (500, 6) and torch.equal(u, u[:, :1].expand(500, 6))  # one draw per group
    assert 0.45 < u[:, 0].mean() < 0.55 and len(set(u[:, 0].tolist())) == 500  # and the groups differ
    assert torch.equal(dancer_draws((2, 3), 4, bank=True, group=True, generator=torch.Generator().manual_seed(1))[:, 0],
                       dancer_draws((2, 3), 4, bank=True, group=True, generator=torch.Generator().manual_seed(1))[:, 2])
    cfg = dataclasses.replace(TINY.model, prior_modes=4, mode_group=True)
    assert torch.equal(model_draws(cfg, (5,), torch.Generator().manual_seed(2)),
                       dancer_draws((5,), 4, False, torch.Generator().manual_seed(2), group=True))
    assert model_draws(dataclasses.replace(cfg, prior_modes=0), (5,)) is None
    modes, u = _two_modes(), torch.tensor([0.1, 0.9])  # dancer 0 takes mode 0 (offset 0), dancer 1 mode 1 (5)
    prior_f, prior_o = torch.full((3,), 0.03), torch.full((3,), 1.0)
    f1, o1 = sample_modes(modes, u, prior_f, prior_o)
    torch.testing.assert_close(o1, modes.offset)
    torch.testing.assert_close(f1, modes.freq)
    f0, o0 = sample_modes(modes, u, prior_f, prior_o, scale=0.0)  # the paper's prior
    torch.testing.assert_close(f0, prior_f.expand(2, 3))
    torch.testing.assert_close(o0, prior_o.expand(2, 3))
    fh, oh = sample_modes(modes, u, prior_f, prior_o, scale=0.5)
    torch.testing.assert_close(oh, torch.tensor([[0.5] * 3, [3.0] * 3]))
    torch.testing.assert_close(fh, torch.full((2, 3), 0.04))


def test_sampling_modes_at_scale_zero_is_the_paper_prior_and_a_group_draw_is_seeded():
    cfg = dataclasses.replace(TINY.model, window=32, conv_kernel=7, prior_modes=3, mode_group=True)
    model, plain = PDVAE(cfg).eval(), PDVAE(dataclasses.replace(cfg, prior_modes=0)).eval()
    plain.load_state_dict(model.state_dict(), strict=False)
    with torch.no_grad():
        model.prior.modes.head.bias.view(3, -1)[:, 1 + cfg.phase_channels:] = torch.tensor([[-2.0], [0.0], [2.0]])
    _, music = _batch(cfg)
    seeded = lambda m: m.sample(music, 4, torch.Generator().manual_seed(1))  # noqa: E731
    a = seeded(model)
    torch.testing.assert_close(a, seeded(model))
    assert not torch.allclose(a, seeded(plain), atol=1e-4)
    model.cfg = dataclasses.replace(cfg, mode_scale=0.0)
    torch.testing.assert_close(seeded(model), seeded(plain))


@pytest.fixture(scope="module")
def fitted(tiny_checkpoint, small_dataset, tmp_path_factory):
    out = tmp_path_factory.mktemp("modes") / "modes.ckpt"
    report = fit_prior_modes(tiny_checkpoint, [small_dataset], out, modes=4, steps=300, progress=False)
    return out, report


def test_fit_modes_fits_only_the_head_and_beats_one_mode(fitted, tiny_checkpoint):
    out, report = fitted
    assert report["train_nll_all"] < report["train_error_one_mode"]  # the mixture explains the posteriors better
    model, cfg, ckpt = load_checkpoint(out)
    base, base_cfg, _ = load_checkpoint(tiny_checkpoint)
    assert cfg.model == dataclasses.replace(base_cfg.model, prior_modes=4)
    assert ckpt["troupe"]["prior_modes_fit"]["modes"] == 4
    fitted_state, base_state = model.state_dict(), base.state_dict()
    assert set(fitted_state) - set(base_state) == {"prior.modes.head.weight", "prior.modes.head.bias"}
    assert all(torch.equal(base_state[k], fitted_state[k]) for k in base_state)
    assert model.prior.modes.head.weight.abs().sum() > 0  # moved off its zero start


def _seeded_dance(checkpoint, folder, dancers: int):
    """A 6 s house track written to ``folder``, and a dance of it generated twice with one seed:
    -> (song path, generator, the dance), after checking that both runs are identical."""
    song = folder / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 6.0, seed=5), song)
    gen = DanceGenerator.from_checkpoint(checkpoint)
    a, b = (gen.generate(song, dancers=dancers, seed=3, foot_lock=False, beat_snap=False) for _ in range(2))
    np.testing.assert_array_equal(a.joints, b.joints)
    return song, gen, a


def test_a_model_with_modes_gives_dancers_their_own_frequencies_and_stays_seeded(fitted, tmp_path):
    out, _ = fitted
    song, gen, _ = _seeded_dance(out, tmp_path, 6)
    model = gen.model
    feats = torch.from_numpy(np.ascontiguousarray(audio.music_features(song).features[:model.cfg.window], dtype=np.float32))
    prior, modes, _, _ = model.music_context(feats[None])
    k = choose(modes.index(0), torch.rand(64, generator=torch.Generator().manual_seed(0)))
    assert len(set(k.tolist())) > 1 and len({tuple(f.tolist()) for f in modes.freq[0][k]}) > 1  # dancers differ
    assert set(choose(modes.index(0), torch.rand(8), greedy=True).tolist()) == {int(modes.logits[0].argmax())}


def test_fit_modes_command_refuses_bad_input_without_writing(fitted, small_dataset, tmp_path, capsys):
    out, _ = fitted
    before = out.read_bytes()
    code, _, err = run_cli(["fit-modes", "--checkpoint", str(out), "--data", str(small_dataset), "--out",
                            str(tmp_path / "again.ckpt"), "--steps", "5", "--quiet"], capsys)
    assert code == 2 and "already has 4 prior modes" in err
    assert_one_line_error(err)
    code, _, err = run_cli(["fit-modes", "--checkpoint", str(out), "--data", str(small_dataset), "--out", str(out),
                            "--steps", "5", "--quiet"], capsys)
    assert code == 2 and out.read_bytes() == before
    assert_one_line_error(err)
    code, _, err = run_cli(["fit-modes", "--checkpoint", str(out), "--data", str(tmp_path), "--out",
                            str(tmp_path / "x.ckpt"), "--modes", "1", "--quiet"], capsys)
    assert code == 2 and "at least 2" in err and not (tmp_path / "x.ckpt").exists()


def test_fit_modes_stores_how_generation_samples_the_modes_and_refuses_a_bad_scale(tiny_checkpoint, small_dataset,
                                                                                        tmp_path, capsys):
    out = tmp_path / "group.ckpt"
    code, stdout, _ = run_cli(["fit-modes", "--checkpoint", str(tiny_checkpoint), "--data", str(small_dataset), "--out",
                               str(out), "--bank", "--modes", "3", "--group", "--scale", "0.5", "--quiet"], capsys)
    assert code == 0 and "wrote" in stdout
    _, cfg, ckpt = load_checkpoint(out)
    assert cfg.model.mode_group and cfg.model.mode_scale == 0.5
    assert ckpt["troupe"]["prior_modes_fit"]["group"] and ckpt["troupe"]["prior_modes_fit"]["scale"] == 0.5
    song, gen, a = _seeded_dance(out, tmp_path, 4)
    assert a.num_dancers == 4
    for bad in ("-0.1", "2.5", "nan"):
        code, _, err = run_cli(["fit-modes", "--checkpoint", str(tiny_checkpoint), "--data", str(small_dataset),
                                "--out", str(tmp_path / "bad.ckpt"), "--scale", bad, "--quiet"], capsys)
        assert code == 2 and "--scale must be between 0 and 2" in err and not (tmp_path / "bad.ckpt").exists()
        assert_one_line_error(err)


def test_fit_modes_names_a_folder_that_is_no_dataset(tiny_checkpoint, tmp_path):
    with pytest.raises(TroupeError, match="motions_smpl"):
        fit_prior_modes(tiny_checkpoint, [tmp_path], tmp_path / "y.ckpt", progress=False)
    assert not (tmp_path / "y.ckpt").exists()


def test_sampling_a_model_with_modes_gives_dancers_the_modes_frequencies_and_offsets():
    cfg = dataclasses.replace(TINY.model, window=32, conv_kernel=7, prior_modes=3)
    model, plain = PDVAE(cfg).eval(), PDVAE(dataclasses.replace(cfg, prior_modes=0)).eval()
    plain.load_state_dict(model.state_dict(), strict=False)
    _, music = _batch(cfg)
    with torch.no_grad():
        model.prior.modes.head.bias.zero_()  # every mode is the prior's own F and B
    seeded = lambda m: m.sample(music, 4, torch.Generator().manual_seed(1))  # noqa: E731
    torch.testing.assert_close(seeded(model), seeded(plain))
    with torch.no_grad():
        model.prior.modes.head.bias.view(3, -1)[:, 1 + cfg.phase_channels:] = torch.tensor([[-2.0], [0.0], [2.0]])
    a = seeded(model)
    torch.testing.assert_close(a, seeded(model))
    assert not torch.allclose(a, seeded(plain), atol=1e-4)


def test_a_bank_offers_the_rows_whose_music_is_nearest_nearest_first():
    bank = PriorBank(width=2, channels=3, rows=4, modes=2)
    keys = torch.tensor([[0.0, 0.0], [1.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    freq = torch.arange(12.0).view(4, 3) / 100
    offset = -torch.arange(12.0).view(4, 3)
    bank.fill(keys, freq, offset)
    modes = bank(torch.tensor([[0.9, 0.1], [0.1, 9.0]]), None, None)  # two windows' pooled features
    assert modes.logits.shape == (2, 2) and torch.equal(modes.logits, torch.zeros(2, 2))
    torch.testing.assert_close(modes.freq[0], freq[[1, 0]])  # row 1 nearest, then row 0
    torch.testing.assert_close(modes.offset[1], offset[[3, 0]])
    assert choose(modes, torch.tensor([[0.2, 0.7], [0.2, 0.7]])).tolist() == [[0, 1], [0, 1]]
    # a bank's dancers take the nearest rows in turn; a head's draw at random
    assert choose(modes, dancer_draws((2, 5), 2, bank=True)).tolist() == [[0, 1, 0, 1, 0]] * 2
    u = dancer_draws((4000,), 2, bank=False, generator=torch.Generator().manual_seed(0))
    assert 0.45 < u.mean() < 0.55 and len(set(choose(modes.index(0), u).tolist())) == 2
    with pytest.raises(ValueError, match="holds"):
        bank.fill(keys[:3], freq[:3], offset[:3])


def test_fit_modes_bank_stores_the_training_posteriors_and_generates(tiny_checkpoint, small_dataset, tmp_path):
    out = tmp_path / "bank.ckpt"
    report = fit_prior_modes(tiny_checkpoint, [small_dataset], out, modes=3, progress=False, bank=True)
    model, cfg, ckpt = load_checkpoint(out)
    base, base_cfg, _ = load_checkpoint(tiny_checkpoint)
    rows = report["dancer_windows"]
    assert cfg.model == dataclasses.replace(base_cfg.model, prior_modes=3, prior_bank=rows)
    assert ckpt["troupe"]["prior_modes_fit"]["bank"] and "train_nll_all" not in report
    assert model.prior.modes.freq.shape == (rows, cfg.model.phase_channels)
    assert all(torch.equal(v, model.state_dict()[k]) for k, v in base.state_dict().items())
    # the stored rows are the encoder's posterior means of the training windows
    train = gdance.load_split(small_dataset, "train", fps=cfg.model.fps, min_frames=cfg.model.window, progress=False)
    targets = collect_targets(base.eval(), train, progress=False)
    torch.testing.assert_close(model.prior.modes.freq, targets["freq"], atol=1e-4, rtol=1e-3)  # fp16 on disk or not
    song, _, a = _seeded_dance(out, tmp_path, 5)
    plain = DanceGenerator.from_checkpoint(tiny_checkpoint).generate(song, dancers=5, seed=3, foot_lock=False,
                                                                      beat_snap=False)
    assert not np.allclose(a.joints, plain.joints, atol=1e-3)
    with pytest.raises(TroupeError, match="prior_bank"):
        train_run(small_dataset, tmp_path / "run", cfg)
