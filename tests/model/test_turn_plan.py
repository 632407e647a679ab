"""Turn plans (troupe.model.turn_plan): headings apart from the body, drawn from the data's phrases."""

import dataclasses
from types import SimpleNamespace

import numpy as np
import pytest
import torch

from troupe import skeleton
from troupe.model import turn_plan
from troupe.model.turn_plan import heading, slow_heading, turn
from troupe.music import audio

FPS = 30


def _poses(n: int, t: int, yaw: np.ndarray, seed: int = 0) -> np.ndarray:
    """Poses (n, t, 72): small random joint angles, the root facing ``yaw`` (n, t) radians with a little tilt."""
    rng = np.random.default_rng(seed)
    poses = (0.2 * rng.standard_normal((n, 1, 72)) * np.ones((1, t, 1))).astype(np.float32)
    poses[..., :3] = 0.0
    poses[..., 0] = 0.1  # a forward lean, which turning must keep
    return turn(poses, yaw)


def _step_turn(t: int, at: int, by: float, frames: int = 6) -> np.ndarray:
    """A heading (t,) that holds 0, turns by ``by`` radians over ``frames`` frames from frame ``at``, then holds."""
    return by * np.clip((np.arange(t) - at) / frames, 0.0, 1.0)


def test_turning_adds_to_the_heading_about_the_pelvis():
    t = 50
    yaw = np.linspace(0.0, 3.0, t)[None]
    poses = _poses(1, t, np.zeros((1, t)))
    turned = turn(poses, yaw)
    np.testing.assert_allclose(heading(turned) - heading(poses), yaw, atol=1e-4)
    root = np.zeros((1, t, 3), np.float32)
    a, b = skeleton.smpl_to_joints(poses, root), skeleton.smpl_to_joints(turned, root)
    np.testing.assert_allclose(b[:, :, 0], a[:, :, 0], atol=1e-5)  # the pelvis does not move
    # every joint keeps its height and its distance from the vertical through the pelvis
    np.testing.assert_allclose(b[..., 1], a[..., 1], atol=1e-4)
    np.testing.assert_allclose(np.linalg.norm(b[..., [0, 2]], axis=-1), np.linalg.norm(a[..., [0, 2]], axis=-1),
                               atol=1e-4)


def test_the_slow_heading_keeps_turns_sharp_and_leaves_twists_out():
    t = 240
    pivot = _step_turn(t, 100, np.pi)  # a half turn in 0.2 s
    twist = np.radians(12.0) * np.sin(2 * np.pi * np.arange(t) / 15)  # a hip twist, two a second
    poses = _poses(2, t, np.stack((pivot, pivot + twist)))
    slow = slow_heading(heading(poses), FPS)
    np.testing.assert_allclose(slow[0], pivot, atol=1e-4)  # the turn stays as sharp as it was
    away = np.abs(np.arange(t) - 103) > 15  # away from the pivot, the twist is not a turn
    away[:8] = away[-8:] = False
    assert np.abs(slow[1] - pivot)[away].max() < np.radians(1.0)
    free = heading(turn(poses, -slow))  # turned back by the slow heading: what is left is the body's own
    assert np.abs(free[0]).max() < 1e-3
    np.testing.assert_allclose(free[1], (heading(poses) - slow)[1], atol=1e-3)
    assert np.ptp(free[1]) > np.radians(18.0)  # the twist stays with the body


def _sequence(yaw: np.ndarray, bpm: float = 120.0, seed: int = 0) -> SimpleNamespace:
    """A group sequence (what fit_turn_plan reads) whose dancers face ``yaw`` (n, t), on a click track's beats."""
    n, t = yaw.shape
    beats = np.arange(0.0, t / FPS, 60.0 / bpm)
    features = np.zeros((t, audio.FEATURE_DIM), np.float32)
    features[:, turn_plan.ONSET] = 1.0
    music = audio.MusicFeatures(features, np.round(beats * FPS).astype(np.int64), FPS, bpm, t / FPS,
                                beat_times=beats)
    return SimpleNamespace(smpl_poses=_poses(n, t, yaw, seed), music=music)


