"""Herding rollout throughput vs the bare flock rollout.

Both run n birds x B scenarios x S steps under vmap in one process, float32:
  * bare:    ``integrate.flock_rollout`` (eq. 4-5, a pursuer at constant velocity), vmapped;
  * herding: ``herding.herd_batch`` (eq. 4-5 + Algs. 1-2 + metrics), fixed-length scan
             (early_exit=False, so it runs all S steps), no trajectory recorded.
Compile time and run time are measured apart (block_until_ready, median of repeats).
Target: herding throughput >= 50 % of bare.

``--response paper,saturated,...`` (or ``all``) also runs the herding rollout under each
evasion-response model (jaxflock/response.py, default parameters; ``delayed`` with its ring
buffer for tau_max = 1 s: 21 slots) interleaved with eq. (5)'s, and prints each model's
throughput over eq. (5)'s (target: >= 0.80).

    python benchmarks/bench_herding.py [--n 16] [--batch 1024] [--steps 1000] [--repeats 3]
        [--legacy] [--response all]

The herding run uses the defaults (MWaypointParams.calibrated, MWaypointConfig: Alg. 1-2 as printed,
docs/interpretations.md); ``--legacy`` also times the earlier greedy / box / latched readings
(n_pool = n_samples) in the same interleaved loop.
"""
from __future__ import annotations

import argparse
import statistics
import time

import jax
import jax.numpy as jnp


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--block", type=int, default=40)
    ap.add_argument("--response", default="",
                    help="comma-separated response models to time against eq. (5), or 'all'")
    ap.add_argument("--legacy", action="store_true",
                    help="also time selection=greedy, sampling=box, node_advance=latched")
    args = ap.parse_args()
    from jaxflock.response import KINDS

    kinds = list(KINDS) if args.response == "all" else [
        k for k in args.response.split(",") if k]
    for k in kinds:
        if k not in KINDS:
            ap.error(f"--response: unknown model {k!r} (known: {', '.join(KINDS)})")
    if kinds and kinds[0] != "paper":
        kinds = ["paper"] + [k for k in kinds if k != "paper"]

    from herding_batch import herding_batch
    from jaxflock.herding import HerdConfig, MWaypointConfig, herd_batch
    from jaxflock.integrate import flock_rollout

    n, B, S = args.n, args.batch, args.steps
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')}  jax {jax.__version__}")
    print(f"n={n} B={B} steps={S} block={args.block} float32")
    cfg = HerdConfig(n_max=n, steps=S, dt=0.05, block=args.block, stride=None, early_exit=False)
    fp, batch, keys = herding_batch(cfg, B)

    x_p = batch.x_p0
    v_p = jnp.zeros_like(x_p).at[:, 1].set(0.5)
    bare = jax.jit(jax.vmap(lambda x, v, xp, vp, mk: flock_rollout(
        x, v, fp, steps=S, dt=0.05, x_p=xp, v_p=vp, mask=mk)))

    def first(fn, *a):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*a))
        return time.perf_counter() - t0

    def once(fn, *a):
        t0 = time.perf_counter()
        jax.block_until_ready(fn(*a))
        return time.perf_counter() - t0

    fb = lambda: bare(batch.x0, batch.v0, x_p, v_p, batch.mask)
    fh = lambda: herd_batch(keys, batch, cfg)[0]
    c_b, c_h = first(fb), first(fh)
    fr = {k: (lambda c=cfg.replace(response=k): herd_batch(keys, batch, c)[0]) for k in kinds}
    c_r = {k: first(f) for k, f in fr.items()}
    fl = None
    if args.legacy:
        zero = jnp.zeros(B, jnp.float32)
        lbatch = batch.replace(policy_params=batch.policy_params.replace(
            selection=zero, sampling=zero, node_advance=zero))
        lcfg = cfg.replace(policy_config=MWaypointConfig(n_pool=None))
        fl = lambda: herd_batch(keys, lbatch, lcfg)[0]
        first(fl)
    # interleaved repeats: a shared machine's load affects both alike
    rb, rh, rl = [], [], []
    rr = {k: [] for k in kinds}
    for _ in range(args.repeats):
        rb.append(once(fb))
        rh.append(once(fh))
        if fl is not None:
            rl.append(once(fl))
        for k, f in fr.items():
            rr[k].append(once(f))
    r_b, r_h = statistics.median(rb), statistics.median(rh)
    thr_b = B * S / r_b
    thr_h = B * S / r_h
    print(f"bare flock rollout : compile+first {c_b:7.2f} s   run {r_b:7.3f} s   "
          f"{thr_b / 1e6:8.3f} M scenario-steps/s")
    print(f"herding rollout    : compile+first {c_h:7.2f} s   run {r_h:7.3f} s   "
          f"{thr_h / 1e6:8.3f} M scenario-steps/s")
    print(f"herding / bare throughput ratio: {thr_h / thr_b:.3f}  (target >= 0.50)")
    if kinds:
        # eq. (5)'s herding program runs twice per repeat (``herding rollout`` and ``paper``,
        # the same compiled program): its time is the median of both, its spread the noise
        base = statistics.median(rr["paper"] + rh)
        print(f"eq. (5) run times (s): {', '.join(f'{a:.3f}' for a in sorted(rr['paper'] + rh))}")
        for k in kinds:
            r_k = statistics.median(rr[k])
            print(f"response {k:<13}: compile+first {c_r[k]:7.2f} s   run {r_k:7.3f} s   "
                  f"{B * S / r_k / 1e6:8.3f} M scenario-steps/s   / eq. (5): {base / r_k:.3f}"
                  f"  (target >= 0.80)")
    if rl:
        r_l = statistics.median(rl)
        print(f"legacy readings    : run {r_l:7.3f} s   ratio to bare {r_b / r_l:.3f} "
              f"(greedy / box / latched, n_pool = n_samples)")
    # Alg. 2 alone, as the rollout calls it once per block (a uniform table per scenario)
    from jaxflock.herding.waypoints import select_waypoints

    wc = MWaypointConfig()
    U = jax.random.uniform(jax.random.PRNGKey(1), (B, wc.pool, 2), dtype=jnp.float32)
    alg2 = jax.jit(jax.vmap(lambda x, mk, p, h, w, u: select_waypoints(
        None, x, mk, jnp.sum(jnp.where(mk[:, None], x, 0.0), 0) / jnp.sum(mk), 1.0, 1.0, p, h,
        w, wc.m, wc.n_samples, False, u=u, n_eval=wc.n_eval, n_pool=wc.pool)))
    fa = lambda: alg2(batch.x0, batch.mask, batch.flock, batch.herd, batch.policy_params, U)
    first(fa)
    ra = statistics.median(once(fa) for _ in range(20))
    print(f"Alg. 2 alone       : {1e3 * ra:.2f} ms per call for B={B} "
          f"(= {ra / (r_b / S):.1f} bare steps; median of 20)")


if __name__ == "__main__":
    main()
