"""GenerateOptions: one frozen, checked object for every option of a generation; DanceGenerator.generate
takes it and keyword overrides of its fields."""

import dataclasses
import inspect
import subprocess
import sys

import numpy as np
import pytest

from troupe.constants import MAX_TEMPERATURE
from troupe.errors import TroupeError
from troupe.generate.generator import DanceGenerator
from troupe.generate.options import ENGINE_HELP, ENGINES, FIELDS, GenerateOptions
from troupe.music.audio import MusicFeatures


@pytest.fixture(scope="module")
def gen():
    return DanceGenerator.from_checkpoint()


@pytest.fixture(scope="module")
def feats(gen):
    """Three seconds of random music features at the model's rate, a beat every half second."""
    frames = 3 * gen.cfg.fps
    x = np.random.default_rng(0).standard_normal((frames, gen.cfg.music_dim)).astype(np.float32)
    return MusicFeatures(x, np.arange(0, frames, gen.cfg.fps // 2), gen.cfg.fps, 120.0, 3.0)


BAD = [
    ("temperature", -0.5, "--temperature must be between 0 and 3, got -0.5"),
    ("temperature", MAX_TEMPERATURE + 0.5, "--temperature must be between 0 and 3, got 3.5"),
    ("temperature", float("nan"), "--temperature must be between 0 and 3, got nan"),
    ("unison", 1.5, "--unison must be between 0 and 1, got 1.5"),
    ("unison", float("nan"), "--unison must be between 0 and 1"),
    ("engine", "magic", "--engine must be one of neural, match, got 'magic'"),
    ("batch", 0, "--batch must be at least 1, got 0"),
    ("precision", "fp16", "--precision must be one of auto, fp32, bf16, got 'fp16'"),
    ("every", 0.0, "--every must be a positive number of seconds or 'sections', got 0.0"),
    ("every", "often", "--every must be a positive number of seconds or 'sections', got 'often'"),
    ("duration", 0.0, "--duration must be between 0 and 1800 s (raise the limit with --max-seconds), got 0.0"),
    ("max_dancers", 0, "--max-dancers must be at least 1, got 0"),
    ("max_seconds", -1.0, "--max-seconds must be a positive number of seconds, got -1.0"),
    ("database", "db.npz", "--database is only for --engine match (the engine is neural)"),
    ("every", "sections", "--every sections acts only with --formations, the formations to change between"),
    ("every", 3.0, "--every 3 acts only with --formations"),
]


@pytest.mark.parametrize("field, value, message", BAD, ids=[f"{b[0]}={b[1]!r}" for b in BAD])
def test_a_value_out_of_range_is_one_line_naming_the_flag(field, value, message):
    with pytest.raises(TroupeError) as info:
        GenerateOptions(**{field: value})
    assert message in str(info.value) and "\n" not in str(info.value)
    with pytest.raises(TroupeError) as again:  # replace checks again
        GenerateOptions().replace(**{field: value})
    assert str(again.value) == str(info.value)


def test_good_values_pass_and_the_defaults_are_generates_old_keywords():
    GenerateOptions(temperature=0, unison=1, formations=("line", "grid"), every="sections", batch=1, precision="bf16",
                    duration=1800.0)
    GenerateOptions(engine="match", database="db.npz", temperature=np.float32(0.5), unison=np.float64(0.9))
    opts = GenerateOptions()
    assert (opts.seed, opts.batch, opts.every, opts.change_every, opts.precision, opts.engine, opts.database) == (
        0, 32, None, 8.0, "auto", "neural", None)
    assert opts.foot_lock and opts.beat_snap and opts.sway and opts.ground and opts.steps and opts.turns
    assert ENGINES == ("neural", "match") and set(ENGINE_HELP) == set(ENGINES)
    assert FIELDS == {f.name for f in dataclasses.fields(GenerateOptions)} and "on_progress" not in FIELDS


@pytest.mark.parametrize("every, duration, message", [
    (10.0, 10.0, "--formations would change every 10 s, so never in the 10.0-s dance; give --every under 10.0 s, "
                 "or --formation line to hold one formation"),
    (None, 5.0, "--formations would change every 8 s (the default of --every), so never in the 5.0-s dance"),
])
def test_formations_that_would_never_change_are_refused(every, duration, message):
    with pytest.raises(TroupeError) as info:
        GenerateOptions(formations=("line", "circle"), every=every, duration=duration)
    assert message in str(info.value) and "\n" not in str(info.value)
    GenerateOptions(formations=("line", "circle"), every=9.9, duration=10.0)  # one change, at 9.9 s
    GenerateOptions(formations=("line", "circle"), every="sections", duration=10.0)  # the music says (formation_times)


def test_options_are_frozen_and_replace_makes_a_new_checked_copy():
    opts = GenerateOptions(seed=3, formations=["line", "circle"])
    with pytest.raises(dataclasses.FrozenInstanceError):
        opts.seed = 4
    assert opts.formations == ("line", "circle")  # a list given is kept as a tuple
    hot = opts.replace(temperature=2.0, engine="match")
    assert (hot.seed, hot.temperature, hot.engine) == (3, 2.0, "match") and opts.temperature == 1.0
    assert opts.replace() is opts
    with pytest.raises(TypeError, match="'temprature'"):
        opts.replace(temprature=2.0)


def test_latents_are_for_the_neural_engine_only():
    with pytest.raises(TroupeError, match="^latents are only for --engine neural"):
        GenerateOptions(engine="match", latents=[])


def test_the_module_is_light():
    """The command line builds its parser from ENGINES: importing the options must not import torch."""
    code = "import sys, troupe.generate.options; print('torch' in sys.modules, 'scipy' in sys.modules)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0 and proc.stdout.split() == ["False", "False"], proc.stderr[-2000:]


def test_generate_takes_options_and_keyword_overrides_alike(gen, feats):
    """options + keywords, keywords alone: the same dance bit for bit; the keywords win over the options'."""
    opts = GenerateOptions(seed=3, duration=2.0, beat_snap=True, formation_name="line", precision="fp32")
    a = gen.generate(feats, 2, opts, beat_snap=False)
    b = gen.generate(feats, dancers=2, seed=3, duration=2.0, beat_snap=False, formation_name="line",
                     precision="fp32")
    np.testing.assert_array_equal(a.joints, b.joints)
    assert a.meta["beat_snap"] is False and a.meta["engine"] == "neural" and "database" not in a.meta
    assert opts.beat_snap  # the caller's options are left as they were


def test_generate_refuses_an_unknown_keyword_and_a_positional_seed(gen, feats):
    with pytest.raises(TypeError, match="'beatsnap'"):
        gen.generate(feats, 2, beatsnap=False)
    with pytest.raises(TypeError, match="options must be a GenerateOptions, got int"):
        gen.generate(feats, 2, 7)
    with pytest.raises(TroupeError, match="^--unison must be between 0 and 1"):
        gen.generate(feats, 2, GenerateOptions(), unison=2.0)
    sig = inspect.signature(DanceGenerator.generate)
    assert sig.parameters["on_progress"].kind is inspect.Parameter.KEYWORD_ONLY


def test_a_missing_motion_database_is_refused_before_the_music_is_read(gen, tmp_path):
    """Engine match with a --database that is not there: one line, before the music (which is not there
    either) is looked at."""
    for db, says in ((tmp_path / "none.npz", "not found"), (tmp_path, "is a folder")):
        with pytest.raises(TroupeError, match=f"^motion database .* {says}"):
            gen.generate(tmp_path / "no-song.wav", 2, engine="match", database=str(db))
