"""Benchmark: where the model's time goes, kernel class by kernel class, against the matmul peak.

One decoder batch of the generation loop (``--dancers`` dancers x one window: the decoder, then
the global motion predictor, exactly as ``troupe generate`` runs them) is recorded once: every
``nn.Linear`` call (rows, inputs, outputs) and every scaled-dot-product attention call (batch,
queries, keys, head size). Each recorded call is then timed on its own with fresh contiguous inputs
of the same shapes and precision, and the whole batch is timed as generation runs it. So the JSON says:

- the FLOPs and the GFLOP/s of the linear layers and of attention at the model's own shapes;
- inside the model (the shares of one profiled batch's operator time, scaled to the unprofiled
  batch time): the linear layers, attention and the rest (norms, activations, residual adds,
  casts, reshapes), with the GFLOP/s of the first two; and the same two kernels run alone;
- the bound: the batch's time if every linear layer ran at the matmul peak measured in the same
  process while attention and the rest kept their in-model times, and what fraction of the peak
  the model would reach then: the ceiling for this architecture with these kernels; and the same
  with the rest taken as free (every norm, activation and cast fused away): what attention
  alone leaves.

Each quantity is measured ``--repeats`` times, interleaved with the peak (best single product and
sustained over 2 s, ``troupe.generate.bench``), because a shared host's speed drifts by up to 2x within minutes.
Usage:

    python benchmarks/kernels.py [--preset paper] [--precision bf16] [--dancers 32] [--repeats 3]
        --out benchmarks/results/kernels.json
"""

from __future__ import annotations

import argparse
import contextlib
import statistics
import time
from collections import Counter

import numpy as np
import torch
import torch.nn.functional as F
from torch import nn

from troupe import __version__
from troupe.config import preset
from troupe.generate import bench
from troupe.generate.generator import DanceGenerator
from troupe.model.pdvae import PDVAE
from troupe.model.phase import phase_features


def _best_time(fn, reps: int = 5) -> float:
    fn()
    best = float("inf")
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


class Recorder:
    """Records the shapes of Linear and attention calls while active (a context manager)."""

    def __init__(self, model: nn.Module):
        self.model = model
        self.linear: list[tuple[int, int, int]] = []  # (rows, in, out)
        self.attention: list[tuple[tuple, tuple]] = []  # (query shape, key shape)

    @contextlib.contextmanager
    def active(self):
        hooks = [m.register_forward_hook(self._on_linear) for m in self.model.modules() if isinstance(m, nn.Linear)]
        original = F.scaled_dot_product_attention

        def recording(q, k, v, *args, **kwargs):
            self.attention.append((tuple(q.shape), tuple(k.shape)))
            return original(q, k, v, *args, **kwargs)

        F.scaled_dot_product_attention = recording
        try:
            yield self
        finally:
            F.scaled_dot_product_attention = original
            for h in hooks:
                h.remove()

    def _on_linear(self, module: nn.Linear, inputs, output) -> None:
        x = inputs[0]
        self.linear.append((x.numel() // module.in_features, module.in_features, module.out_features))


def linear_flops(calls) -> float:
    return sum(2.0 * r * i * o for r, i, o in calls)


def attention_flops(calls) -> float:
    """QK^T and PV of each call: 4 x (query rows over all batch dims) x keys x head size."""
    return float(sum(4.0 * np.prod(q[:-1]) * k[-2] * q[-1] for q, k in calls))


def time_linear(calls, dtype: torch.dtype) -> float:
    """Seconds for every recorded linear call run on its own (fresh contiguous inputs, ``dtype``)."""
    total = 0.0
    for (r, i, o), count in Counter(calls).items():
        x, w, b = torch.randn(r, i, dtype=dtype), torch.randn(o, i, dtype=dtype), torch.randn(o, dtype=dtype)
        total += count * _best_time(lambda: F.linear(x, w, b))
    return total


def time_attention(calls, dtype: torch.dtype) -> float:
    """Seconds for every recorded attention call run on its own (same shapes, keys/values broadcast
    over the queries' batch dims where the model broadcasts them, ``dtype``)."""
    total = 0.0
    for (q, k), count in Counter(calls).items():
        qq, kk, vv = torch.randn(q, dtype=dtype), torch.randn(k, dtype=dtype), torch.randn(k, dtype=dtype)
        total += count * _best_time(lambda: F.scaled_dot_product_attention(qq, kk, vv))
    return total


#: aten ops whose time counts as matrix products and as attention in :func:`in_model_shares`
LINEAR_OPS = ("aten::addmm", "aten::mm", "aten::bmm", "aten::matmul", "aten::linear")
ATTENTION_PREFIX = "aten::_scaled_dot_product"


def in_model_shares(run) -> dict[str, float]:
    """Shares of one profiled ``run()``'s operator self time: {"linear", "attention", "rest"}."""
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU]) as prof:
        run()
    total = lin = att = 0.0
    for ev in prof.key_averages():
        if not ev.key.startswith("aten::"):
            continue
        total += ev.self_cpu_time_total
        if ev.key in LINEAR_OPS:
            lin += ev.self_cpu_time_total
        elif ev.key.startswith(ATTENTION_PREFIX):
            att += ev.self_cpu_time_total
    return {"linear": lin / total, "attention": att / total, "rest": 1.0 - (lin + att) / total}


