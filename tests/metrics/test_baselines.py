"""The random-clip and retrieval baselines of the quality benchmarks (troupe.metrics.baselines)."""

import numpy as np
import pytest

from troupe import skeleton
from troupe.data import gdance
from troupe.metrics.baselines import Baselines, music_signature, placed


@pytest.fixture(scope="module")
def groups(small_dataset):
    return gdance.load_split(small_dataset, "train", progress=False) + gdance.load_split(
        small_dataset, "test", progress=False)


def test_placed_loops_and_moves_the_clip(groups):
    seq = groups[0]
    rng = np.random.default_rng(0)
    starts = np.array([[3.0, -2.0]] * (seq.num_dancers + 2))  # more dancers than the clip has
    frames = seq.num_frames + 17
    j = placed(seq, starts, frames, rng)
    assert j.shape == (len(starts), frames, skeleton.NUM_JOINTS, 3)
    assert np.allclose(j[:, 0, 0, [0, 2]], starts, atol=1e-5)  # pelvis starts on the given spot
    # looped: frame t and t + num_frames are the same pose up to the shift, for the first dancer
    d0 = j[0, seq.num_frames] - j[0, seq.num_frames, :1]
    assert np.allclose(d0, j[0, 0] - j[0, 0, :1], atol=1e-5)


def test_retrieval_picks_the_nearest_music_and_random_varies(groups):
    base = Baselines(groups)
    rng = np.random.default_rng(0)
    for seq in groups:  # every training group's own music retrieves itself
        assert base.source("retrieval", seq.music, rng) is seq
    picks = {id(base.source("random", groups[0].music, rng)) for _ in range(40)}
    assert len(picks) > 1
    assert music_signature(groups[0].music).shape == (2 * groups[0].music.features.shape[1],)
    with pytest.raises(ValueError, match="unknown baseline"):
        base.source("nearest", groups[0].music, rng)
    with pytest.raises(ValueError, match="at least one"):
        Baselines([])