def test_phrases_are_eight_counts_and_the_last_is_extended():
    beats = np.arange(20) * 15.0
    phrases = turn_plan.phrase_bounds(beats)
    assert [p[0] for p in phrases] == [0.0, 120.0, 240.0]
    assert all(len(p) == turn_plan.PHRASE_COUNTS + 1 for p in phrases)
    np.testing.assert_allclose(phrases[-1], 240.0 + 15.0 * np.arange(9))
    times = turn_plan.sample_times(phrases[0])
    assert times[0] == 0.0 and times[-1] == 120.0 and len(times) == 8 * turn_plan.SAMPLES_PER_COUNT + 1


def test_a_plan_keeps_turning_phrases_whole_and_counts_still_ones():
    t = 16 * 15 + 1  # two phrases of 8 beats at 120 bpm
    # the first dancer makes a half turn on count 3 of the second phrase, the other mirrors it
    yaw = _step_turn(t, 120 + 3 * 15, np.pi)
    seq = _sequence(np.stack((yaw, -yaw)))
    plan = turn_plan.fit_turn_plan([seq], FPS)
    turn_plan.check_plan(plan)
    assert len(plan["back"]) == 1 and int(plan["still"].sum()) == 1  # one kept, one still
    rows = plan["tracks"].float().numpy()
    assert rows.shape == (2, 8 * turn_plan.SAMPLES_PER_COUNT + 1)
    np.testing.assert_allclose(rows[:, -1], [np.pi, -np.pi], atol=0.01)
    turn_starts = [int(np.argmax(np.abs(r) > 0.1)) for r in rows]
    assert turn_starts == [3 * turn_plan.SAMPLES_PER_COUNT + 1] * 2  # just after count 3, for both dancers
    assert int(plan["back"][0]) == 0  # the group faced the front when it began


def test_drawn_turns_land_on_the_new_musics_counts_and_carry_on():
    t = 16 * 15 + 1
    seq = _sequence(np.stack([_step_turn(t, 120 + 3 * 15, 2 * np.pi)] * 2))  # a spin, so each phrase ends facing front
    plan = turn_plan.fit_turn_plan([seq], FPS)
    plan["still"][:] = 0  # every phrase turns, so the draw is known
    bpm, frames = 90.0, 30 * FPS
    beats = np.arange(0.5, frames / FPS, 60.0 / bpm) * FPS  # a slower track that starts half a second in
    onset = np.ones(frames)
    h = turn_plan.draw_turns(plan, beats, onset, 3, frames, np.random.default_rng(0)).headings()
    assert h.shape == (3, frames)
    assert np.all(h[:, : int(beats[0])] == 0.0)  # nothing before the first beat
    period = 60.0 / bpm * FPS
    for p, counts in enumerate(turn_plan.phrase_bounds(beats)[:3]):
        f = int(round(counts[0] + 3 * period))  # count 3 of phrase p: the spin begins there
        np.testing.assert_allclose(h[:, f - 1], p * 2 * np.pi, atol=0.01)  # (the plan stores float16)
        np.testing.assert_allclose(h[:, f + int(period)], (p + 1) * 2 * np.pi, atol=0.02)  # one count later: done
    # each phrase starts where the last one left the dancer: headings carry from phrase to phrase
    assert np.all(np.diff(h, axis=1) >= -1e-9)


def test_a_group_facing_away_draws_from_the_phrases_that_began_facing_away():
    t = 24 * 15 + 1
    yaw = _step_turn(t, 3 * 15, np.pi) + _step_turn(t, 120 + 3 * 15, np.pi) + _step_turn(t, 240 + 15, np.pi / 2)
    plan = turn_plan.fit_turn_plan([_sequence(np.stack([yaw] * 2))], FPS)
    assert plan["back"].tolist() == [0, 1, 0]  # the second phrase began facing away
    plan["still"][:] = 0
    beats = np.arange(0.0, 60.0, 0.5) * FPS
    h = turn_plan.draw_turns(plan, beats, np.ones(1800), 2, 1800, np.random.default_rng(3)).headings()
    for counts in turn_plan.phrase_bounds(beats)[:-1]:
        start = h[0, int(round(counts[0]))]
        began_back = np.cos(start) < 0
        end = h[0, int(round(counts[-1]))]
        if began_back:  # only the phrase that began facing away can be drawn: a half turn back to the front
            assert abs(end - start - np.pi) < 0.02


