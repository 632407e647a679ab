import json

import numpy as np
import pytest
import soundfile as sf
import torch

from troupe import skeleton
from troupe.cli.main import main
from troupe.constants import DEFAULT_UNISON
from troupe.errors import TroupeError
from troupe.generate.generator import (
    DanceGenerator,
    blend_weights,
    colour_graph,
    resolve_collisions,
    window_starts,
)
from troupe.model.phase import unison_noise
from troupe.music import audio
from troupe.outputs.choreography import Choreography
from troupe.start_positions import formation
from troupe.synth import music_synth


@pytest.fixture(scope="module")
def checkpoint(tiny_checkpoint):
    return tiny_checkpoint


@pytest.fixture(scope="module")
def song(tmp_path_factory):
    path = tmp_path_factory.mktemp("song") / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 12.0, seed=5), path)
    return path


@pytest.fixture(scope="module")
def gen(checkpoint):
    return DanceGenerator.from_checkpoint(checkpoint)


def test_windows_cover_the_track_and_blend_to_one():
    for total in (64, 65, 100, 333):
        starts = window_starts(total, 64)
        assert starts[0] == 0 and starts[-1] == total - 64
        acc = np.zeros(total)
        for s, w in zip(starts, blend_weights(starts, 64)):
            acc[s:s + 64] += w
        np.testing.assert_allclose(acc, 1.0, atol=1e-6)


def test_colouring_separates_neighbours_with_few_colours():
    for n in (1, 7, 300):
        pos = formation("grid", n)
        colours = colour_graph(pos, k=4)
        if n > 1:
            from scipy.spatial import cKDTree

            _, idx = cKDTree(pos).query(pos, min(5, n))
            assert all(colours[i] != colours[j] for i, row in enumerate(idx) for j in row[1:])
        assert colours.max() + 1 <= 9  # bounded by degree + 1, not by n


def test_collision_resolution_separates_crossing_dancers():
    t = np.linspace(-2, 2, 60)
    paths = np.stack([np.stack((t, np.zeros(60)), 1), np.stack((-t, np.zeros(60) + 0.05), 1)])
    fixed = resolve_collisions(paths.astype(np.float32))
    gap = np.linalg.norm(fixed[0] - fixed[1], axis=-1)
    assert gap.min() > 0.6
    assert np.abs(fixed - paths).max() < 1.0  # moved aside, not teleported


def test_collision_resolution_parts_dancers_on_one_spot_without_shoving():
    """Two paths that meet and stay on one spot (a few cm apart, the separation's direction turning
    every frame) are parted at a walking pace: pushing along the per-frame separation shoved them
    back and forth at 4.5 m/s."""
    tt = np.arange(450) / 30.0
    a = np.stack((0.04 * np.sin(2 * np.pi * 1.1 * tt), 0.04 * np.cos(2 * np.pi * 0.8 * tt)), 1)
    b = np.stack((np.maximum(1.5 - 0.5 * tt, 0.0) + 0.04 * np.sin(2 * np.pi * 0.9 * tt + 1.0),
                  0.04 * np.sin(2 * np.pi * 1.3 * tt + 2.0)), 1)
    fixed = resolve_collisions(np.stack([a, b]).astype(np.float32))
    assert np.linalg.norm(fixed[0] - fixed[1], axis=-1).min() > 0.65
    assert (np.linalg.norm(np.diff(fixed, axis=1), axis=-1) * 30).max() < 2.0  # m/s; the input's: 0.76


@pytest.mark.parametrize("n", [1, 7, 64])
def test_shapes_and_finite_values(gen, song, n):
    dance = gen.generate(song, dancers=n, seed=0, duration=3.0)
    t = 90
    assert dance.smpl_poses.shape == (n, t, 72) and dance.root_trans.shape == (n, t, 3)
    assert dance.joints.shape == (n, t, 24, 3)
    assert np.isfinite(dance.smpl_poses).all() and np.isfinite(dance.joints).all()
    if n > 1:
        xz = dance.root_trans[..., [0, 2]]
        d = np.linalg.norm(xz[:, None] - xz[None], axis=-1) + np.eye(n)[:, :, None] * 1e9
        assert d.min() > 0.6  # no two pelvises inside each other


