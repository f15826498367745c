"""m-waypoint through the policy interface vs the pre-interface rollout, same process.

The "before" is ``jaxflock/herding/rollout.py`` read from git at ``--ref`` (default 9b32422,
main just before the split into world + policies) and imported as a separate module; it runs on
the same (unchanged) geometry / pursuer / waypoints / safety / integrate modules as the "after"
(``herding.herd_batch``, world + ``mwaypoint``). Both time the bench_herding.py batch (float32,
fixed-length scan, no trajectory), interleaved repeats (the machine is shared).
Target: after / before throughput >= 0.95.

    python benchmarks/bench_policy.py [--n 16] [--batch 1024] [--steps 1000] [--repeats 5]
"""
from __future__ import annotations

import argparse
import importlib.util
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import jax
import jax.numpy as jnp


def _load_ref(ref):
    root = pathlib.Path(__file__).resolve().parents[1]
    src = subprocess.run(["git", "-C", str(root), "show", f"{ref}:jaxflock/herding/rollout.py"],
                         check=True, capture_output=True, text=True).stdout
    path = pathlib.Path(tempfile.mkdtemp()) / "rollout_ref.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location("rollout_ref", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules["rollout_ref"] = mod
    spec.loader.exec_module(mod)
    return mod


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=16)
    ap.add_argument("--batch", type=int, default=1024)
    ap.add_argument("--steps", type=int, default=1000)
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--ref", default="9b32422")
    args = ap.parse_args()

    from herding_batch import herding_batch
    from jaxflock.herding import HerdConfig, herd_batch

    ref = _load_ref(args.ref)
    n, B, S = args.n, args.batch, args.steps
    dev = jax.devices()[0]
    print(f"device: {dev.platform} {getattr(dev, 'device_kind', '')}  jax {jax.__version__}")
    print(f"n={n} B={B} steps={S} float32, ref {args.ref}")
    cfg = HerdConfig(n_max=n, steps=S, dt=0.05, block=40, stride=None, early_exit=False)
    fp, batch, keys = herding_batch(cfg, B)
    ref_batch = jax.jit(jax.vmap(ref.herd, in_axes=(0, 0, None)), static_argnames="cfg")

    def once(fn):
        t0 = time.perf_counter()
        jax.block_until_ready(fn())
        return time.perf_counter() - t0

    f_new = lambda: herd_batch(keys, batch, cfg)[0]
    f_old = lambda: ref_batch(keys, batch, cfg)[0]
    c_old, c_new = once(f_old), once(f_new)
    a, b = f_old(), f_new()
    same = all(bool(jnp.all((a[k] == b[k]) | (jnp.isnan(a[k]) & jnp.isnan(b[k]))))
               for k in a if jnp.issubdtype(a[k].dtype, jnp.floating)) and all(
        bool(jnp.all(a[k] == b[k])) for k in a if not jnp.issubdtype(a[k].dtype, jnp.floating))
    r_old, r_new = [], []
    for i in range(args.repeats):
        if i % 2:
            r_new.append(once(f_new))
            r_old.append(once(f_old))
        else:
            r_old.append(once(f_old))
            r_new.append(once(f_new))
    mo, mn = statistics.median(r_old), statistics.median(r_new)
    print(f"before (ref rollout): compile+first {c_old:7.2f} s  run {mo:7.3f} s  "
          f"{B * S / mo / 1e6:8.3f} M scenario-steps/s  runs {[round(x, 3) for x in r_old]}")
    print(f"after (world+policy): compile+first {c_new:7.2f} s  run {mn:7.3f} s  "
          f"{B * S / mn / 1e6:8.3f} M scenario-steps/s  runs {[round(x, 3) for x in r_new]}")
    print(f"after / before throughput: {mo / mn:.3f}  (target >= 0.95); "
          f"float32 summaries identical: {same}")


if __name__ == "__main__":
    main()
