"""The sweep engine's figures of merit, written to benchmarks/RESULTS-sweep.md:

1. throughput: scenarios per hour for a slice of sweeps/dpmin_vs_n.toml (one D_p,min search per
   scenario; rollouts per hour too), after a warm-up that compiles the buckets;
2. overhead: a simulate-mode sweep through ``run_sweep`` (table, building from the flock cache,
   chunking, padding, Parquet parts, manifest, consolidation) against the bare compiled program
   called on pre-stacked inputs with the same chunks (target <= 10 %); the plain
   ``herding.herd_batch`` (one vmap over the whole chunk) is timed beside it;
3. memory: peak RSS of a sweep subprocess at N and 10 N scenarios (target: within 20 %).

Compile time and run time are measured apart (warm-up first); the overhead uses the best of
``--repeats`` interleaved runs of each path (wall clock, results fetched to the host), medians
reported beside it. There is no NumPy reference of the
herding algorithm (tests/reference_numpy.py covers eqs. 1-5 only), so speeds are absolute.

    python benchmarks/bench_sweep.py [--quick] [--repeats 3] [--out benchmarks/RESULTS-sweep.md]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def _spec(path, **edits):
    from jaxflock.sweep.spec import tomllib

    from jaxflock.sweep.spec import parse_spec

    with open(os.path.join(ROOT, path), "rb") as fh:
        data = tomllib.load(fh)
    for section, body in edits.items():
        data[section] = dict(data.get(section, {}), **body) if body is not None else {}
    return parse_spec(data, source=path)


def throughput(seeds: int, ns: list[int]):
    from jaxflock.sweep.engine import run_sweep

    warm = _spec("sweeps/dpmin_vs_n.toml", grid={"n": ns}, sweep={"repeats": 1, "seed": 99})
    spec = _spec("sweeps/dpmin_vs_n.toml", grid={"n": ns}, sweep={"repeats": seeds})
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run_sweep(warm, os.path.join(tmp, "warm"), progress=False)
        t_warm = time.perf_counter() - t0
        t0 = time.perf_counter()
        res = run_sweep(spec, os.path.join(tmp, "run"), progress=False)
        wall = time.perf_counter() - t0
        import pandas as pd

        df = pd.read_parquet(res["results"])
    rollouts = int(df["dpmin_evaluations"].sum())
    return dict(slice=f"n in {ns}, {seeds} seeds", scenarios=len(df), rollouts=rollouts,
                wall_s=wall, warmup_s=t_warm, scenarios_per_hour=len(df) / wall * 3600,
                rollouts_per_hour=rollouts / wall * 3600,
                dpmin_median_by_n={int(n): float(g["dpmin_m"].median())
                                   for n, g in df.groupby("n")})


def overhead(n: int, count: int, chunk: int, lanes: int, repeats: int):
    import jax
    import numpy as np

    from jaxflock.sweep.batch import compiled, round_chunk, stack as _stack
    from jaxflock.sweep.engine import KINDS, run_sweep

    from jaxflock.sweep.spec import parse_spec

    spec = parse_spec({
        "sweep": {"kind": "herding", "repeats": count // 4, "buckets": [8, 16, 32, 64],
                  "chunk_size": chunk, "lanes": lanes, "name": "overhead"},
        "base": {"preset": "paper-fig17", "n": n, "shape": "dense"},
        "grid": {"start_distance": [200.0, 250.0, 300.0, 350.0]}}, source="overhead")
    kind = KINDS["herding"]
    from jaxflock.sweep.engine import scenario_table_for

    table = scenario_table_for(spec)
    bucket = int(table["bucket"].iloc[0])
    cfg = kind.make_config(spec.config, bucket)
    rows = table.to_dict("records")
    chunk = round_chunk(chunk, lanes, 1)
    fn = compiled(kind, cfg, lanes)
    root = jax.random.PRNGKey(spec.seed)
    t0 = time.perf_counter()
    inputs = [kind.build(r, cfg) for r in rows]  # relaxes each flock once (cached after)
    t_build_cold = time.perf_counter() - t0
    batches = []
    for s in range(0, len(rows), chunk):
        part = inputs[s:s + chunk] + [inputs[min(s + chunk, len(rows)) - 1]] * max(
            0, s + chunk - len(rows))
        ids = np.asarray([r["scenario_id"] for r in rows[s:s + chunk]]
                         + [rows[-1]["scenario_id"]] * max(0, s + chunk - len(rows)), np.uint32)
        batches.append((ids, _stack(part)))
    t0 = time.perf_counter()
    jax.block_until_ready(fn(root, *batches[0]))
    t_compile = time.perf_counter() - t0

    def bare():
        outs = [fn(root, ids, b) for ids, b in batches]
        return [jax.tree_util.tree_map(np.asarray, o) for o in outs]

    plain = jax.jit(jax.vmap(lambda k, s: kind.run(k, s, cfg)))
    keys0 = jax.vmap(lambda i: jax.random.fold_in(root, i))(batches[0][0])
    jax.block_until_ready(plain(keys0, batches[0][1]))

    def plain_vmap():
        outs = []
        for ids, b in batches:
            keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(ids)
            outs.append(plain(keys, b))
        return [jax.tree_util.tree_map(np.asarray, o) for o in outs]

    def engine(tmp, i):
        run_sweep(spec, os.path.join(tmp, f"r{i}"), progress=False)

    t_bare, t_eng, t_plain = [], [], []
    c_bare, c_eng = [], []  # CPU time of this process (all its threads): robust to other load
    with tempfile.TemporaryDirectory() as tmp:
        engine(tmp, "warm")
        for i in range(repeats):
            c0, t0 = time.process_time(), time.perf_counter()
            bare()
            t_bare.append(time.perf_counter() - t0); c_bare.append(time.process_time() - c0)
            c0, t0 = time.process_time(), time.perf_counter()
            engine(tmp, i)
            t_eng.append(time.perf_counter() - t0); c_eng.append(time.process_time() - c0)
            t0 = time.perf_counter(); plain_vmap(); t_plain.append(time.perf_counter() - t0)
    # min over repeats: on a shared machine the least-disturbed run is the best estimate of
    # each path's own cost (medians are reported too)
    b, e, p = (min(t) for t in (t_bare, t_eng, t_plain))
    med = {k: statistics.median(t) for k, t in
           (("bare", t_bare), ("engine", t_eng), ("plain_vmap", t_plain))}
    return dict(n=n, scenarios=len(rows), chunk=chunk, lanes=lanes, compile_s=t_compile,
                build_cold_s=t_build_cold, bare_s=b, engine_s=e, plain_vmap_s=p,
                median_s=med, overhead_pct=100 * (e / b - 1),
                overhead_median_pct=100 * (med["engine"] / med["bare"] - 1),
                cpu_bare_s=statistics.median(c_bare), cpu_engine_s=statistics.median(c_eng),
                overhead_cpu_pct=100 * (statistics.median(c_eng) / statistics.median(c_bare) - 1), bare_scenarios_per_s=len(rows) / b,
                engine_scenarios_per_s=len(rows) / e, plain_vmap_scenarios_per_s=len(rows) / p)


_RSS_CHILD = r"""
import json, resource, sys, tomllib
sys.path.insert(0, {root!r})
from jaxflock.sweep.spec import parse_spec
from jaxflock.sweep.engine import run_sweep
data = json.loads({data!r})
spec = parse_spec(data, source="rss")
r = run_sweep(spec, {out!r}, progress=False)
print(json.dumps(dict(completed=r["completed"],
                      maxrss_mb=resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024)))