def test_long_music_gives_one_continuous_dance(gen, song):
    feats = audio.music_features(song)
    dance = gen.generate(feats, dancers=3, seed=1)  # 12 s = many 64-frame windows
    assert dance.num_frames == feats.num_frames
    speed = np.linalg.norm(np.diff(dance.joints, axis=1), axis=-1).mean(-1)  # (n, t-1)
    jumps = np.abs(np.diff(speed, axis=1))
    starts = window_starts(feats.num_frames, 64)[1:]
    boundary = np.concatenate([jumps[:, max(0, s - 2):s + 2].ravel() for s in starts])
    assert boundary.max() <= jumps.max()
    assert np.percentile(boundary, 90) <= np.percentile(jumps, 99)


def test_same_seed_same_dance_other_seed_other_dance(gen, song):
    a = gen.generate(song, dancers=2, seed=3, duration=2.0)
    b = gen.generate(song, dancers=2, seed=3, duration=2.0)
    c = gen.generate(song, dancers=2, seed=4, duration=2.0)
    assert np.array_equal(a.smpl_poses, b.smpl_poses) and np.array_equal(a.root_trans, b.root_trans)
    assert not np.allclose(a.smpl_poses, c.smpl_poses)


def test_the_decode_batch_bounds_memory_but_does_not_change_the_dance(gen, song):
    """Dancers of one neighbour-graph colour are decoded in batches; how they are split must not
    matter (each sees only earlier colours' paths)."""
    kw = dict(dancers=24, seed=5, duration=3.0, precision="fp32", formation_name="grid")
    a = gen.generate(song, batch=32, **kw)
    b = gen.generate(song, batch=3, **kw)
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-4)
    np.testing.assert_allclose(a.root_trans, b.root_trans, atol=1e-4)


def test_errors(gen, song):
    with pytest.raises(TroupeError, match="longer than the music"):
        gen.generate(song, dancers=2, duration=60.0)
    with pytest.raises(TroupeError, match="dancers"):
        gen.generate(song, dancers=0)
    with pytest.raises(TroupeError, match="body width"):
        gen.generate(song, dancers=2, start=np.array([[0.0, 0.0], [0.1, 0.0]]))


def test_cli_generate_writes_a_choreography(checkpoint, song, tmp_path, capsys):
    out = tmp_path / "dance.npz"
    start = tmp_path / "start.json"
    start.write_text(json.dumps([[-1.0, 0.0], [1.0, 0.0], [0.0, 1.5]]))
    argv = ["generate", str(song), "--dancers", "3", "--checkpoint", str(checkpoint), "--seed", "2",
            "--duration", "2", "--start", str(start), "--out", str(out), "--quiet"]
    assert main(argv) == 0
    dance = Choreography.load(out)
    assert dance.num_dancers == 3 and dance.num_frames == 60 and dance.meta["seed"] == 2
    np.testing.assert_allclose(dance.root_trans[:, 0, [0, 2]], [[-1, 0], [1, 0], [0, 1.5]], atol=0.2)
    assert dance.meta["music_sha256"] and dance.meta["troupe_version"]
    np.testing.assert_allclose(skeleton.smpl_to_joints(dance.smpl_poses, dance.root_trans), dance.joints, atol=1e-5)
    # the same command again refuses to overwrite; errors are one line, exit 2, nothing written
    capsys.readouterr()
    assert main(argv) == 2 and "--overwrite" in capsys.readouterr().err
    for bad, expect in ((["--dancers", "2"], "lists 3 positions"), (["--checkpoint", str(song)], "checkpoint")):
        other = tmp_path / "other.npz"
        args = [a for a in argv if a != str(out)]
        args[args.index("--out") + 1:args.index("--out") + 1] = [str(other)]
        for i in range(0, len(bad), 2):
            args[args.index(bad[i]) + 1] = bad[i + 1]
        assert main(args) == 2
        err = capsys.readouterr().err
        assert expect in err and len(err.strip().splitlines()) == 1
        assert not other.exists()
    silent = tmp_path / "silent.wav"
    sf.write(silent, np.zeros(22050, np.float32), 22050)
    args = [a if a != str(song) else str(silent) for a in argv]
    args[args.index("--out") + 1] = str(tmp_path / "x.npz")
    assert main(args) == 2 and "silent" in capsys.readouterr().err


