"""Time to first answer: how long the command line takes before it answers.

Measures, each in fresh interpreters (the way a user meets them):

- ``jaxflock --help``, ``jaxflock simulate --no-such-option`` (an argument error) and, as the
  reference for the machine's speed, ``python -c "import jax"``;
- ``jaxflock simulate --preset paper-fig17 --json``: **cold** (an empty cache folder) and **warm**
  (the second run into the same folder), with the number of XLA compilations, the seconds inside
  XLA's backend compiler, in tracing and in lowering, and the persistent-cache hits;

- with ``--kernel``: the dynamics kernel's target figure (``bench_dynamics.py --quick``:
  ``vmap(flock_rollout)`` at n = 16, B = 4096, 20 steps, against batched NumPy, with the pair
  evaluations per second against the FMA rate measured in the same run), ``--repeats`` times;
- with ``--study``: the quick D_p,min study of ``make run`` (``jaxflock sweep
  sweeps/dpmin_quick.toml``, 21 searches) cold and warm, in searches per hour;

and prints them with their conditions (load average before and after, cores, JAX version).
``--against PATH`` repeats every figure for another source tree (e.g. a checkout of main) in the
same run, interleaved, so the ratios hold however loaded the machine is; that tree's cold/warm
runs get ``JAX_COMPILATION_CACHE_DIR`` (its own cache switch, if it has none).

    python benchmarks/bench_latency.py [--repeats 3] [--kernel] [--study]
                                       [--against /path/to/other/checkout] [--json]
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: runs ``jaxflock.cli.main(argv)`` and prints one JSON line of compile statistics on stderr
_PROBE = r"""
import collections, json, sys, time
t0 = time.perf_counter()
try:
    from jaxflock import cache as _cache
    _cache.configure("--no-cache" in sys.argv)
except ImportError:
    pass
import jax
from jax import monitoring
n = collections.Counter(); s = collections.defaultdict(float)
monitoring.register_event_listener(lambda e, **k: n.update([e]))
def _d(e, d, **k):
    n[e] += 1; s[e] += d
monitoring.register_event_duration_secs_listener(_d)
from jaxflock.cli import main
rc = main(sys.argv[1:])
p = "/jax/core/compile/"
sys.stderr.write("\nLATENCY " + json.dumps(dict(
    wall_s=time.perf_counter() - t0, compiles=n[p + "backend_compile_duration"],
    backend_s=s[p + "backend_compile_duration"], trace_s=s[p + "jaxpr_trace_duration"],
    lower_s=s[p + "jaxpr_to_mlir_module_duration"],
    cache_hits=n["/jax/compilation_cache/cache_hits"])) + "\n")
