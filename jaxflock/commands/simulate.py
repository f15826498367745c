"""``jaxflock simulate``: one herding run of a preset (Section VIII, Figs. 16-18).

Prints the run's summary; with ``--out DIR`` writes summary.json, trajectory.parquet (birds,
long form: t, id, north, east, up, v_north, v_east, v_up), pursuer.parquet (t, north, east, up,
mode, pursuer), fig.png (Fig. 16 style) and, with ``--animate``, anim.gif (docs/output.md).
"""
from __future__ import annotations

import os
import sys

from jaxflock.catalog import PRESET_NAMES
from jaxflock.commands._shared import UsageError, emit, parse_sets
from jaxflock.encode import jsonable
from jaxflock.fsio import write_json
from jaxflock.validate import read_text, seed_int

CONTRACT_FIELDS = (
    "success", "entered_pz", "fragmented", "start_distance_m", "herding_distance_m",
    "min_pz_clearance_m", "initial_radius_m", "max_radius_m", "final_radius_m",
    "min_pursuer_distance_m", "sim_time_s",
)


def register(sub, parents):
    p = sub.add_parser(
        "simulate", parents=parents, help="herd a flock with the m-waypoint algorithm",
        description="Run one herding simulation of a preset (Figs. 16-18 of the paper) and print "
                    "its summary. Keys for --set and --config: the flock's, the world's, m-waypoint's "
                    "and the motion primitives' (tau_e, fly_margin, ...), scenario fields (n, "
                    "shape, start_distance, lateral_offset, ...) and dt, m, n_samples "
                    "(`jaxflock keys` lists them).")
    p.add_argument("--preset", required=True, help=f"one of {', '.join(PRESET_NAMES)}")
    p.add_argument("--config", default=None, help="TOML file of parameter overrides")
    p.add_argument("--seed", type=seed_int, default=None, help="seed of the flock and of Alg. 2")
    p.add_argument("--no-pursuer", action="store_true", help="fly the flock without the pursuer")
    p.add_argument("--out", default=None, help="output folder")
    p.add_argument("--policy", default=None,
                   help="pursuer policy: a registered name or a trained policy's folder "
                        "(same as --set policy=...)")
    p.add_argument("--animate", action="store_true", help="also write anim.gif (needs --out)")
    p.set_defaults(func=run)


def _load_config(path):
    try:
        import tomllib
    except ImportError:  # Python 3.10
        import tomli as tomllib

    try:
        data = tomllib.loads(read_text(path, "config"))
    except tomllib.TOMLDecodeError as exc:
        raise UsageError(f"cannot parse config {path}: {exc}") from exc
    flat = {}
    for k, v in data.items():
        if isinstance(v, dict):  # [flock], [herd], [scenario] tables are flattened
            flat.update(v)
        else:
            flat[k] = v
    return flat


def run(args):
    import jax
    import numpy as np

    from jaxflock import presets
    from jaxflock.herding import herd_jit, rollout as hr

    if args.preset not in presets.names():
        raise UsageError(
            f"unknown preset {args.preset!r}; choose from {', '.join(presets.names())}")
    if args.animate and not args.out:
        raise UsageError("--animate needs --out DIR")
    if args.out is not None:
        from jaxflock.validate import check_out_dir

        check_out_dir(args.out)  # before anything runs
    overrides = {}
    if args.config:
        overrides.update(_load_config(args.config))
    overrides.update(parse_sets(args.sets))
    if args.seed is not None:
        overrides["seed"] = args.seed
    if args.policy is not None:
        overrides["policy"] = args.policy
    record = bool(args.out)
    if not record:
        overrides["stride"] = 0
    scen, cfg, info = presets.build(args.preset, overrides, pursuer_on=not args.no_pursuer)
    seed = int(info["seed"])
    if record and not cfg.stride:
        raise UsageError("--out writes the trajectory, and stride = 0 records none: set "
                         "stride > 0 (every how many steps to record) or drop --out")

    t_max = cfg.steps * cfg.dt
    bar = None
    if sys.stderr.isatty():
        # the bar's host callback lives inside the compiled program, and JAX does not keep a
        # program with a host callback in its on-disk cache: only a bar someone sees pays that
        try:
            from tqdm import tqdm

            bar = tqdm(total=round(t_max), unit="s", desc="simulate", file=sys.stderr,
                       leave=False)
            cfg = cfg.replace(progress=True)
        except ImportError:  # pragma: no cover
            pass
    print(f"jaxflock simulate: {args.preset}, n={info['n']}, up to {t_max:.0f} s of flight "
          f"(dt={cfg.dt} s), pursuer {'off' if args.no_pursuer else 'on'}", file=sys.stderr)

    def hook(t, done):
        if bar is not None:
            bar.update(max(0, round(t) - bar.n))

    hr.PROGRESS_HOOK["fn"] = hook
    try:
        if cfg.progress:  # (a host callback: neither exported nor kept by XLA's cache)
            summary, traj = herd_jit(jax.random.PRNGKey(seed), scen, cfg)
        else:  # a warm run loads the compiled program instead of tracing it again
            from jaxflock import cache
            from jaxflock.herding.world import herd

            summary, traj = cache.compiled_call(
                "herd", lambda k, s: herd(k, s, cfg), (jax.random.PRNGKey(seed), scen),
                static=repr(cfg))
        summary = jax.tree_util.tree_map(np.asarray, summary)
    finally:
        hr.PROGRESS_HOOK["fn"] = None
        if bar is not None:
            bar.close()
    from jaxflock.validate import check_finite_state

    check_finite_state(f"simulate {args.preset}",
                       *(summary[k] for k in ("initial_radius_m", "max_radius_m",
                                              "final_radius_m") if k in summary),
                       radius=float(summary["max_radius_m"]), dt=float(cfg.dt))
    result = {}
    for k in CONTRACT_FIELDS:
        v = summary[k]
        result[k] = bool(v) if v.dtype == bool else float(v)
    extra = dict(reached_line=bool(summary["reached_line"]), side=int(summary["side"]),
                 theta_rad=float(summary["theta_rad"]), tau_e_s=float(summary["tau_e_s"]),
                 tau_f_s=float(summary["tau_f_s"]),
                 n_engagements=int(summary["n_engagements"]),
                 n_refreshes=int(summary["n_refreshes"]),
                 pursuer_entered_pz=bool(summary["pursuer_entered_pz"]),
                 min_pursuer_pz_clearance_m=float(summary["min_pursuer_pz_clearance_m"]),
                 approach_violation_m=float(summary["approach_violation_m"]),
                 min_pursuer_separation_m=float(summary["min_pursuer_separation_m"]),
                 approach_break_steps=int(summary["approach_break_steps"]),
                 approach_break_fraction=float(summary["approach_break_fraction"]),
                 fly_push_fraction=float(summary["fly_push_fraction"]),
                 nodes_per_refresh_mean=float(summary["nodes_per_refresh_mean"]),
                 node_share=float(summary["node_share"]),
                 min_bird_spacing_m=float(summary["min_bird_spacing_m"]),
                 max_link_m=float(summary["max_link_m"]),
                 max_stress_s=float(summary["max_stress_s"]))
    result.update(extra)
    result.update(preset=args.preset, seed=seed, pursuer=not args.no_pursuer,
                  policy=cfg.policy, n_pursuers=int(cfg.n_pursuers), n=int(info["n"]),
                  R_min_m=float(info["R_min"]), R_PZ_m=float(info["R_PZ"]),
                  R_div_m=float(info["R_PZ"] + info["s"]),
                  **{k: info[k] for k in ("policy_folder", "policy_theta_sha256") if k in info})
    if args.out is not None:
        result["files"] = _write_outputs(args, scen, cfg, info, summary, traj, result)
    emit(result, args)
    return 0