"""


def rss(count: int):
    data = {"sweep": {"kind": "herding", "repeats": count, "buckets": [8], "chunk_size": 8,
                      "lanes": 4, "name": "rss"},
            "base": {"preset": "paper-fig17", "n": 5, "start_distance": 120.0, "relax_t": 20.0},
            "config": {"t_max": 300.0}}
    with tempfile.TemporaryDirectory() as tmp:
        code = _RSS_CHILD.format(root=ROOT, data=json.dumps(data), out=os.path.join(tmp, "o"))
        env = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=1")
        t0 = time.perf_counter()
        p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
        wall = time.perf_counter() - t0
        if p.returncode:
            raise RuntimeError(p.stderr[-2000:])
        out = json.loads(p.stdout.strip().splitlines()[-1])
    return dict(scenarios=count, wall_s=wall, **out)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="smaller slices (a few minutes)")
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(ROOT, "benchmarks", "RESULTS-sweep.md"))
    ap.add_argument("--only", choices=("throughput", "overhead", "memory"), default=None,
                    help="run one part (printed as JSON; RESULTS-sweep.md is not rewritten)")
    args = ap.parse_args()
    import jax

    dev = jax.devices()[0]
    load = os.getloadavg()
    info = dict(device=f"{dev.platform} {getattr(dev, 'device_kind', '')}",
                jax=jax.__version__, cpus=os.cpu_count(),
                loadavg_at_start=[round(x, 2) for x in load],
                date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()))
    print(json.dumps(info), file=sys.stderr)
    seeds, ns = (4, [5, 16]) if args.quick else (8, [5, 16, 32])
    if args.only:
        part = dict(throughput=lambda: throughput(seeds, ns),
                    overhead=lambda: overhead(16, 128 if args.quick else 512, 32, 4, args.repeats),
                    memory=lambda: (rss(40 if args.quick else 64), rss(400 if args.quick else 640)))
        print(json.dumps(dict(info=info, result=part[args.only]())))
        return
    thr = throughput(seeds, ns)
    print(json.dumps(thr), file=sys.stderr)
    ov = overhead(16, 128 if args.quick else 512, 32, 4, args.repeats)
    print(json.dumps(ov), file=sys.stderr)
    small = rss(40 if args.quick else 64)
    big = rss(400 if args.quick else 640)
    mem = dict(small=small, big=big, growth_pct=100 * (big["maxrss_mb"] / small["maxrss_mb"] - 1))
    print(json.dumps(mem), file=sys.stderr)
    result = dict(info=info, throughput=thr, overhead=ov, memory=mem)
    with open(args.out, "w") as fh:
        fh.write(render(result))
    print(json.dumps(result))


def rerender(json_path: str, out: str) -> None:
    """Rewrite RESULTS-sweep.md from a saved JSON result (the script's stdout)."""
    with open(json_path) as fh:
        r = json.loads(fh.read().strip().splitlines()[-1])
    with open(out, "w") as fh:
        fh.write(render(r))


def render(r) -> str:
    i, t, o, m = r["info"], r["throughput"], r["overhead"], r["memory"]
    lines = [
        "# Sweep engine benchmark (benchmarks/bench_sweep.py)", "",
        f"Device: {i['device']}, jax {i['jax']}, {i['cpus']} CPUs, load average at start "
        f"{i['loadavg_at_start']} (a shared machine: absolute speeds are noisy), {i['date']}.",
        "Float32 (x64 off, the CLI default). Compile time excluded (warm-up first).", "",
        "## Throughput: a slice of sweeps/dpmin_vs_n.toml (D_p,min search per scenario)", "",
        "| slice | scenarios | rollouts | wall (s) | scenarios/hour | rollouts/hour |",
        "|---|---|---|---|---|---|",
        f"| {t['slice']} | {t['scenarios']} | {t['rollouts']} | {t['wall_s']:.1f} | "
        f"{t['scenarios_per_hour']:.0f} | {t['rollouts_per_hour']:.0f} |", "",
        f"Warm-up (compiling the buckets, one seed): {t['warmup_s']:.1f} s. Median D_p,min by n: "
        + ", ".join(f"n={k}: {v:.0f} m" for k, v in t["dpmin_median_by_n"].items()) + ".", "",
        "## Engine overhead over the bare compiled rollout", "",
        f"{o['scenarios']} herding scenarios (n = {o['n']}, simulate mode, start 200-350 m), "
        f"chunks of {o['chunk']}, lanes {o['lanes']}; best of the repeats (medians: bare "
        f"{o['median_s']['bare']:.2f} s, engine {o['median_s']['engine']:.2f} s, overhead "
        f"{o['overhead_median_pct']:+.1f} %).", "",
        "| path | time (s) | scenarios/s |", "|---|---|---|",
        f"| bare compiled program on pre-stacked chunks | {o['bare_s']:.2f} | "
        f"{o['bare_scenarios_per_s']:.1f} |",
        f"| engine: run_sweep (table, build, chunks, parts, manifest, consolidation) | "
        f"{o['engine_s']:.2f} | {o['engine_scenarios_per_s']:.1f} |",
        f"| plain jit(vmap(herd)) over each chunk (no lanes) | {o['plain_vmap_s']:.2f} | "
        f"{o['plain_vmap_scenarios_per_s']:.1f} |", "",
        f"**Overhead: {o['overhead_pct']:+.1f} % in wall time** (best runs; target <= 10 %), "
        f"{o['overhead_median_pct']:+.1f} % between the medians; in CPU time of this process "
        f"(all threads) {o['overhead_cpu_pct']:+.1f} % (bare {o['cpu_bare_s']:.2f} s, engine "
        f"{o['cpu_engine_s']:.2f} s). The engine keeps up to 3 chunks dispatched ahead "
        f"(run_sweep's pipeline), so building the next chunks and writing the last part "
        f"overlap the rollouts; the bare path dispatches all its chunks at once. "
        f"Compile "
        f"{o['compile_s']:.1f} s; building the {o['scenarios']} flocks cold (relaxation, "
        f"cached afterwards) {o['build_cold_s']:.1f} s.", "",
        "## Peak RSS as the scenario count grows 10x (results stream to disk)", "",
        "| scenarios | wall (s) | peak RSS (MB) |", "|---|---|---|",
        f"| {m['small']['scenarios']} | {m['small']['wall_s']:.1f} | {m['small']['maxrss_mb']:.0f} |",
        f"| {m['big']['scenarios']} | {m['big']['wall_s']:.1f} | {m['big']['maxrss_mb']:.0f} |", "",
        f"**Growth: {m['growth_pct']:+.1f} %** (target within 20 %). The peak is set by "
        f"compilation and the JAX runtime; results go to disk chunk by chunk, and the 10x run "
        f"takes far less than 10x the wall time because the compile is paid once.", "",
    ]
    return "\n".join(lines)


if __name__ == "__main__":
    main()