sys.exit(rc)
"""

SIMULATE = ["simulate", "--preset", "paper-fig17", "--json"]


def _env(tree: str, cache: str | None) -> dict:
    env = {k: v for k, v in os.environ.items()
           if not k.startswith(("JAX_COMPILATION_CACHE", "JAX_PERSISTENT_CACHE", "JAXFLOCK_"))}
    # the tree, then any other entries of this PYTHONPATH that hold no jaxflock of their own
    # (a folder of extra packages, e.g. flatbuffers for the exported program cache)
    extra = [p for p in os.environ.get("PYTHONPATH", "").split(os.pathsep)
             if p and not os.path.isdir(os.path.join(p, "jaxflock"))]
    env["PYTHONPATH"] = os.pathsep.join([tree] + extra)
    if cache is not None:
        env["JAXFLOCK_CACHE_DIR"] = cache
        env["JAX_COMPILATION_CACHE_DIR"] = os.path.join(cache, "jit")  # a tree with no switch
    return env


def _wall(cmd: list[str], env: dict) -> float:
    t = time.perf_counter()
    # run in the tree itself: `python -m` and `-c` put the working folder first on sys.path
    subprocess.run(cmd, env=env, cwd=env["PYTHONPATH"].split(os.pathsep)[0], capture_output=True,
                   check=False)
    return time.perf_counter() - t


def _simulate(tree: str, cache: str) -> dict:
    t = time.perf_counter()
    proc = subprocess.run([sys.executable, "-c", _PROBE, *SIMULATE], env=_env(tree, cache),
                          cwd=tree, capture_output=True, text=True)
    wall = time.perf_counter() - t
    line = [ln for ln in proc.stderr.splitlines() if ln.startswith("LATENCY ")]
    if proc.returncode != 0 or not line:
        raise SystemExit(f"simulate failed in {tree}:\n{proc.stderr[-2000:]}")
    out = json.loads(line[-1][len("LATENCY "):])
    out.update(wall_s=wall, result=json.loads(proc.stdout))
    return out


def _kernel(tree: str) -> dict | None:
    """One ``bench_dynamics.py --quick`` run in ``tree``: the target's ratio to NumPy and its share
    of the FMA rate (None if the tree has no such benchmark)."""
    script = os.path.join(tree, "benchmarks", "bench_dynamics.py")
    if not os.path.isfile(script):
        return None
    proc = subprocess.run([sys.executable, script, "--quick"], env=_env(tree, None), cwd=tree,
                          capture_output=True, text=True)
    ratio = share = None
    for ln in proc.stdout.splitlines():
        if "flock_rollout (partner loop" in ln and " ratio " in ln:
            ratio = float(ln.split(" ratio ")[1].split("x")[0])
        if "flock_rollout (partner loop" in ln and "of the JAX FMA rate" in ln:
            share = float(ln.split(" = ")[1].split(" of")[0])
    return dict(ratio=ratio, fma_share=share)


#: the quick D_p,min study of `make run` (21 searches)
STUDY = "sweeps/dpmin_quick.toml"
STUDY_SEARCHES = 21


def _study(tree: str, cache: str) -> dict:
    """One run of the quick D_p,min study in ``tree`` with cache folder ``cache``: wall seconds,
    searches per hour and its D_p,min column (to check that every tree gives the same)."""
    import pandas as pd

    out = tempfile.mkdtemp(prefix="jaxflock-bench-study-")
    try:
        t = time.perf_counter()
        proc = subprocess.run([sys.executable, "-m", "jaxflock", "sweep", STUDY, "--out",
                               os.path.join(out, "r"), "--no-progress"], env=_env(tree, cache),
                              cwd=tree, capture_output=True, text=True)
        wall = time.perf_counter() - t
        if proc.returncode != 0:
            raise SystemExit(f"the study failed in {tree}:\n{proc.stderr[-2000:]}")
        df = pd.read_parquet(os.path.join(out, "r", "results.parquet"))
        return dict(wall_s=wall, searches_per_h=STUDY_SEARCHES / wall * 3600.0,
                    dpmin_m=[float(x) for x in df["dpmin_m"]])
    finally:
        shutil.rmtree(out, ignore_errors=True)


def _cold_then_warm(run, tree: str) -> tuple[dict, dict]:
    """``run(tree, cache)`` twice into one new, empty cache folder (removed after): the cold
    run, then the warm one."""
    folder = tempfile.mkdtemp(prefix="jaxflock-bench-cache-")
    try:
        return run(tree, folder), run(tree, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def measure_extra(trees: list[str], repeats: int, kernel: bool, study: bool) -> dict:
    res: dict = {t: {"kernel": [], "study_cold": [], "study_warm": []} for t in trees}
    for _ in range(repeats if kernel else 0):
        for tree in trees:
            k = _kernel(tree)
            if k is not None:
                res[tree]["kernel"].append(k)
    if study:
        for tree in trees:
            cold, warm = _cold_then_warm(_study, tree)
            res[tree]["study_cold"].append(cold)
            res[tree]["study_warm"].append(warm)
    return res


def measure(trees: list[str], repeats: int) -> dict:
    py = sys.executable
    res: dict = {t: {"help": [], "error": [], "cold": [], "warm": []} for t in trees}
    ref = []
    for _ in range(repeats):
        ref.append(_wall([py, "-c", "import jax"], _env(ROOT, None)))
        for tree in trees:
            res[tree]["help"].append(_wall([py, "-m", "jaxflock", "--help"], _env(tree, None)))
            res[tree]["error"].append(_wall([py, "-m", "jaxflock", "simulate", "--no-such-option"],
                                            _env(tree, None)))
    for _ in range(repeats):
        for tree in trees:
            cold, warm = _cold_then_warm(_simulate, tree)
            res[tree]["cold"].append(cold)
            res[tree]["warm"].append(warm)
    res["import_jax_s"] = ref
    return res


def _med(xs):
    return statistics.median(xs)


def _same_common(a: dict, b: dict) -> bool:
    ra, rb = a["cold"][0]["result"], b["cold"][0]["result"]
    return all(ra[k] == rb[k] for k in set(ra) & set(rb))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeats", type=int, default=2, help="runs of each figure (median)")
    ap.add_argument("--against", default=None, metavar="PATH",
                    help="another source tree to measure in the same run (e.g. main)")
    ap.add_argument("--json", action="store_true", help="print the raw figures as JSON")
    ap.add_argument("--kernel", action="store_true",
                    help="also the dynamics kernel's target ratio (bench_dynamics.py --quick)")
    ap.add_argument("--study", action="store_true",
                    help=f"also the quick D_p,min study ({STUDY}), cold and warm: a few minutes")
    args = ap.parse_args(argv)
    trees = [ROOT] + ([os.path.abspath(args.against)] if args.against else [])
    load0 = os.getloadavg()
    t0 = time.time()
    res = measure(trees, args.repeats)
    extra = measure_extra(trees, args.repeats, args.kernel, args.study)
    for t in trees:
        res[t].update(extra[t])
    load1 = os.getloadavg()
    import jax

    cond = dict(date_utc=time.strftime("%Y-%m-%d %H:%M", time.gmtime(t0)), cores=os.cpu_count(),
                load_before=[round(x, 2) for x in load0], load_after=[round(x, 2) for x in load1],
                jax=jax.__version__, device=jax.devices()[0].device_kind, repeats=args.repeats,
                import_jax_s=round(_med(res["import_jax_s"]), 2))
    if args.json:
        print(json.dumps(dict(conditions=cond, trees=trees,
                              figures={t: res[t] for t in trees}), default=str, indent=1))
        return 0
    print(f"conditions: {cond['date_utc']} UTC, {cond['cores']} cores, load average "
          f"{cond['load_before']} before, {cond['load_after']} after; jax {cond['jax']} "
          f"({cond['device']}); 'python -c \"import jax\"' {cond['import_jax_s']:.2f} s; "
          f"medians of {args.repeats}")
    for tree in trees:
        r = res[tree]
        cold, warm = r["cold"], r["warm"]
        c = {k: _med([x[k] for x in cold]) for k in cold[0] if k != "result"}
        w = {k: _med([x[k] for x in warm]) for k in warm[0] if k != "result"}
        same = all(x["result"] == cold[0]["result"] for x in cold + warm)
        print(f"\n{tree}")
        print(f"  jaxflock --help                          {_med(r['help']):6.2f} s")
        print(f"  jaxflock simulate --no-such-option       {_med(r['error']):6.2f} s")
        print("  simulate --preset paper-fig17 --json")
        print(f"    cold  {c['wall_s']:6.2f} s  {c['compiles']:3.0f} compilations, backend "
              f"{c['backend_s']:5.2f} s, tracing {c['trace_s']:4.2f} s, lowering "
              f"{c['lower_s']:4.2f} s, cache hits {c['cache_hits']:.0f}")
        print(f"    warm  {w['wall_s']:6.2f} s  {w['compiles']:3.0f} compilations, backend "
              f"{w['backend_s']:5.2f} s, tracing {w['trace_s']:4.2f} s, lowering "
              f"{w['lower_s']:4.2f} s, cache hits {w['cache_hits']:.0f}")
        print(f"    warm / cold {w['wall_s'] / c['wall_s']:.2f}; every run's JSON identical: {same}")
        if r["kernel"]:
            ks = sorted(k["ratio"] for k in r["kernel"])
            print(f"  vmap(flock_rollout) n = 16, B = 4096 vs batched NumPy: median "
                  f"{_med(ks):.1f}x (runs: {', '.join(f'{k:.1f}' for k in ks)}); "
                  f"{_med([k['fma_share'] for k in r['kernel']]):.3f} of the FMA rate")
        for kind in ("study_cold", "study_warm"):
            for x in r[kind]:
                print(f"  {STUDY} ({kind[6:]}): {x['wall_s']:6.1f} s = "
                      f"{x['searches_per_h']:.0f} searches/h")
    if len(trees) == 2:
        a, b = (res[t] for t in trees)
        print("\nratios (this tree / the other, same run): "
              f"--help {_med(a['help']) / _med(b['help']):.2f}, "
              f"cold {_med([x['wall_s'] for x in a['cold']]) / _med([x['wall_s'] for x in b['cold']]):.2f}, "
              f"warm {_med([x['wall_s'] for x in a['warm']]) / _med([x['wall_s'] for x in b['warm']]):.2f}; "
              f"same numbers in the fields both print: {_same_common(a, b)}")
        if a["study_warm"] and b["study_warm"]:
            print(f"study, warm: {a['study_warm'][0]['searches_per_h'] / b['study_warm'][0]['searches_per_h']:.2f}x "
                  f"the other tree's searches/h; same D_p,min column: "
                  f"{a['study_warm'][0]['dpmin_m'] == b['study_warm'][0]['dpmin_m']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
