"""Unusable checkpoint files give one line in the user's words, never a library's internals."""

import argparse
import os
import zipfile

import numpy as np
import pytest
import soundfile as sf
import torch

from troupe import __version__
from troupe.config import REMOVED, TrainConfig, preset
from troupe.errors import TroupeError
from troupe.model.pdvae import PDVAE
from troupe.train.checkpoint import load_checkpoint, read_checkpoint

from cli_helpers import assert_one_line_error, run_cli

#: Words of torch's and miniz's own messages that must never reach a user.
INTERNALS = ("miniz", "PytorchStreamReader", "weights_only", "Unpickler", "central directory")


def _checkpoint(version=__version__, config=None):
    """A troupe checkpoint of an untrained tiny model, as the training run's checkpoints are laid out."""
    cfg = preset("tiny")
    state = {"model." + k: v for k, v in PDVAE(cfg.model).state_dict().items()}
    info = {"config": cfg.to_dict() if config is None else config, "start_mixture": None}
    if version is not None:
        info["version"] = version
    return {"state_dict": state, "troupe": info, "global_step": 3}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    path = tmp_path_factory.mktemp("ckpt") / "good.ckpt"
    torch.save(_checkpoint(), path)
    return path


def refused(path, *words):
    with pytest.raises(TroupeError) as info:
        load_checkpoint(path)
    message = str(info.value)
    assert "\n" not in message and str(path) in message
    for word in words:
        assert word in message, message
    for word in INTERNALS:
        assert word not in message, message
    return message


def test_a_good_checkpoint_loads(good):
    model, cfg, ckpt = load_checkpoint(good)
    assert cfg == preset("tiny") and ckpt["global_step"] == 3 and not model.training


