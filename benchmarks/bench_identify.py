"""Benchmark: gradient (multiple-shooting) fits of many flocks at once (vmap) vs one by one.

    .venv/bin/python benchmarks/bench_identify.py [--flocks 256] [--birds 16] [--sequential 4]
        [--duration 8] [--steps 30] [--polish 1] [--out benchmarks/RESULTS-identify.md]

Data: 16 synthetic flocks (``identify.synthetic.flock_tracks``, known gains, scripted pursuer)
with independent 0.05 m position-noise draws, tiled to ``--flocks`` distinct datasets. Every
fit has the same shapes, so one compiled program serves the batch and one the sequential fits.

Measured in the same run, on the same device: compile time of the batched and of the single
fit (``lower().compile()``), run time of the batched fit (median of ``--repeats``) and of
``--sequential`` single fits (median per fit, extrapolated linearly to ``--flocks``), the speed-up
(sequential / batched), and, as a reference, the NumPy least-squares fit per flock.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

import jax

jax.config.update("jax_enable_x64", True)

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

from jaxflock.identify import gradient as G  # noqa: E402
from jaxflock.identify import synthetic  # noqa: E402
from jaxflock.identify.lstsq import fit_lstsq_arrays  # noqa: E402
from jaxflock.identify.tracks import Smoothing  # noqa: E402
from jaxflock.params import PAPER_TABLE_I  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--flocks", type=int, default=256)
    ap.add_argument("--birds", type=int, default=16)
    ap.add_argument("--sequential", type=int, default=4, help="single fits actually timed")
    ap.add_argument("--duration", type=float, default=8.0, help="track length, s (10 Hz)")
    ap.add_argument("--segment", type=int, default=10)
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--polish", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=1)
    ap.add_argument("--out", default=None, help="write a Markdown table here")
    a = ap.parse_args()

    dev = jax.devices()[0]
    device = f"{dev.platform}:{getattr(dev, 'device_kind', '?')} ({platform.processor() or platform.machine()})"
    base = [synthetic.flock_tracks(seed=s, n=a.birds, duration=a.duration) for s in range(16)]
    sm = Smoothing(11, 3)
    datas, phis = [], []
    for b in range(a.flocks):
        f = base[b % 16]
        x = synthetic.add_noise(f.x, 0.05, seed=1000 + b)
        xp = synthetic.add_noise(f.x_p, 0.05, seed=5000 + b)
        datas.append(G.make_shooting_data(x, 0.1, x_p=xp, segment=a.segment, smoothing=sm))
        v_cg = np.diff(x.mean(1), axis=0).mean(0) / 0.1
        phis.append(G.from_params(PAPER_TABLE_I["k_s"], PAPER_TABLE_I["k_a"],
                                  PAPER_TABLE_I["k_g"], PAPER_TABLE_I["k_p"], v_cg))
    cfg = G.GradientConfig(dt=0.1, steps=a.steps, substeps=4, integrator="euler",
                           polish=a.polish)
    batch = G.stack(datas)
    phi_b = jnp.asarray(np.stack(phis))

    t0 = time.perf_counter()
    fb = G.fit_batch.lower(phi_b, batch, cfg).compile()
    compile_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    fs = G.fit_jit.lower(jnp.asarray(phis[0]), datas[0], cfg).compile()
    compile_single = time.perf_counter() - t0

    runs = []
    for _ in range(a.repeats):
        t0 = time.perf_counter()
        res = jax.block_until_ready(fb(phi_b, batch))
        runs.append(time.perf_counter() - t0)
    t_batch = statistics.median(runs)

    seq = []
    for b in range(a.sequential):
        t0 = time.perf_counter()
        one = jax.block_until_ready(fs(jnp.asarray(phis[b]), datas[b]))
        seq.append(time.perf_counter() - t0)
        np.testing.assert_allclose(np.asarray(one.phi), np.asarray(res.phi[b]), rtol=1e-6,
                                   atol=1e-9)
    t_seq_one = statistics.median(seq)
    t_seq = t_seq_one * a.flocks

    t0 = time.perf_counter()
    for b in range(min(16, a.flocks)):
        f = base[b]
        fit_lstsq_arrays(synthetic.add_noise(f.x, 0.05, seed=1000 + b), 0.1,
                         x_p=synthetic.add_noise(f.x_p, 0.05, seed=5000 + b), smoothing=sm)
    t_lstsq = (time.perf_counter() - t0) / min(16, a.flocks)

    true = np.array([synthetic.TRUE_PARAMS[k] for k in ("k_s", "k_a", "k_g", "k_p")])
    est = np.exp(np.asarray(res.phi)[:, :4])
    rel = np.abs(est - true) / true
    lines = [
        "# Identification benchmark (`benchmarks/bench_identify.py`)",
        "",
        f"Device: {device}; jax {jax.__version__}; float64.",
        f"Fits: {a.flocks} flocks x {a.birds} birds, tracks of {a.duration:g} s at 10 Hz "
        f"(0.05 m noise), {datas[0].x0.shape[0]} segments of {a.segment} samples, "
        f"{a.steps} Adam steps + {a.polish} LM, Euler x4 substeps, free segment-start states.",
        "",
        "| quantity | value |",
        "|---|---|",
        f"| compile, batched fit (vmap over {a.flocks}) | {compile_batch:.1f} s |",
        f"| compile, single fit | {compile_single:.1f} s |",
        f"| run, batched: all {a.flocks} flocks | {t_batch:.2f} s ({t_batch / a.flocks * 1e3:.1f} ms / flock) |",
        f"| run, sequential: one flock (median of {a.sequential}) | {t_seq_one:.3f} s |",
        f"| run, sequential: {a.flocks} flocks (extrapolated x{a.flocks}/{a.sequential} timed) | {t_seq:.1f} s |",
        f"| **speed-up, sequential / batched** | **{t_seq / t_batch:.2f}x** |",
        f"| reference: NumPy least squares, one flock | {t_lstsq * 1e3:.1f} ms |",
        f"| batched vs single results | identical to rtol 1e-6 ({a.sequential} checked) |",
        f"| median / max relative error of (k_s, k_a, k_g, k_p) over the batch | {np.median(rel):.3f} / {rel.max():.3f} |",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if a.out:
        with open(a.out, "w") as fh:
            fh.write(text)


if __name__ == "__main__":
    main()
