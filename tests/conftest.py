"""Shared fixtures: a small synthetic dataset made once per test session."""

import os
from pathlib import Path

import pytest
import torch

from troupe.synth.dataset import SynthConfig, write_dataset


@pytest.fixture(autouse=True, scope="session")
def _private_feature_cache(tmp_path_factory):
    """Keep the music-feature cache of the tests out of the user's home."""
    old = os.environ.get("TROUPE_CACHE")
    os.environ["TROUPE_CACHE"] = str(tmp_path_factory.mktemp("cache"))
    yield
    if old is None:
        os.environ.pop("TROUPE_CACHE", None)
    else:
        os.environ["TROUPE_CACHE"] = old


def pytest_configure(config):
    """Compile librosa's numba kernels once, before any test worker starts.

    librosa caches its numba kernels on disk (cache=True). In a fresh environment two
    pytest-xdist workers compiling the same kernel at once write that cache concurrently,
    and the half-written entry later crashes every process that loads it (a segmentation
    fault in piptrack, and in librosa's own beat tracker, which only the tests call, when both
    cases of test_librosa_tracks_the_true_beat ran at once). The xdist controller runs this hook
    before it starts the workers.
    """
    if hasattr(config, "workerinput"):
        return  # a worker: the controller already did it
    import librosa

    from troupe.music import audio
    from troupe.synth import music_synth

    track = music_synth.synthesize("house", 3.0, seed=0)
    audio.extract_features(track.wave, track.sr)
    librosa.beat.beat_track(y=track.wave, sr=track.sr)  # as the tests call it


# Two test workers share two cores: one torch thread each avoids oversubscription (small ops
# ran 10-20x slower with two threads per worker).
torch.set_num_threads(1)

SMALL = SynthConfig(groups=5, seed=7, duration_s=10.0, min_dancers=2, max_dancers=6)


@pytest.fixture(scope="session")
def small_config():
    """The settings of ``small_dataset``."""
    return SMALL


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A 5-group, 10 s synthetic dataset in the AIOZ-GDance layout (read-only for tests)."""
    return write_dataset(tmp_path_factory.mktemp("data") / "synth", SMALL, progress=False)


@pytest.fixture(scope="session")
def tiny_checkpoint(small_dataset, tmp_path_factory):
    """A few-step checkpoint of a very small model trained on ``small_dataset`` (for generation tests)."""
    import dataclasses

    from troupe.config import preset
    from troupe.train.trainer import train

    tiny = preset("tiny")
    cfg = tiny.replace(model=dataclasses.replace(tiny.model, window=64, width=32, ff=64, phase_channels=16),
                       optim=dataclasses.replace(tiny.optim, batch_size=4, max_steps=3, val_every=3))
    return train(small_dataset, tmp_path_factory.mktemp("gen") / "run", cfg, progress=False).last_checkpoint


CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--no-sandbox", "--disable-gpu", "--disable-background-networking", "--disable-component-update",
                 "--disable-sync", "--no-first-run", "--autoplay-policy=no-user-gesture-required"]


@pytest.fixture(scope="module")
def browser():
    """Debian's headless Chromium driven by playwright (skipped only with TROUPE_SKIP_BROWSER=1)."""
    if os.environ.get("TROUPE_SKIP_BROWSER") == "1":
        pytest.skip("TROUPE_SKIP_BROWSER=1")
    if not Path(CHROMIUM).is_file():
        pytest.fail(f"{CHROMIUM} is missing: `make test` installs it (apt-get install chromium); "
                    "set TROUPE_SKIP_BROWSER=1 to skip browser tests")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        chromium = pw.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield chromium
        chromium.close()