def test_truncated_damaged_and_empty_files_say_so_with_their_size(good, tmp_path):
    data = good.read_bytes()
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(data[: len(data) // 2])
    refused(cut, "truncated", f"{len(data) // 2:,} bytes")
    stub = tmp_path / "stub.ckpt"
    stub.write_bytes(data[:100])
    refused(stub, "truncated", "100 bytes")
    flipped = bytearray(data)  # the bytes of a tensor in the middle, the archive's directory intact
    middle = len(data) // 2
    flipped[middle: middle + 64] = bytes(b ^ 0xFF for b in flipped[middle: middle + 64])
    damaged = tmp_path / "damaged.ckpt"
    damaged.write_bytes(bytes(flipped))
    refused(damaged, "damaged", f"{len(data):,} bytes")
    empty = tmp_path / "empty.ckpt"
    empty.write_bytes(b"")
    refused(empty, "empty", "0 bytes")


def test_files_that_are_no_troupe_checkpoint_say_what_they_are(tmp_path):
    junk = tmp_path / "random.ckpt"
    junk.write_bytes(os.urandom(5000))
    refused(junk, "not a troupe checkpoint", "not a PyTorch file")
    plain = tmp_path / "plain.pt"
    torch.save({"weight": torch.zeros(3)}, plain)
    refused(plain, "not a troupe checkpoint", "plain PyTorch file", "weight")
    tensor = tmp_path / "tensor.pt"
    torch.save(torch.zeros(3), tensor)
    refused(tensor, "not a troupe checkpoint", "Tensor")
    bare = tmp_path / "bare.ckpt"
    torch.save({"state_dict": {"layer.weight": torch.zeros(2)}}, bare)
    refused(bare, "not a troupe checkpoint", "PyTorch checkpoint")
    # Lightning checkpoints of another model: plain hyper-parameters, or Lightning's own objects
    lightning = {"state_dict": {"net.weight": torch.zeros(2)}, "epoch": 1, "global_step": 5,
                 "pytorch-lightning_version": "2.5.0", "hyper_parameters": {"lr": 0.1}}
    other = tmp_path / "other.ckpt"
    torch.save(lightning, other)
    refused(other, "not a troupe checkpoint", "Lightning checkpoint of another model")
    objects = tmp_path / "objects.ckpt"
    torch.save({**lightning, "hyper_parameters": argparse.Namespace(lr=0.1)}, objects)
    refused(objects, "not a troupe checkpoint", "Python objects", "argparse.Namespace")
    archive = tmp_path / "archive.ckpt"
    with zipfile.ZipFile(archive, "w") as zf:
        zf.writestr("notes.txt", "hello")
    refused(archive, "zip archive, not a troupe checkpoint")
    folder = tmp_path / "folder.ckpt"
    folder.mkdir()
    refused(folder, "is a folder")


def test_checkpoints_of_other_troupe_versions_name_the_version(tmp_path):
    future = tmp_path / "future.ckpt"
    torch.save(_checkpoint(version="9.0.0"), future)
    refused(future, "troupe 9.0.0", f"this troupe {__version__}")
    config = preset("tiny").to_dict()
    config["model"]["hyperspace"] = 3  # a setting a later troupe of this major version added
    newer = tmp_path / "newer.ckpt"
    later = __version__.split(".")[0] + ".99.0"
    torch.save(_checkpoint(version=later, config=config), newer)
    refused(newer, f"troupe {later}", "hyperspace")
    unversioned = tmp_path / "unversioned.ckpt"
    torch.save(_checkpoint(version=None), unversioned)
    refused(unversioned, "damaged", "no troupe version")


def test_read_checkpoint_is_the_same_gate(good, tmp_path):
    assert read_checkpoint(good, mmap=True)["global_step"] == 3
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(good.read_bytes()[:1000])
    with pytest.raises(TroupeError, match="truncated"):
        read_checkpoint(cut)


@pytest.mark.parametrize("body, words", [(lambda good: good[:5000], ("truncated", "5,000 bytes")),
                                         (lambda good: os.urandom(3000), ("not a troupe checkpoint", "3,000 bytes"))])
def test_generate_with_an_unusable_checkpoint_is_one_line(good, tmp_path, capsys, body, words):
    bad = tmp_path / "bad.ckpt"
    bad.write_bytes(body(good.read_bytes()))
    click = np.zeros(16000 * 2, np.float32)
    click[::8000] = 0.9  # a click every half second
    sf.write(tmp_path / "clicks.wav", click, 16000)
    code, _, err = run_cli(["generate", str(tmp_path / "clicks.wav"), "--dancers", "2", "--checkpoint", str(bad),
                            "--out", str(tmp_path / "dance.npz")], capsys)
    assert code == 2 and not (tmp_path / "dance.npz").exists()
    assert_one_line_error(err)
    assert all(word in err for word in words) and not any(word in err for word in INTERNALS), err


def _other_value(default):
    """A value a removed option never had by default: the other bool, or the default plus one."""
    return (not default) if isinstance(default, bool) else default + 1


def test_the_shipped_model_loads_and_holds_no_removed_part():
    """The shipped file loads as the tiny preset's model, names no option of docs/experiments.md and holds
    no weights of a removed part (files written before the removal: the tests below)."""
    from troupe.train.checkpoint import shipped_checkpoint

    model, cfg, ckpt = load_checkpoint(shipped_checkpoint())
    saved = ckpt["troupe"]["config"]
    for section, options in REMOVED.items():
        assert not set(options) & set(saved[section])
        assert not set(options) & set(getattr(cfg, section).__dataclass_fields__)
    assert cfg.model == preset("tiny").model
    assert set(model.state_dict()) == {k[len("model."):] for k in ckpt["state_dict"]}


@pytest.mark.parametrize("section, name", [(s, n) for s, options in REMOVED.items() for n in options])
def test_a_removed_option_loads_at_its_default_and_is_refused_at_any_other_value(tmp_path, section, name):
    default = REMOVED[section][name]
    config = preset("tiny").to_dict()
    config[section][name] = default
    assert TrainConfig.from_dict(config) == preset("tiny")
    at_default = tmp_path / "old.ckpt"
    torch.save(_checkpoint(config=config), at_default)
    assert load_checkpoint(at_default)[1] == preset("tiny")
    config[section][name] = _other_value(default)
    with pytest.raises(TroupeError, match=f"config.{section}.{name} = "):
        TrainConfig.from_dict(config)
    other = tmp_path / "other.ckpt"
    torch.save(_checkpoint(config=config), other)
    message = refused(other, f"{section}.{name}", "removed", "docs/experiments.md")
    assert "damaged" not in message


def test_a_removed_option_is_not_taken_for_its_default_by_type_nor_in_another_section():
    config = preset("tiny").to_dict()
    config["model"]["mode_scale"] = True  # == 1.0 in Python, but not the float the option held
    with pytest.raises(TroupeError, match="mode_scale"):
        TrainConfig.from_dict(config)
    config = preset("tiny").to_dict()
    config["data"]["prior_modes"] = 0  # removed from model and loss, never a data option
    with pytest.raises(TroupeError, match="unknown config.data key"):
        TrainConfig.from_dict(config)


def test_weights_of_a_removed_part_are_refused(tmp_path):
    """A checkpoint whose config holds the removed options at their defaults but whose weights hold a part
    only a removed option built (a prior-modes head) builds another model: refused, naming the tensor."""
    ckpt = _checkpoint()
    ckpt["state_dict"]["model.prior.modes.head.weight"] = torch.zeros(3, 64)
    path = tmp_path / "modes.ckpt"
    torch.save(ckpt, path)
    refused(path, "prior.modes.head.weight", "do not match its own config")