def test_shipped_model_dances_without_intersections(song, monkeypatch):
    from troupe import metrics

    monkeypatch.delenv("TROUPE_CHECKPOINT", raising=False)
    dance = DanceGenerator.from_checkpoint().generate(song, dancers=12, seed=0, duration=4.0, formation_name="grid")
    assert dance.joints.shape == (12, 120, 24, 3) and np.isfinite(dance.joints).all()
    assert dance.meta["checkpoint"] == "troupe-synth-tiny.ckpt"
    assert metrics.tif(dance.joints) == 0.0


def test_troupe_bench_writes_json(checkpoint, tmp_path, capsys):
    out = tmp_path / "bench.json"
    assert main(["bench", "--checkpoint", str(checkpoint), "--dancers", "1", "3", "--seconds", "3",
                 "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    from troupe.generate.precision import bf16_supported

    precisions = ["fp32", "bf16"] if bf16_supported() else ["fp32"]
    assert result["machine"]["bf16_native"] == bf16_supported()
    assert result["auto_precision"]["choice"] in ("fp32", "bf16") and result["auto_precision"]["reason"]
    assert [(r["precision"], r["dancers"]) for r in result["results"]] == [(p, n) for p in precisions for n in (1, 3)]
    assert result["matmul_peak_gflops"]["fp32"] > 0 and all(r["dancer_frames_per_s"] > 0 for r in result["results"])
    # both rates are timings (another process on the cores moves either), so only their use is checked
    # the fractions come from the unrounded rate; the JSON keeps it to 0.1 GFLOP/s, which is a large part of a
    # slow run's few GFLOP/s, so the tolerance is that rounding over the peak plus the fraction's own
    for r in result["results"]:
        p = r["precision"]
        peak, sustained = result["matmul_peak_gflops"][p], result["matmul_sustained_gflops"][p]
        assert sustained > 0
        assert r["fraction_of_peak"] == pytest.approx(r["model_gflops"] / peak, abs=5e-4 + 0.05 / peak)
        assert r["fraction_of_sustained_peak"] == pytest.approx(r["model_gflops"] / sustained,
                                                                abs=5e-4 + 0.05 / sustained)
    for r in result["results"]:
        account = r["flops"]
        assert account["total_flops"] == account["music_flops"] + account["dancer_flops"] > 0
        assert 0 < r["model_share_of_wall"] <= 1 and r["model_gflops"] > 0
    printed = capsys.readouterr().out
    assert "GFLOP/s" in printed and ("bf16 not timed" in printed) == (not bf16_supported())


def test_bf16_stays_close_to_fp32_and_auto_picks_a_precision(tmp_path):
    """The tolerance of --precision bf16, on the shipped (tiny preset) model: without foot locking and
    beat snapping, every joint relative to its pelvis within 1 cm of fp32, every joint within 3 cm and a
    mean difference under 2 mm (measured on 3 styles x 2 seeds, each coordinate: relative to the pelvis at
    most 2.7-6.5 mm, 5.5-5.6 mm on this track and seed; in the world max 3.4-6.8 mm and mean 0.13-0.18 mm).
    The poses agree closely because the model's edges run in fp32 under autocast
    (``troupe.model.layers.fp32_layer``). With locking and snapping (the default), a median difference under
    2 mm and a mean under 5 mm (measured on the 6: median 0.08-0.10 mm, mean 0.17-1.61 mm): a contact decision
    at its height or speed threshold may flip a frame, which moves the held point of that contact, and a
    kinematic beat found a frame apart re-times the motion around it by a frame, so the tail is long (max up
    to 21 cm) while most joints agree."""
    from troupe.synth import music_synth

    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("house", 8.0, seed=2), song)
    gen = DanceGenerator.from_checkpoint()
    for lock in (False, True):
        a = gen.generate(song, dancers=6, seed=1, precision="fp32", foot_lock=lock, beat_snap=lock)
        b = gen.generate(song, dancers=6, seed=1, precision="bf16", foot_lock=lock, beat_snap=lock)
        assert a.meta["precision"] == "fp32" and b.meta["precision"] == "bf16"
        diff = np.abs(a.joints - b.joints)
        if lock:
            assert np.median(diff) < 0.002 and diff.mean() < 0.005
        else:
            rel = np.abs((a.joints - a.joints[..., :1, :]) - (b.joints - b.joints[..., :1, :]))
            assert rel.max() < 0.01 and diff.max() < 0.03 and diff.mean() < 0.002


@pytest.mark.parametrize("avx512_bf16, amx, timing, want", [
    (False, False, None, "fp32"),  # plain AVX512: oneDNN's emulation, 3-4x slower
    (False, False, {"fp32_s": 1.0, "bf16_s": 0.1}, "fp32"),  # a timing cannot make emulation native
    (False, True, None, "bf16"),  # AMX
    (True, True, {"fp32_s": 1.0, "bf16_s": 2.0}, "bf16"),  # AMX is not timed
    (True, False, None, "fp32"),  # AVX512-BF16 alone, not timed
    (True, False, {"fp32_s": 0.128, "bf16_s": 0.130, "ratio": 1.02}, "fp32"),  # this project's AMD EPYC
    (True, False, {"fp32_s": 1.0, "bf16_s": 0.95}, "fp32"),  # within the margin: a tie goes to fp32
    (True, False, {"fp32_s": 1.0, "bf16_s": 0.6}, "bf16"),
    (True, False, {"fp32_s": 1.0, "bf16_s": 2.0, "ratio": 0.8}, "bf16"),  # the pairs' ratio decides
])
def test_auto_precision_takes_bf16_only_where_it_is_faster(avx512_bf16, amx, timing, want):
    from troupe.generate.precision import choose

    choice, reason = choose(avx512_bf16, amx, timing)
    assert choice == want and reason


def test_auto_precision_times_once_per_cpu_torch_and_model(monkeypatch, tmp_path):
    """On AVX512-BF16 without AMX the first ``auto`` runs the timing, later ones read it from
    $TROUPE_CACHE/precision.json; another CPU or another model is timed again; ``--help`` says what was
    measured; an unreadable cache is timed again, and a cache that cannot be written is no error."""
    from troupe.generate import precision

    monkeypatch.setenv("TROUPE_CACHE", str(tmp_path / "cache"))
    monkeypatch.setattr(precision, "bf16_units", lambda: (True, False))
    calls = []

    def measure(ratio):
        calls.append(ratio)
        return {"fp32_s": 0.2, "bf16_s": 0.2 * ratio, "ratio": ratio, "dancers": 32}

    assert "Measured on this machine" not in precision.precision_help()
    assert precision.resolve_precision("auto", lambda: measure(1.02), "model A") == "fp32"
    assert precision.resolve_precision("auto", lambda: measure(0.5), "model A") == "fp32"  # cached: not timed
    assert precision.resolve_precision("auto", lambda: measure(0.5), "model B") == "bf16"  # another model
    assert calls == [1.02, 0.5]
    text = precision.precision_help()
    assert "Measured on this machine" in text and "model A: fp32 0.200 s, bf16 0.204 s a window -> fp32" in text
    assert "%" not in text  # argparse would read it as a format
    monkeypatch.setattr(precision, "cpu_model", lambda: "another CPU")
    assert precision.resolve_precision("auto", lambda: measure(0.5), "model A") == "bf16"
    assert len(calls) == 3 and len(precision.read_timings()) == 3
    precision.cache_file().write_text("{not json")
    assert precision.resolve_precision("auto", lambda: measure(1.5), "model A") == "fp32" and len(calls) == 4
    assert precision.resolve_precision("auto", None, "model C") == "fp32"  # nothing to time with: fp32
    monkeypatch.setenv("TROUPE_CACHE", "/proc/no-cache")
    assert precision.resolve_precision("auto", lambda: measure(0.5), "model A") == "bf16"
    monkeypatch.setattr(precision, "bf16_units", lambda: (False, True))
    assert precision.resolve_precision("auto", lambda: measure(9.0), "model D") == "bf16" and len(calls) == 5
    assert precision.resolve_precision("fp32") == "fp32" and precision.resolve_precision("bf16") == "bf16"


def test_bf16_units_from_torch_or_cpuinfo(monkeypatch):
    """torch's probes where it has them, else the flags of /proc/cpuinfo."""
    import torch

    from troupe.generate import precision

    for bf16, amx in ((False, False), (True, False), (False, True)):
        monkeypatch.setattr(torch.cpu, "_is_avx512_bf16_supported", lambda v=bf16: v, raising=False)
        monkeypatch.setattr(torch.cpu, "_is_amx_tile_supported", lambda v=amx: v, raising=False)
        assert precision.bf16_units() == (bf16, amx) and precision.bf16_supported() == (bf16 or amx)
    monkeypatch.delattr(torch.cpu, "_is_amx_tile_supported")
    for flags, want in (({"avx512f", "avx512bw"}, (False, False)), ({"avx512f", "avx512_bf16"}, (True, False)),
                        ({"amx_bf16", "amx_tile"}, (False, True)), (set(), (False, False))):
        monkeypatch.setattr(precision, "_cpu_flags", lambda f=flags: f)
        assert precision.bf16_units() == want


def test_the_generator_times_its_own_decoding():
    """One thread while it times (CPU time of the calling thread), the caller's threads and timing after."""
    import torch

    gen = DanceGenerator.from_checkpoint()
    before, threads = dict(gen.last_timing), torch.get_num_threads()
    t = gen.time_precisions(pairs=1)
    assert t["fp32_s"] > 0 and t["bf16_s"] > 0 and t["ratio"] > 0 and t["dancers"] == 32
    assert gen.last_timing == before and torch.get_num_threads() == threads


def test_a_big_dance_goes_through_scratch_files_with_the_same_result(monkeypatch, tmp_path):
    """Above SPILL_DANCER_FRAMES the arrays live in memory-mapped scratch files; the dance and the
    saved file are the same as in memory."""
    from troupe import spill
    from troupe.synth import music_synth

    song = tmp_path / "song.wav"
    music_synth.write_wav(music_synth.synthesize("latin", 6.0, seed=1), song)
    gen = DanceGenerator.from_checkpoint()
    kw = dict(dancers=5, seed=2, precision="fp32", formations=["line", "circle"], every=3.0)
    ram = gen.generate(song, **kw)
    monkeypatch.setattr(spill, "SPILL_DANCER_FRAMES", 0)
    disk = gen.generate(song, **kw)
    assert spill.is_spilled(disk.joints) and spill.is_spilled(disk.smpl_poses) and not spill.is_spilled(ram.joints)
    np.testing.assert_allclose(disk.joints, ram.joints, atol=1e-5)
    np.testing.assert_allclose(disk.smpl_poses, ram.smpl_poses, atol=1e-5)
    disk.save(tmp_path / "disk.npz")
    ram.save(tmp_path / "ram.npz")
    a, b = Choreography.load(tmp_path / "disk.npz"), Choreography.load(tmp_path / "ram.npz")
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-5)
    assert a.meta == b.meta and a.fps == b.fps


