"""``jaxflock flock``: a flock-only simulation (no pursuer) with its figure and summary."""
from __future__ import annotations

import os
import sys

from jaxflock import settings
from jaxflock.commands._shared import UsageError, emit, parse_sets
from jaxflock.fsio import write_json
from jaxflock.validate import finite_float, seed_int


SHAPES = {"dense16": ("dense", 16), "dense5": ("dense", 5), "linear5": ("linear", 5)}


def register(sub, parents):
    p = sub.add_parser("flock", parents=parents, help="simulate a flock alone (no pursuer)",
                       description="Relax a flock of Table I birds and fly it for --t seconds "
                                   "without a pursuer; writes flock.png and summary.json. "
                                   "--set takes FlockParams fields and wind.speed, "
                                   "wind.heading_deg (final_v_cg is air-relative).")
    p.add_argument("--preset", default="dense16", help=f"flock shape: {', '.join(SHAPES)}")
    p.add_argument("--n", type=int, default=None, help="number of birds (overrides the preset)")
    p.add_argument("--t", type=finite_float, default=120.0, help="simulated time, s")
    p.add_argument("--dt", type=finite_float, default=0.05, help="time step, s")
    p.add_argument("--seed", type=seed_int, default=0)
    p.add_argument("--out", default=None, help="output folder (figure, summary.json)")
    p.set_defaults(func=run)


def run(args):
    import jax
    import numpy as np

    from jaxflock import flocks, metrics
    from jaxflock.integrate import rollout
    from jaxflock.params import FlockParams, SimConfig
    from jaxflock.plot import flock_figure
    from jaxflock.wind import WindParams, velocity as wind_velocity

    if args.preset not in SHAPES:
        raise UsageError(f"unknown preset {args.preset!r}; choose from {', '.join(SHAPES)}")
    if not (args.t > 0 and np.isfinite(args.t)):
        raise UsageError(f"--t must be a positive number of seconds, got {args.t}")
    from jaxflock.validate import check_out_dir, check_run, estimate_run_bytes

    if not (args.dt > 0 and np.isfinite(args.dt)):
        raise UsageError(f"--dt must be a positive number of seconds, got {args.dt}")
    shape, n = SHAPES[args.preset]
    n = args.n if args.n is not None else n
    if n < 1:
        raise UsageError(f"--n must be >= 1, got {n}")
    if args.out is not None:
        check_out_dir(args.out)
    sets = {settings.normalise(k): v for k, v in parse_sets(args.sets).items()}
    for k, v in sets.items():
        if settings.lookup(k).group not in ("flock", "wind"):
            raise UsageError(f"--set {k}: this command takes the flock's and the wind's keys "
                             "only (`jaxflock keys flock`, `jaxflock keys wind`)")
        sets[k] = settings.check(k, v)
    wind_sets = settings.fields_of(sets, "WindParams")
    w = WindParams.calm(**wind_sets)
    p = FlockParams.paper(**settings.fields_of(sets, "FlockParams"))
    check_run("flock", steps=args.t / args.dt, bytes_=estimate_run_bytes(n, records=201))
    from jaxflock.validate import check_step

    check_step("flock", args.dt, n=n, k_s=float(p.k_s), k_a=float(p.k_a), k_g=float(p.k_g),
               R_safe=float(p.R_safe), R_com=float(p.R_com))
    x0, mask = flocks.dense(n, p.R_safe) if shape == "dense" else flocks.linear(n, 8.0)
    x0 = flocks.perturb(jax.random.PRNGKey(args.seed), x0, mask, sigma=0.5)
    v0 = np.where(mask[:, None], np.asarray(p.v_d)[None, :], 0.0)
    steps = max(1, int(round(args.t / args.dt)))
    cfg = SimConfig(n_max=len(mask), steps=steps, dt=args.dt, stride=max(1, steps // 200))
    print(f"jaxflock flock: n={n}, {steps} steps of {args.dt} s", file=sys.stderr)
    _, _, traj = rollout(x0, v0, p, cfg, mask=mask,
                         wind=None if not wind_sets else np.asarray(wind_velocity(w)))
    R_F = np.asarray(jax.vmap(lambda xx: metrics.radius(xx, mask))(traj.x))
    comps = np.asarray(jax.vmap(lambda xx: metrics.n_components(xx, p.R_com, mask))(traj.x))
    from jaxflock.validate import check_finite_state

    check_finite_state("flock", np.asarray(traj.x)[:, mask], radius=float(R_F.max()),
                       dt=args.dt, v=np.asarray(traj.v)[:, mask], v_d=np.asarray(p.v_d))
    v_cg = np.asarray(traj.v[-1][mask].mean(0))
    result = dict(
        n=n, sim_time_s=float(traj.t[-1]), initial_radius_m=float(R_F[0]),
        final_radius_m=float(R_F[-1]), max_radius_m=float(R_F.max()),
        fragmented=bool(comps.max() > 1),
        final_v_cg=v_cg.tolist(), v_d=np.asarray(p.v_d).tolist(),
        wind=np.asarray(wind_velocity(w)).tolist(),
    )
    if args.out is not None:
        from jaxflock.fsio import staged_folder

        with staged_folder(args.out) as stage:  # the figure and summary committed together
            flock_figure(traj.t, traj.x, mask, os.path.join(stage, "flock.png"), R_F=R_F,
                         title=f"{n} birds, no pursuer")
            result["figures"] = [os.path.join(args.out, "flock.png")]
            write_json(os.path.join(stage, "summary.json"), result, indent=2)
    emit(result, args)
    return 0
