"""``jaxflock dpmin --preset NAME``: the least start distance from which herding succeeds
(simulated, Section VI), beside Theorem 2's prediction (eq. 20) from the same run's measured
theta, tau_e and tau_f."""
from __future__ import annotations

import sys

from jaxflock import settings
from jaxflock.commands._shared import UsageError, emit, parse_sets
from jaxflock.validate import finite_float, seed_int


def register(sub, parents):
    p = sub.add_parser(
        "dpmin", parents=parents, help="simulated D_p,min and Theorem 2's eq. (20) for a preset",
        description="Search the least start distance D_p,min from which the preset's herding "
                    "succeeds: a bracket of --candidates start distances in [--lo, --hi] run as "
                    "one vmapped batch, then refined to --tol. Prints dpmin_m, dpmin_theorem2_m "
                    "(eq. 20: R_div cot(theta) (1 + tau_f/tau_e) from the run at dpmin_m), "
                    "dpmin_eq18_m (eq. 18 with rho_F, the largest push over X_p of the initial "
                    "flock) and theta_rad, tau_e_s, tau_f_s. --set KEY=VALUE overrides any "
                    "preset key.")
    p.add_argument("--preset", default="paper-fig17", help="named scenario (jaxflock.presets)")
    p.add_argument("--seed", type=seed_int, default=0,
                   help="initial-condition seed and root of the herding key")
    p.add_argument("--lo", type=finite_float, default=25.0, help="least candidate start distance, m")
    p.add_argument("--hi", type=finite_float, default=1025.0, help="largest candidate start distance, m")
    p.add_argument("--candidates", type=int, default=8,
                   help="start distances evaluated together in each round")
    p.add_argument("--tol", type=finite_float, default=5.0, help="bracket width to stop at, m")
    p.add_argument("--lanes", type=int, default=4, help="vmap width of the compiled rollout")
    p.add_argument("--devices", type=int, default=1, help="local JAX devices to shard over")
    p.set_defaults(func=run)


def dpmin_spec(preset: str, seed: int, sets: dict, lo: float, hi: float, candidates: int,
               tol: float, lanes: int = 4) -> dict:
    """The one-scenario dpmin-mode sweep spec (a dict) of a preset with overrides."""
    from jaxflock import presets
    from jaxflock.sweep.herding_kind import resolve
    from jaxflock.sweep.spec import DEFAULT_BUCKETS

    presets.get(preset)
    params, config = settings.split(sets)
    if "seed" in params:
        raise UsageError("use --seed, not --set seed=...")
    if "start_distance" in params:
        raise UsageError("start_distance is what dpmin searches; use --lo/--hi")
    for k in ("n_max", "stride"):  # fixed by the engine: one bucket of size n, nothing recorded
        config.pop(k, None)
    base: dict = {"preset": preset, **params}
    n = resolve(base)["n"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 1:
        raise UsageError(f"n must be an integer >= 1, got {n!r}")
    # the sweeps' bucket for n (so a sweep and this command share compiled programs)
    bucket = next((b for b in DEFAULT_BUCKETS if b >= n), n)
    chunk = max(candidates, lanes)
    return {"sweep": {"kind": "herding", "mode": "dpmin", "seed": seed, "seeds": [seed],
                      "buckets": [bucket], "chunk_size": chunk, "lanes": lanes},
            "base": base, "config": config,
            "dpmin": {"lo": lo, "hi": hi, "candidates": candidates, "tol": tol}}


def run(args):
    from jaxflock.sweep.cluster import ensure_cpu_devices
    from jaxflock.sweep.engine import run_task, scenario_table_for, sweep_tasks
    from jaxflock.sweep.registry import KINDS
    from jaxflock.sweep.spec import parse_spec

    if args.devices < 1:
        raise UsageError(f"--devices must be >= 1, got {args.devices}")
    if args.lanes < 1:
        raise UsageError(f"--lanes must be >= 1, got {args.lanes}")
    # parse_spec refuses a round of candidates (chunk x candidates inputs, the real bucket)
    # too large for memory before any is built
    ensure_cpu_devices(args.devices)
    data = dpmin_spec(args.preset, args.seed, parse_sets(args.sets), args.lo, args.hi,
                      args.candidates, args.tol, args.lanes)
    spec = parse_spec(data, source=f"dpmin --preset {args.preset}")
    table = scenario_table_for(spec)
    (task,) = sweep_tasks(spec, table, set(), spec.chunk_size, args.devices)
    print(f"jaxflock dpmin: {args.preset}, n={table['n'].iloc[0]}, candidates "
          f"{args.candidates} in [{args.lo:g}, {args.hi:g}] m, tol {args.tol:g} m",
          file=sys.stderr)
    row = run_task(task).iloc[0].to_dict()
    if row["dpmin_status"] == "above_hi":
        print(f"jaxflock dpmin: herding failed even from --hi {args.hi:g} m; raise --hi",
              file=sys.stderr)
    elif row["dpmin_status"] == "start_fragmented":
        print("jaxflock dpmin: the initial flock is already in several groups (R_com graph); "
              "no start distance can succeed, no search was run", file=sys.stderr)
    elif row["dpmin_status"] == "below_lo":
        print(f"jaxflock dpmin: herding succeeded from every candidate; D_p,min <= --lo "
              f"{args.lo:g} m", file=sys.stderr)
    scenario = table.iloc[0].to_dict()  # the row, resolved against the preset once
    result = dict(
        dpmin_m=row["dpmin_m"], dpmin_theorem2_m=row["dpmin_theorem2_m"],
        dpmin_eq18_m=row.get("dpmin_eq18_m"),
        theta_rad=row.get("theta_rad"), tau_e_s=row.get("tau_e_s"), tau_f_s=row.get("tau_f_s"),
        fly_push_fraction=row.get("fly_push_fraction"),
        nodes_per_refresh_mean=row.get("nodes_per_refresh_mean"),
        node_share=row.get("node_share"),
        dpmin_lo_m=row["dpmin_lo_m"], dpmin_status=row["dpmin_status"],
        evaluations=int(row["dpmin_evaluations"]), tol_m=args.tol, preset=args.preset,
        seed=args.seed, n=int(scenario["n"]), R_div_m=float(KINDS["herding"].R_div(scenario)),
        herding_distance_m=row.get("herding_distance_m"),
    )
    from jaxflock.herding.policies.store import describe

    result.update(describe(parse_sets(args.sets).get("policy")))  # a trained policy's folder
    emit({k: (v.item() if hasattr(v, "item") else v) for k, v in result.items()}, args)
    return 0