def decoder_batch(model: PDVAE, dancers: int, bf16: bool):
    """A closure running one decoder batch as ``troupe generate`` does: decoder, then global motion."""
    cfg = model.cfg
    w = cfg.window
    g = torch.Generator().manual_seed(0)
    music = torch.randn(1, w, cfg.music_dim, generator=g)
    prior, kv = model.prior_for(music)
    z = prior.per_dancer(dancers).sample(g)
    nb = torch.randn(1, dancers, cfg.neighbours, w, 2, generator=g)
    ok = torch.ones(1, dancers, cfg.neighbours, dtype=torch.bool)
    t_idx = torch.arange(w)
    precision = DanceGenerator._precision

    @torch.no_grad()
    def run():
        with precision(bf16):
            local = model.decoder(model.curve(z, w), kv).float()
        with precision(bf16):
            v, h = model.global_motion(local, phase_features(z, t_idx), nb, ok)
        return v.float(), h.float()

    return run


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="paper")
    parser.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    parser.add_argument("--dancers", type=int, default=32, help="dancers per decoder batch (troupe's default: 32)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--out", default="benchmarks/results/kernels.json")
    args = parser.parse_args()

    torch.manual_seed(0)
    model = PDVAE(preset(args.preset).model).eval()
    bf16 = args.precision == "bf16"
    dtype = torch.bfloat16 if bf16 else torch.float32
    run = decoder_batch(model, args.dancers, bf16)
    rec = Recorder(model)
    with rec.active():
        run()
    lin_f, att_f = linear_flops(rec.linear), attention_flops(rec.attention)
    rows = []
    for i in range(args.repeats):
        peak = bench.matmul_peak_gflops(dtype=dtype)
        sustained = bench.matmul_sustained_gflops(dtype=dtype)
        batch_s = _best_time(run, reps=3)
        share = in_model_shares(run)
        lin_in, att_in, rest_in = (share[k] * batch_s for k in ("linear", "attention", "rest"))
        lin_s, att_s = time_linear(rec.linear, dtype), time_attention(rec.attention, dtype)
        bound_s = lin_f / (peak * 1e9) + att_in + rest_in
        gf = lambda flops, sec: round(flops / sec / 1e9, 1)  # noqa: E731
        row = {"repeat": i, "matmul_peak_gflops": round(peak, 1), "matmul_sustained_gflops": round(sustained, 1),
               "batch_s": round(batch_s, 4), "model_gflops": gf(lin_f + att_f, batch_s),
               "fraction_of_peak": round((lin_f + att_f) / batch_s / 1e9 / peak, 3),
               "in_model": {"linear_s": round(lin_in, 4), "linear_gflops": gf(lin_f, lin_in),
                            "attention_s": round(att_in, 4), "attention_gflops": gf(att_f, att_in),
                            "rest_s": round(rest_in, 4)},
               "alone": {"linear_s": round(lin_s, 4), "linear_gflops": gf(lin_f, lin_s),
                         "attention_s": round(att_s, 4), "attention_gflops": gf(att_f, att_s)},
               "bound_s": round(bound_s, 4),
               "bound_fraction_of_peak": round((lin_f + att_f) / bound_s / 1e9 / peak, 3),
               "bound_without_rest_fraction_of_peak": round((lin_f + att_f) / (bound_s - rest_in) / 1e9 / peak, 3)}
        rows.append(row)
        print({"peak": row["matmul_peak_gflops"], "model": row["model_gflops"], "fraction": row["fraction_of_peak"],
               "in_model": row["in_model"], "alone": row["alone"], "bound": row["bound_fraction_of_peak"],
               "bound_without_rest": row["bound_without_rest_fraction_of_peak"]}, flush=True)
    summary = {k: statistics.median(r[k] for r in rows)
               for k in ("fraction_of_peak", "bound_fraction_of_peak", "bound_without_rest_fraction_of_peak")}
    for where in ("in_model", "alone"):
        for k in ("linear_gflops", "attention_gflops"):
            summary[f"{where}_{k}"] = statistics.median(r[where][k] for r in rows)
    bench.write_json(args.out, {
        "benchmark": "kernels", "troupe_version": __version__, "machine": bench.machine_info(),
        "preset": args.preset, "precision": args.precision, "dancers": args.dancers, "window": model.cfg.window,
        "linear_calls": len(rec.linear), "attention_calls": len(rec.attention),
        "linear_gflop": round(lin_f / 1e9, 2), "attention_gflop": round(att_f / 1e9, 2),
        "median": summary, "repeats": rows})


if __name__ == "__main__":
    main()