def test_loading_the_shipped_model_does_not_import_lightning():
    """troupe.train.checkpoint reads checkpoints without the training stack (Lightning costs seconds to import)."""
    import subprocess
    import sys

    code = ("import sys; from troupe.generate.generator import DanceGenerator; DanceGenerator.from_checkpoint(None); "
            "print(any(m == 'lightning' or m.startswith('lightning.') for m in sys.modules))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.strip() == "False"


def test_encoded_latents_replace_the_prior(gen, song):
    """generate(latents=encode(...)) decodes the given phase parameters: the noise seed no longer
    matters (but for the turn plan's draw), and latents that do not fit the music or the dancer count are refused."""
    feats = audio.music_features(song, fps=gen.cfg.fps, duration=5.0)
    dance = gen.generate(feats, dancers=2, seed=3, precision="fp32")
    latents = gen.encode(dance.smpl_poses, dance.root_trans, feats)
    assert len(latents) == len(window_starts(dance.num_frames, gen.cfg.window))
    assert latents[0].amp.shape == (2, gen.cfg.phase_channels)
    start = dance.root_trans[:, 0][:, [0, 2]]
    a = gen.generate(feats, dancers=2, seed=0, start=start, latents=latents, precision="fp32", turns=False)
    b = gen.generate(feats, dancers=2, seed=1, start=start, latents=latents, precision="fp32", turns=False)
    np.testing.assert_allclose(a.joints, b.joints, atol=1e-5)
    assert a.meta["latents"] == "given"
    with pytest.raises(TroupeError, match="latents"):
        gen.generate(feats, dancers=2, latents=latents[:-1])
    with pytest.raises(TroupeError, match="latents"):
        gen.generate(feats, dancers=3, latents=latents)
    with pytest.raises(TroupeError, match="encode needs"):
        gen.encode(dance.smpl_poses[:, :10], dance.root_trans[:, :10], feats)
    with pytest.raises(TroupeError, match="encode needs poses"):
        gen.encode(dance.smpl_poses[..., :69], dance.root_trans, feats)


def test_temperature_scales_the_spread_between_dancers(gen, song):
    """temperature 0 decodes the prior's mean for everyone (the seed then only picks what the
    formation does not fix, and the turn plan's draw), and a higher temperature spreads the dancers' poses
    further apart."""
    kw = dict(dancers=4, duration=4.0, formation_name="line", precision="fp32", foot_lock=False, beat_snap=False)
    cold = [gen.generate(song, seed=s, temperature=0.0, turns=False, **kw) for s in (0, 1)]
    np.testing.assert_allclose(cold[0].joints, cold[1].joints, atol=1e-5)
    assert cold[0].meta["temperature"] == 0.0 and "temperature" not in gen.generate(song, **kw).meta

    def spread(t):
        poses = gen.generate(song, seed=2, temperature=t, unison=0.0, **kw).smpl_poses[..., 3:]  # body, not facing
        return float(np.abs(poses - poses.mean(axis=0)).mean())

    assert spread(0.0) < 0.2 * spread(1.0) and spread(1.0) < spread(2.0)
    for bad in (-0.5, 3.5, float("nan")):
        with pytest.raises(TroupeError, match="--temperature"):
            gen.generate(song, dancers=2, temperature=bad)


def test_unison_noise_keeps_each_draw_standard_and_correlates_the_dancers():
    """Each dancer's draws stay N(0, 1); two dancers' correlate by ``unison``; 0 and 1 are the ends."""
    g = torch.Generator().manual_seed(0)
    own, common = torch.randn(20000, 2, 8, generator=g), torch.randn(20000, 1, 8, generator=g)
    for u in (0.0, 0.3, 0.9, 1.0):
        x = unison_noise(own, common, u)  # 20000 groups of 2 dancers
        assert abs(float(x.std()) - 1.0) < 0.02
        assert abs(float(torch.corrcoef(torch.stack((x[:, 0].flatten(), x[:, 1].flatten())))[0, 1]) - u) < 0.02
    assert torch.equal(unison_noise(own, common, 0.0), own)
    torch.testing.assert_close(unison_noise(own, common, 1.0), common.expand_as(own))


def test_unison_makes_the_dancers_share_their_style(gen, song):
    """unison 1 gives every dancer the same draw (the same body motion at temperature 1, unlike
    independent draws) and 0.5 lies between; the seed alone fixes the dance (not the global
    generator). Out of [0, 1] is refused."""
    kw = dict(dancers=4, duration=4.0, formation_name="line", precision="fp32", foot_lock=False, beat_snap=False)

    def spread(**opts):
        dance = gen.generate(song, seed=3, **kw, **opts)
        poses = dance.smpl_poses[..., 3:]  # body, not facing
        return float(np.abs(poses - poses.mean(axis=0)).mean()), dance

    alone, free = spread(unison=0.0)
    assert free.meta["unison"] == 0.0
    together, _ = spread(unison=1.0)
    between, _ = spread(unison=0.5)
    assert gen.generate(song, seed=3, **kw).meta["unison"] == DEFAULT_UNISON
    assert together < 0.05 * alone and together < between < alone
    torch.manual_seed(0)  # the global generator plays no part: the seed's own stream gives the same dance
    np.testing.assert_array_equal(spread(unison=0.0)[1].joints, free.joints)
    for bad in (-0.1, 1.5, float("nan")):
        with pytest.raises(TroupeError, match="--unison"):
            gen.generate(song, dancers=2, unison=bad)


def test_the_shipped_model_redances_an_encoded_dance_closely(tmp_path, monkeypatch):
    """Re-dancing a synthetic group from the shipped model's posterior keeps its body motion: the
    joints relative to the pelvis stay much closer to the original than a prior sample's."""
    from troupe.synth import choreo_synth

    monkeypatch.delenv("TROUPE_CHECKPOINT", raising=False)
    gen = DanceGenerator.from_checkpoint()
    track = music_synth.synthesize("latin", 6.0, seed=2)
    music_synth.write_wav(track, tmp_path / "latin.wav")
    feats = audio.music_features(tmp_path / "latin.wav", fps=gen.cfg.fps)
    group = choreo_synth.dance_for_track(track, 3, seed=4)
    frames = min(feats.num_frames, group.smpl_poses.shape[1])
    poses, root = group.smpl_poses[:, :frames], group.root_trans[:, :frames]
    truth = skeleton.smpl_to_joints(poses, root)
    kw = dict(dancers=3, start=root[:, 0][:, [0, 2]], duration=frames / gen.cfg.fps, foot_lock=False,
              beat_snap=False, precision="fp32")
    redanced = gen.generate(feats, latents=gen.encode(poses, root, feats), **kw)
    sampled = gen.generate(feats, seed=0, **kw)

    def body_error(joints):
        return float(np.linalg.norm((joints - joints[:, :, :1]) - (truth - truth[:, :, :1]), axis=-1).mean())

    # measured: 11.7 cm re-danced against 14.8 cm for a prior sample (the choreographer's data, with jumps, turns
    # and deep knees, against the model's 14.4 cm validation joint error); the model of the previous data was
    # under 8 cm there and 0.6x its samples
    assert body_error(redanced.joints) < 0.13
    assert body_error(redanced.joints) < 0.9 * body_error(sampled.joints)


def test_integrating_on_a_leash_settles_near_home():
    """integrate_home: a constant velocity settles |v| tau from home; at zero velocity a dancer
    put 1 m off goes back; the plain integral drifts on without end."""
    from troupe.model.global_motion import HOME_TAU_S, integrate, integrate_home

    fps, t = 30, 30 * 60
    v = torch.zeros(1, t, 2)
    v[..., 0] = 0.05  # 5 cm/s: the shipped model's bias on one song
    home = torch.zeros(1, 2)
    leashed = integrate_home(torch.zeros(1, 2), v, home, fps)
    assert leashed[0, -1, 0] == pytest.approx(0.05 * HOME_TAU_S, rel=0.02)
    assert integrate(torch.zeros(1, 2), v, fps)[0, -1, 0] == pytest.approx(0.05 * (t - 1) / fps)
    back = integrate_home(torch.tensor([[1.0, 0.0]]), torch.zeros(1, t, 2), home, fps)
    assert back[0, 3 * fps * int(HOME_TAU_S), 0] < 0.06  # about e^-3 of the way after 3 tau


def test_a_long_constant_tempo_track_does_not_drift(tmp_path):
    """The shipped model over 150 s of one tempo: the group's 1-s smoothed centroid stays within
    1 m of where it started, and nobody runs off (1.5 m/s over a second at most)."""
    from troupe.metrics import motion

    path = tmp_path / "steady.wav"
    music_synth.write_wav(music_synth.synthesize("house", 150.0, seed=2, tempo_bpm=124.0), path)
    dance = DanceGenerator.from_checkpoint().generate(path, dancers=8, seed=0, formation_name="circle")
    assert motion.centroid_drift(dance.root_trans, dance.fps) < 1.0
    stats = motion.clip_stats(dance.joints, motion.root_rotations(dance.smpl_poses), dance.root_trans, dance.fps)
    assert stats["max_1s_speed"] < 1.5
    start = dance.root_trans[:, 0, [0, 2]]
    assert np.linalg.norm(dance.root_trans[..., [0, 2]] - start[:, None], axis=-1).max() < 1.5  # near its place
