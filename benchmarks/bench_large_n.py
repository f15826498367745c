"""Large flocks: cost per step and memory against the flock size n.

For each n (default 2, 4, ..., 1024) one process compiles and times, float32, vmapped over B
scenarios, with a batch chosen so that one call does comparable pair work
(B = clip(2^18 / n^2, 1, 256), at least 1: 256 small flocks, a single flock of 1024):
  * bare:    ``integrate.flock_rollout`` (eq. 4-5, pursuer at constant velocity), S steps;
  * herding: ``herding.herd_batch`` (eq. 4-5 + Algs. 1-2 + metrics, what a D_p,min search runs),
             fixed-length (early_exit=False), S steps, graph as --graph.
Reported per n: microseconds per scenario-step (median of --repeats after a warm-up call) and the
compiled program's memory from XLA (``memory_analysis``: arguments + outputs + temporaries) per
scenario, plus the process's peak RSS. A least-squares line through log(cost) vs log(n) for
n >= --fit-from gives the exponent (2 = all-pairs work dominating).

    python benchmarks/bench_large_n.py [--ns 2,4,...,1024] [--steps 80] [--graph undirected]
                                       [--md benchmarks/out/large_n.md] [--json F]
"""
from __future__ import annotations

import argparse
import json
import math
import resource
import statistics
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np

DEFAULT_NS = "2,4,8,16,32,64,128,256,512,1024"


