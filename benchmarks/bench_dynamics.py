"""Benchmark of eq. (4)-(5): jit(vmap(acceleration)), one integrator step, and the 20-step
rollout, against the batched NumPy implementation (benchmarks/numpy_batched.py) in the same run.

Usage: python benchmarks/bench_dynamics.py [--quick] [--md benchmarks/RESULTS-dynamics.md]

Prints, for n in {5, 16, 64, 256} and B in {1, 256, 4096}: flock-evaluations/s and
pair-evaluations/s (n^2 per flock) of JAX and NumPy, their ratio, the compile time; then the
target case (vmap(flock_rollout), n = 16, B = 4096, 20 steps) with the layouts we tried, and
`acceleration` called step by step in a user's own lax.scan, and each rollout's pair rate against
the CPU's fused multiply-add throughput measured in the same run (``fma_peak``). Peak RSS and
device kind at the end.
Times: median of repeats after a warm-up, block_until_ready. NumPy runs on float32 arrays; for
large B*n^2 it runs on a slice of the batch (at most NP_PAIRS pairs at once, no Python loop over
scenarios or birds inside a slice) and its rate is per flock.
"""
from __future__ import annotations

import argparse
import os
import platform
import resource
import sys
import time

import numpy as np
import jax
import jax.numpy as jnp

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import numpy_batched as nb  # noqa: E402

from jaxflock import FlockParams  # noqa: E402
from jaxflock import dynamics  # noqa: E402
from jaxflock.dynamics import acceleration, acceleration_T  # noqa: E402
from jaxflock.integrate import as_dtype, flock_rollout, step_T  # noqa: E402

NP_PAIRS = 1 << 22
P = as_dtype(FlockParams.paper(), jnp.float32)
KW = dict(k_s=0.02, k_a=0.4, k_g=0.2, k_p=10.0, R_safe=5.0, R_com=15.0, R_fear=10.0,
          v_d=np.array([1.0, 0.0, 0.0], np.float32))
DT = 0.05


def states(B, n, seed=0):
    rng = np.random.default_rng(seed)
    side = 2.2 * n ** (1 / 3) + 3.0  # a few birds inside R_com of each other, like a flock
    x = rng.uniform(-side, side, (B, n, 3)).astype(np.float32)
    v = (rng.normal(size=(B, n, 3)) * 0.3 + [1.0, 0.0, 0.0]).astype(np.float32)
    x_p = (x[:, 0] - np.float32([8.0, 0.0, 0.0])).astype(np.float32)
    v_p = np.tile(np.float32([1.5, 0.0, 0.0]), (B, 1))
    return x, v, x_p, v_p


def timed(f, *args, repeats=5, budget=20.0):
    t0 = time.perf_counter()
    jax.block_until_ready(f(*args))
    compile_s = time.perf_counter() - t0
    ts = []
    t_end = time.perf_counter() + budget
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(f(*args))
        ts.append(time.perf_counter() - t0)
        if time.perf_counter() > t_end:
            break
    return float(np.median(ts)), compile_s


def np_timed(f, repeats=3, budget=20.0):
    ts = []
    t_end = time.perf_counter() + budget
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
        if time.perf_counter() > t_end:
            break
    return float(np.median(ts))


