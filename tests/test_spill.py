"""Scratch arrays: layout, page release, and the capsule pass's block updates."""

import numpy as np
import pytest

from troupe import spill
from troupe.generate.separation import _shift_in_blocks


def _rss_mb() -> float:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmRSS"):
                return int(line.split()[1]) / 1024
    pytest.skip("no /proc/self/status")


def test_frame_major_scratch_has_the_asked_shape_and_round_trips():
    a = spill.scratch((5, 7, 24, 3), major_axis=1)
    assert a.shape == (5, 7, 24, 3) and spill.is_spilled(a) and not a.any()
    assert np.moveaxis(a, 1, 0).flags.c_contiguous  # frames outermost in the file
    data = np.random.default_rng(0).standard_normal(a.shape).astype(np.float32)
    a[:] = data
    spill.release(a)
    np.testing.assert_array_equal(a, data)
    with pytest.raises(ValueError, match="major_axis"):
        spill.scratch((2, 3), major_axis=2)


def test_reading_one_frame_of_every_dancer_stays_small_when_frame_major():
    """Fault-around maps the 64 KB around every page read: from a dancer-major file one frame of
    every dancer maps nearly the whole file; frame-major it is one block."""
    n, t = 2000, 300  # 166 MB of float32 joints
    a = spill.scratch((n, t, 24, 3), major_axis=1)
    for s in range(0, n, 250):
        a[s:s + 250] = 1.0
        spill.release(a)
    before = _rss_mb()
    frame = np.array(a[:, [5, 6]])
    grew = _rss_mb() - before
    assert frame.shape == (n, 2, 24, 3) and (frame == 1.0).all()
    assert grew < 20, f"reading 2 frames grew the resident set by {grew:.0f} MB"
    spill.release(a)


def test_shift_in_blocks_equals_adding_the_push_everywhere(monkeypatch):
    rng = np.random.default_rng(1)
    joints = rng.standard_normal((6, 40, 24, 3)).astype(np.float32)
    push = np.zeros((6, 40, 2))
    push[2, 10:20] = rng.standard_normal((10, 2))
    push[4, 30:] = 0.25
    expected = joints.copy()
    expected[..., [0, 2]] += push[:, :, None, :].astype(np.float32)
    for major in (0, 1):
        disk = spill.scratch(joints.shape, major_axis=major)
        disk[:] = joints
        _shift_in_blocks(disk, push)
        np.testing.assert_array_equal(disk, expected)
    mem = joints.copy()
    _shift_in_blocks(mem, push)
    np.testing.assert_array_equal(mem, expected)