def batch_for(n: int, pair_budget: int = 2 ** 18, cap: int = 256) -> int:
    return int(max(1, min(cap, pair_budget // (n * n))))


def _median_time(fn, repeats: int) -> float:
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def _program_bytes(jitted, *args) -> float:
    try:
        m = jitted.lower(*args).compile().memory_analysis()
        return float(m.argument_size_in_bytes + m.output_size_in_bytes + m.temp_size_in_bytes)
    except Exception:  # pragma: no cover - memory_analysis is backend-dependent
        return float("nan")


def measure(n: int, B: int, S: int, repeats: int, graph: str, block: int = 40) -> dict:
    from herding_batch import herding_batch
    from jaxflock.herding import HerdConfig, herd_batch
    from jaxflock.integrate import flock_rollout

    cfg = HerdConfig(n_max=n, steps=S, dt=0.05, block=block, stride=None, early_exit=False,
                     graph=graph)
    fp, batch, keys = herding_batch(cfg, B)
    x_p = batch.x_p0
    v_p = jnp.zeros_like(x_p).at[:, 1].set(0.5)
    bare = jax.jit(jax.vmap(lambda x, v, xp, vp, mk: flock_rollout(
        x, v, fp, steps=S, dt=0.05, x_p=xp, v_p=vp, mask=mk)))
    herd = jax.jit(lambda k, b: herd_batch(k, b, cfg)[0])
    row = dict(n=n, B=B, steps=S, graph=graph)
    for name, jitted, args in (("bare", bare, (batch.x0, batch.v0, x_p, v_p, batch.mask)),
                               ("herding", herd, (keys, batch))):
        t0 = time.perf_counter()
        jax.block_until_ready(jitted(*args))
        row[f"{name}_compile_s"] = time.perf_counter() - t0
        t = _median_time(lambda: jitted(*args), repeats)
        row[f"{name}_us_per_step"] = 1e6 * t / (B * S)
        row[f"{name}_bytes_per_scenario"] = _program_bytes(jitted, *args) / B
    row["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    return row


def fit_exponent(rows: list[dict], key: str, n_from: int) -> tuple[float, float]:
    """Slope and prefactor of log(cost) = p log(n) + log(c) over rows with n >= n_from."""
    pts = [(math.log(r["n"]), math.log(r[key])) for r in rows if r["n"] >= n_from]
    if len(pts) < 2:
        return float("nan"), float("nan")
    x, y = np.array(pts).T
    p, c = np.polyfit(x, y, 1)
    return float(p), float(math.exp(c))


def markdown(rows: list[dict], fits: dict, header: str) -> str:
    out = [header, "",
           "| n | B | bare µs/scenario-step | herding µs/scenario-step | herding / bare | "
           "bare KiB/scenario | herding KiB/scenario | peak RSS MB | compile s (bare, herding) |",
           "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        out.append(f"| {r['n']} | {r['B']} | {r['bare_us_per_step']:.3g} | "
                   f"{r['herding_us_per_step']:.3g} | "
                   f"{r['herding_us_per_step'] / r['bare_us_per_step']:.2f} | "
                   f"{r['bare_bytes_per_scenario'] / 1024:.4g} | "
                   f"{r['herding_bytes_per_scenario'] / 1024:.4g} | {r['peak_rss_mb']:.0f} | "
                   f"{r['bare_compile_s']:.1f}, {r['herding_compile_s']:.1f} |")
    out.append("")
    for k, (p, c, n0) in fits.items():
        unit = "µs" if k.endswith("per_step") else "bytes"
        out.append(f"* {k} ∝ n^{p:.2f} for n >= {n0} (≈ {c:.3g} {unit} · n^{p:.2f})")
    return "\n".join(out) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ns", default=DEFAULT_NS, help=f"flock sizes (default {DEFAULT_NS})")
    ap.add_argument("--steps", type=int, default=80, help="steps per call (2 planning blocks)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--graph", default="undirected", help="interaction graph (e.g. sknn:3)")
    ap.add_argument("--pair-budget", type=int, default=2 ** 18, help="B = budget / n^2")
    ap.add_argument("--fit-from", type=int, default=64,
                    help="fit n >= this (default 64: from 33 birds on, eq. 4-5 run the partner "
                         "loop as a fori_loop, dynamics.UNROLL_MAX; one implementation)")
    ap.add_argument("--md", default=None, help="also write the table as Markdown here")
    ap.add_argument("--json", default=None, help="also write the rows as JSON here")
    args = ap.parse_args(argv)
    try:
        ns = [int(v) for v in args.ns.split(",")]
        if any(v < 2 for v in ns) or args.steps < 1 or args.repeats < 1:
            raise ValueError
    except ValueError:
        print(f"bench_large_n: --ns must be integers >= 2, --steps/--repeats >= 1", file=sys.stderr)
        return 2
    dev = jax.devices()[0]
    header = (f"device: {dev.platform} {getattr(dev, 'device_kind', '')}, jax {jax.__version__}, "
              f"float32, {args.steps} steps per call, graph {args.graph}")
    print(header, flush=True)
    rows = []
    for n in ns:
        r = measure(n, batch_for(n, args.pair_budget), args.steps, args.repeats, args.graph)
        rows.append(r)
        print(f"n={n:5d} B={r['B']:4d}  bare {r['bare_us_per_step']:10.3f} µs/step  herding "
              f"{r['herding_us_per_step']:10.3f} µs/step  herding program "
              f"{r['herding_bytes_per_scenario'] / 1024:9.1f} KiB/scenario  "
              f"rss {r['peak_rss_mb']:.0f} MB", flush=True)
    fits = {}
    for key in ("bare_us_per_step", "herding_us_per_step", "bare_bytes_per_scenario",
                "herding_bytes_per_scenario"):
        p, c = fit_exponent(rows, key, args.fit_from)
        fits[key] = (p, c, args.fit_from)
        print(f"fit {key}: exponent {p:.3f} for n >= {args.fit_from}")
    md = markdown(rows, fits, header)
    if args.md:
        import os

        os.makedirs(os.path.dirname(os.path.abspath(args.md)), exist_ok=True)
        with open(args.md, "w") as f:
            f.write(md)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(header=header, rows=rows,
                           fits={k: dict(exponent=v[0], prefactor=v[1], n_from=v[2])
                                 for k, v in fits.items()}), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