def _write_outputs(args, scen, cfg, info, summary, traj, result):
    """Every file of the run written into a temporary folder and committed together
    (``fsio.staged_folder``): a kill or a full disk leaves ``--out`` as it was."""
    from jaxflock.fsio import staged_folder

    with staged_folder(args.out) as stage:
        return _write_files(args, stage, scen, cfg, info, summary, traj, result)


def _write_files(args, stage, scen, cfg, info, summary, traj, result):
    import numpy as np
    import pandas as pd

    from jaxflock import plot

    out = args.out
    traj = {k: np.asarray(v) for k, v in traj.items()}
    mask = np.asarray(scen.mask, bool)
    valid = traj["valid"]
    t = traj["t"][valid]
    x = traj["x"][valid][:, mask]
    v = traj["v"][valid][:, mask]
    R, n = x.shape[:2]
    # axes north-east-up, named so (plotting east against north gives the top view)
    birds = pd.DataFrame(dict(
        t=np.repeat(t, n), id=np.tile(np.arange(n), R),
        north=x[..., 0].ravel(), east=x[..., 1].ravel(), up=x[..., 2].ravel(),
        v_north=v[..., 0].ravel(), v_east=v[..., 1].ravel(), v_up=v[..., 2].ravel()))
    xp = traj["x_ps"][valid]  # (R, k, 3): one row per (t, pursuer)
    k_p = xp.shape[1]
    purs = pd.DataFrame(dict(t=np.repeat(t, k_p), north=xp[..., 0].ravel(),
                             east=xp[..., 1].ravel(), up=xp[..., 2].ravel(),
                             mode=np.repeat(np.where(traj["mode"][valid] == 1, "ENGAGE", "FLY"),
                                            k_p),
                             pursuer=np.tile(np.arange(k_p), len(t))))
    files = []

    def path(name):
        files.append(os.path.join(out, name))
        return os.path.join(stage, name)

    birds.to_parquet(path("trajectory.parquet"), index=False)
    if not args.no_pursuer:
        purs.to_parquet(path("pursuer.parquet"), index=False)
    kw = dict(summary=summary, R_PZ=float(info["R_PZ"]), R_div=float(info["R_PZ"] + info["s"]))
    shown = traj if not args.no_pursuer else dict(traj, x_p=np.full_like(traj["x_p"], np.nan),
                                                  x_ps=np.full_like(traj["x_ps"], np.nan))
    hd = result["herding_distance_m"]
    title = (f"{args.preset}{' (no pursuer)' if args.no_pursuer else ''}, n={info['n']}"
             + (f", herding distance {hd:.0f} m" if hd == hd else ""))
    plot.herding_figure(shown, scen, path("fig.png"), title=title, **kw)
    if args.animate:
        print("jaxflock simulate: writing anim.gif", file=sys.stderr)
        plot.herding_animation(shown, scen, path("anim.gif"), title=title, **kw)
    summary_path = path("summary.json")

    body = dict(result, settings=jsonable(info))
    write_json(summary_path, body, indent=2)
    return files