def np_slice(B, n):
    return max(1, min(B, NP_PAIRS // (n * n)))


def bench_grid(ns, Bs, rows):
    acc_b = jax.jit(jax.vmap(lambda x, v, xp, vp: acceleration(x, v, xp, vp, P)))

    def _step(x, v, xp, vp):
        xT, vT, xp = step_T(x.T, v.T, xp, vp, P, DT)
        return xT.T, vT.T, xp

    step_b = jax.jit(jax.vmap(_step))
    for n in ns:
        for B in Bs:
            x, v, xp, vp = states(B, n)
            Bn = np_slice(B, n)
            for what, jf, npf in (
                ("acceleration", acc_b, lambda: nb.acceleration(x[:Bn], v[:Bn], xp[:Bn], vp[:Bn], **KW)),
                ("euler step", step_b, lambda: nb.euler_step(x[:Bn], v[:Bn], xp[:Bn], vp[:Bn], DT, **KW)),
            ):
                tj, c = timed(jf, x, v, xp, vp)
                tn = np_timed(npf) * (B / Bn)
                rows.append((what, n, B, B / tj, B * n * n / tj, B / tn, tn / tj, c))
                print(f"{what:>12} n={n:4d} B={B:5d}  jax {B / tj:12.4g} flocks/s "
                      f"{B * n * n / tj:10.3g} pairs/s | numpy {B / tn:10.4g} flocks/s | "
                      f"ratio {tn / tj:7.1f}x | compile {c:5.2f} s", flush=True)


def _old_matrix_T(xT, vT, x_p, v_p, p):
    """Variant: (3, n, n) adjacency formulation (what dynamics.py did first)."""
    acc = dynamics._graph_pair_sum_T(xT, vT, p, None, "undirected")
    acc = acc + p.k_g * (p.v_d[:, None] - vT)
    return acc + p.k_p * dynamics.evasion_T(xT, vT, x_p, v_p, p)


def _nx3(x, v, x_p, v_p, p):
    """Variant: (n, 3) layout with (n, n, 3) temporaries."""
    r = x[None, :, :] - x[:, None, :]
    d2 = jnp.sum(r * r, -1)
    n = x.shape[0]
    valid = (d2 <= p.R_com**2) & ~jnp.eye(n, dtype=bool)
    d = jnp.sqrt(jnp.where(valid, d2, 1.0))
    w = jnp.where(valid, p.k_s * (1 - p.R_safe**3 / d**3), 0.0)
    a = valid.astype(x.dtype)
    acc = jnp.sum(w[..., None] * r, 1) + p.k_a * (a @ v - a.sum(1)[:, None] * v)
    rp = x - x_p[None, :]
    dp2 = jnp.sum(rp * rp, -1)
    on = (dp2 < p.R_fear**2) & (jnp.sum(rp * (v - v_p[None, :]), -1) < 0)
    dp = jnp.sqrt(jnp.where(on, dp2, 1.0))
    H = jnp.where(on[:, None], rp / dp[:, None] ** 3, 0.0)
    return acc + p.k_g * (p.v_d[None, :] - v) + p.k_p * H


def _scan_rollout(step, steps):
    def run(x, v, x_p, v_p):
        def body(c, _):
            return step(*c, v_p), None
        return jax.lax.scan(body, (x, v, x_p), None, length=steps)[0][:2]
    return run


def fma_peak(size=1 << 14, chain=16, iters=400):
    """Fused multiply-add throughput of this CPU in this run (FMA/s, float32): JAX, one jit
    of ``iters`` loop iterations each applying ``a = a * b + c`` ``chain`` times to ``size``
    elements (64 kB, in cache; one fused kernel per iteration), and NumPy, the same update as
    two in-place ufunc calls. The reference the pair rate is read against."""
    a0 = np.linspace(0.5, 1.5, size, dtype=np.float32)
    b = np.full(size, 0.999, np.float32)
    c = np.full(size, 1e-3, np.float32)

    @jax.jit
    def kernel(a, b, c):
        def body(_, a):
            for _ in range(chain):
                a = a * b + c
            return a
        return jax.lax.fori_loop(0, iters, body, a)

    tj, _ = timed(kernel, a0, b, c, repeats=7)
    a = a0.copy()

    def np_kernel():
        for _ in range(iters // 4):
            np.multiply(a, b, out=a)
            np.add(a, c, out=a)

    tn = np_timed(np_kernel, repeats=5)
    return size * chain * iters / tj, size * (iters // 4) / tn


def bench_target(rows, B=4096, n=16, steps=20):
    x, v, xp, vp = states(B, n, seed=1)
    tn = np_timed(lambda: nb.rollout(x, v, xp, vp, steps, DT, **KW), repeats=3)
    variants = {}
    variants["flock_rollout (partner loop, birds-last)"] = jax.jit(jax.vmap(
        lambda x, v, xp, vp: flock_rollout(x, v, P, steps=steps, dt=DT, x_p=xp, v_p=vp)))

    def user_step(x, v, xp, vp):  # a user's own scan over the public (n, 3) acceleration
        v = v + DT * acceleration(x, v, xp, vp, P)
        return x + DT * v, v, xp + DT * vp

    variants["public acceleration in a user's lax.scan"] = jax.jit(jax.vmap(_scan_rollout(user_step, steps)))

    def old_step(x, v, xp, vp):
        xT, vT = x.T, v.T
        vT = vT + DT * _old_matrix_T(xT, vT, xp, vp, P)
        return (xT + DT * vT).T, vT.T, xp + DT * vp

    variants["(3, n, n) adjacency, birds-last"] = jax.jit(jax.vmap(_scan_rollout(old_step, steps)))

    def nx3_step(x, v, xp, vp):
        v = v + DT * _nx3(x, v, xp, vp, P)
        return x + DT * v, v, xp + DT * vp

    variants["(n, 3) layout, (n, n, 3) temporaries"] = jax.jit(jax.vmap(_scan_rollout(nx3_step, steps)))
    print(f"\ntarget: vmap(rollout) n={n} B={B} {steps} steps; NumPy batched {tn:.3f} s", flush=True)
    ref_x = None
    for name, f in variants.items():
        tj, c = timed(f, x, v, xp, vp)
        out = np.asarray(f(x, v, xp, vp)[0])
        ref_x = out if ref_x is None else ref_x
        agree = float(np.max(np.abs(out - ref_x)))
        rows.append(("rollout: " + name, n, B, B / tj, B * n * n * steps / tj, B / tn, tn / tj, c))
        print(f"  {name:<45} {tj:8.4f} s  ratio {tn / tj:6.1f}x  compile {c:5.2f} s  "
              f"(max |dx| vs first {agree:.1e} m)", flush=True)
    return tn


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="n in {5, 16}, B in {1, 256} and the target")
    ap.add_argument("--md", default=None, help="also write the table as Markdown to this file")
    args = ap.parse_args(argv)
    dev = jax.devices()[0]
    print(f"device: {dev.device_kind} ({dev.platform}), {os.cpu_count()} CPUs, jax {jax.__version__}, "
          f"numpy {np.__version__}, python {platform.python_version()}", flush=True)
    rows: list = []
    ns, Bs = ((5, 16), (1, 256)) if args.quick else ((5, 16, 64, 256), (1, 256, 4096))
    bench_grid(ns, Bs, rows)
    fma_jax, fma_np = fma_peak()
    print(f"\nFMA throughput (float32, in cache): JAX {fma_jax:.3g}/s, NumPy {fma_np:.3g}/s "
          f"(ratio {fma_jax / fma_np:.1f}x)", flush=True)
    bench_target(rows)
    for r in rows:
        if r[0].startswith("rollout: "):
            print(f"  {r[0][9:]:<45} {r[4]:.3g} pair-evals/s = {r[4] / fma_jax:.3f} of the JAX "
                  f"FMA rate ({fma_jax / r[4]:.1f} FMA-times per pair); NumPy "
                  f"{r[4] / r[6]:.3g} = {r[4] / r[6] / fma_np:.3f} of its FMA rate", flush=True)
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(f"\npeak RSS {rss:.0f} MiB", flush=True)
    if args.md:
        os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
        with open(args.md, "w") as fh:
            fh.write(f"device: {dev.device_kind} ({dev.platform}), {os.cpu_count()} CPUs, "
                     f"jax {jax.__version__}, numpy {np.__version__}; peak RSS {rss:.0f} MiB\n\n")
            fh.write("| what | n | B | JAX flocks/s | JAX pair-evals/s | NumPy flocks/s | ratio | compile s |\n")
            fh.write("|---|---|---|---|---|---|---|---|\n")
            for r in rows:
                fh.write(f"| {r[0]} | {r[1]} | {r[2]} | {r[3]:.4g} | {r[4]:.3g} | {r[5]:.4g} | "
                         f"{r[6]:.1f}x | {r[7]:.2f} |\n")
            fh.write(f"\nFMA throughput in the same run (float32, in cache): JAX "
                     f"{fma_jax:.3g}/s, NumPy {fma_np:.3g}/s.\n")


if __name__ == "__main__":
    main()
