"""``jaxflock theory``: the closed forms of Sections IV and VI for a preset.

Prints eqs. (11)-(13) always; eq. (18) when ``--R-div`` and ``--rho-F`` are given; ``||v_d^par||``,
theta and eq. (20) when ``--R-div``, ``--F-p``, ``--tau-e`` and ``--tau-f`` are given.
"""
from __future__ import annotations

import math

from jaxflock.catalog import PRESET_NAMES
from jaxflock import settings
from jaxflock.commands._shared import UsageError, emit, parse_sets, wants_x64
from jaxflock.validate import finite_float


def preset_table() -> dict[str, dict]:
    """name -> preset dict (``jaxflock.presets``)."""
    from jaxflock import presets

    return {name: presets.get(name) for name in presets.names()}


def preset_flock(preset: str) -> tuple[int, str] | None:
    """(n, shape) of a figure preset for ``jaxflock stability``; None for 'paper' (Table I
    alone: the stability command's own default flock)."""
    from jaxflock import presets

    if preset == "paper" or preset not in presets.names():
        return None
    d = presets.get(preset)
    return int(d["n"]), str(d["shape"])


def load_flock_params(preset: str, sets):
    """FlockParams of ``preset`` (its FlockParams keys over Table I) with ``--set`` overrides of
    FlockParams fields; UsageError/ParameterError on bad input."""
    from jaxflock.params import FlockParams

    table = preset_table()
    if preset not in table:
        raise UsageError(f"unknown preset {preset!r}; choose from {', '.join(table)}")
    fields = set(FlockParams.field_names())
    values = {k: v for k, v in table[preset].items() if k in fields}
    overrides = {settings.normalise(k): v for k, v in parse_sets(sets).items()}
    for key, value in overrides.items():
        if settings.lookup(key).group != "flock":
            raise UsageError(f"--set {key}: this command takes the flock's keys only "
                             f"({', '.join(settings.names('flock'))})")
        overrides[key] = settings.check(key, value)
    values.update(overrides)
    return FlockParams.paper(**values)


def register(sub, parents):
    p = sub.add_parser(
        "theory", parents=parents, help="closed-form bounds: eqs. 11-13, 18, 20",
        description="Approach bounds of Section IV (eqs. 11, 12, 13) for a preset's flock model "
                    "and, given the herding quantities, the start distances of eq. 18 and "
                    "Theorem 2 (eq. 20).")
    p.add_argument("--preset", default="paper", help=f"one of {', '.join(PRESET_NAMES)}")
    p.add_argument("--c", type=finite_float, default=0.5,
                   help="eq. 11: least permissible spacing as a fraction of R_safe, in (0, 1)")
    p.add_argument("--R-div", dest="R_div", type=finite_float, default=None,
                   help="R_div = R_PZ + s, m (eqs. 18, 20)")
    p.add_argument("--rho-F", dest="rho_F", type=finite_float, default=None,
                   help="upper bound on ||F_p||, m/s^2 (eq. 18)")
    p.add_argument("--F-p", dest="F_p", type=finite_float, default=None,
                   help="average ||F_p|| during an engagement, m/s^2 (theta below eq. 19)")
    p.add_argument("--tau-e", dest="tau_e", type=finite_float, default=None,
                   help="engagement duration, s (eq. 20)")
    p.add_argument("--tau-f", dest="tau_f", type=finite_float, default=None,
                   help="flight time between waypoints, s (eq. 20)")
    p.set_defaults(func=run)


def run(args):
    import jax

    with jax.enable_x64(wants_x64(args)):  # closed forms in float64
        return _run(args)


def _run(args):
    import numpy as np

    from jaxflock import theory

    for name in ("c", "R_div", "rho_F", "F_p", "tau_e", "tau_f"):
        value = getattr(args, name)
        if value is not None and not math.isfinite(value):
            raise UsageError(f"--{name.replace('_', '-')} must be finite, got {value}")
    p = load_flock_params(args.preset, args.sets)
    b = theory.approach_bounds(p, args.c)
    result = dict(
        preset=args.preset,
        c=args.c,
        r_min_dense=float(b.r_min_dense),
        r_min_sparse=float(b.r_min_sparse),
        R_min_dense=float(b.R_min_dense),
        R_min_sparse=float(b.R_min_sparse),
        R_agg=float(p.R_agg),
        R_fear=float(p.R_fear),
        paper_r_min_dense=theory.PAPER_R_MIN_DENSE,
        paper_r_min_sparse=theory.PAPER_R_MIN_SPARSE,
    )
    for key in ("dense", "sparse"):
        if result[f"R_min_{key}"] > result["R_fear"]:
            result.setdefault("warnings", []).append(
                f"R_min_{key} exceeds R_fear: the permissible set of eq. 13 is empty")
    v_d_norm = float(np.linalg.norm(np.asarray(p.v_d, dtype=float)))
    result["v_d_norm"] = v_d_norm
    if args.rho_F is not None or args.R_div is not None and args.F_p is None:
        if args.rho_F is None or args.R_div is None:
            raise UsageError("eq. 18 needs both --R-div and --rho-F")
        result["theta_max_rad"] = float(theory.theta_max(args.rho_F, p.k_g, v_d_norm))
        d18 = float(theory.dpmin_eq18(args.R_div, args.rho_F, p.k_g, v_d_norm))
        # rho_F = 0 (no force): no start distance suffices; JSON null means "unbounded"
        result["dpmin_eq18_m"] = d18 if math.isfinite(d18) else None
        if not math.isfinite(d18):
            result.setdefault("warnings", []).append(
                "eq. 18 is unbounded: with rho_F = 0 the pursuer cannot turn the flock")
    if args.F_p is not None:
        theta = float(theory.theta_from_force(v_d_norm, args.F_p, p.k_g))
        result["v_par_norm"] = float(theory.v_par_norm(v_d_norm, args.F_p, p.k_g))
        result["theta_rad"] = theta
        if args.R_div is not None or args.tau_e is not None or args.tau_f is not None:
            if None in (args.R_div, args.tau_e, args.tau_f):
                raise UsageError("eq. 20 needs --R-div, --F-p, --tau-e and --tau-f")
            result["dpmin_theorem2_m"] = float(
                theory.dpmin_theorem2(args.R_div, theta, args.tau_e, args.tau_f))
    elif args.tau_e is not None or args.tau_f is not None:
        raise UsageError("eq. 20 needs --R-div, --F-p, --tau-e and --tau-f")
    emit(result, args)
    return 0