def test_the_same_seed_draws_the_same_turns():
    t = 16 * 15 + 1
    plan = turn_plan.fit_turn_plan([_sequence(np.stack([_step_turn(t, 150, np.pi / 2)] * 2))], FPS)
    beats = np.arange(0.0, 20.0, 0.5) * FPS
    a = turn_plan.draw_turns(plan, beats, np.ones(600), 4, 600, np.random.default_rng(1))
    b = turn_plan.draw_turns(plan, beats, np.ones(600), 4, 600, np.random.default_rng(1))
    np.testing.assert_array_equal(a.headings(), b.headings())
    # any dancers' headings, a chunk at a time, are those of the whole draw
    np.testing.assert_array_equal(a.headings(slice(1, 3)), a.headings()[1:3])
    np.testing.assert_array_equal(a.headings(np.array([3, 0])), a.headings()[[3, 0]])
    # music without beats: no phrase, no turn
    assert not turn_plan.draw_turns(plan, np.zeros(0), np.ones(600), 2, 600, np.random.default_rng(1)).headings().any()
    with pytest.raises(ValueError, match="another format"):
        turn_plan.check_plan(dict(plan, version=0))


def test_training_fits_a_plan_and_generation_turns_along_it(small_dataset, tmp_path):
    from troupe.config import preset
    from troupe.generate.generator import DanceGenerator
    from troupe.synth import music_synth
    from troupe.train.checkpoint import export_checkpoint, load_checkpoint
    from troupe.train.trainer import train

    tiny = preset("tiny")
    cfg = tiny.replace(model=dataclasses.replace(tiny.model, window=64, width=32, ff=64, phase_channels=16),
                       optim=dataclasses.replace(tiny.optim, batch_size=4, max_steps=2, val_every=2))
    ckpt = train(small_dataset, tmp_path / "run", cfg, progress=False).last_checkpoint
    _, _, info = load_checkpoint(ckpt)
    plan = info["troupe"]["turn_plan"]
    turn_plan.check_plan(plan)
    assert len(plan["back"]) > 0  # the synthetic groups turn
    gen = DanceGenerator.from_checkpoint(ckpt)
    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 12.0, seed=5), song)
    feats = audio.music_features(song, fps=FPS)
    kw = dict(dancers=3, seed=4, foot_lock=False, beat_snap=False)
    dance = gen.generate(feats, **kw)
    assert dance.meta["turns"] is True
    want = turn_plan.draw_turns(plan, feats.beat_positions, feats.features[:, turn_plan.ONSET], 3, dance.num_frames,
                                np.random.default_rng([4, turn_plan.SEED_STREAM])).headings()
    got = slow_heading(heading(dance.smpl_poses), FPS)
    assert np.ptp(want) > 0.5  # the plan turns on this track
    np.testing.assert_allclose(np.cos(got - want), 1.0, atol=0.01)  # the dance faces where the plan says
    plain = gen.generate(feats, turns=False, **kw)
    assert plain.meta["turns"] is False
    np.testing.assert_allclose(plain.root_trans, dance.root_trans, atol=1e-5)  # turns do not move the paths
    assert not np.allclose(np.cos(slow_heading(heading(plain.smpl_poses), FPS) - want), 1.0, atol=0.01)
    # a checkpoint without a plan (made before plans existed) is given one by exporting it with the plan
    bare = torch.load(ckpt, weights_only=True)
    del bare["troupe"]["turn_plan"]
    torch.save(bare, tmp_path / "bare.ckpt")
    assert DanceGenerator.from_checkpoint(tmp_path / "bare.ckpt").generate(feats, **kw).meta["turns"] is False
    export_checkpoint(tmp_path / "bare.ckpt", tmp_path / "planned.ckpt", turn_plan=plan)
    again = DanceGenerator.from_checkpoint(tmp_path / "planned.ckpt").generate(feats, **kw)
    np.testing.assert_allclose(np.cos(slow_heading(heading(again.smpl_poses), FPS) - want), 1.0, atol=0.02)
