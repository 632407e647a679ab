"""Shared fixtures: a small synthetic dataset made once per test session."""

import os

import pytest

from troupe.data.synthetic import SynthConfig, write_dataset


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


SMALL = SynthConfig(groups=5, seed=7, duration_s=10.0, min_dancers=2, max_dancers=6)


@pytest.fixture(scope="session")
def small_config():
    """The settings of ``small_dataset``."""
    return SMALL


@pytest.fixture(scope="session")
def small_dataset(tmp_path_factory):
    """A 5-group, 10 s synthetic dataset in the AIOZ-GDance layout (read-only for tests)."""
    return write_dataset(tmp_path_factory.mktemp("data") / "synth", SMALL, progress=False)
