"""``jaxflock stability``: the Section III certificate for n relaxed birds."""
from __future__ import annotations

import math
import os
import sys

from jaxflock.catalog import STABILITY_SHAPES as SHAPES
from jaxflock.commands._shared import UsageError, emit, wants_x64
from jaxflock.commands.theory import load_flock_params, preset_flock
from jaxflock.fsio import write_json
from jaxflock.validate import check_out_dir, check_run, finite_float, seed_int


def register(sub, parents):
    p = sub.add_parser(
        "stability", parents=parents, help="equilibrium, Jacobian spectrum, Assumptions 1-2",
        description="Relax n birds of a preset's flock model to an equilibrium of eq. 7 (Newton-"
                    "polished), build the Jacobian G of eq. 9 by autodiff and report its zero "
                    "eigenvalues, Assumptions 1 and 2 and the slowest internal rate against k_g. "
                    "A planar start (--shape dense or linear) stays planar; its in-plane and "
                    "out-of-plane modes are reported apart.")
    p.add_argument("--preset", default="paper",
                   help="paper, paper-fig16, paper-fig17 or paper-fig18 (Table I flock model)")
    p.add_argument("--n", type=int, default=None,
                   help="number of birds (default: the figure's flock; 16 for 'paper')")
    p.add_argument("--graph", default="undirected", help="undirected (eq. 1), knn:K or sknn:K")
    p.add_argument("--shape", default=None, choices=SHAPES,
                   help="start shape: 3d (default), dense (planar), linear (planar) or split "
                        "(two clusters 3 R_com apart: a disconnected flock)")
    p.add_argument("--seed", type=seed_int, default=0, help="seed of the start-shape noise")
    p.add_argument("--t-relax", dest="t_relax", type=finite_float, default=1000.0,
                   help="relaxation time per round, s")
    p.add_argument("--dt", type=finite_float, default=0.05, help="relaxation time step, s")
    p.add_argument("--spectrum", action="store_true",
                   help="also print every eigenvalue of G as [re, im]")
    p.add_argument("--out", default=None,
                   help="folder for spectrum.png and stability.json (with the eigenvalues)")
    p.set_defaults(func=run)


def run(args):
    import jax

    with jax.enable_x64(wants_x64(args)):  # a zero count needs float64 Jacobians
        return _run(args)


def _run(args):
    from jaxflock import plot, stability
    from jaxflock.params import parse_graph

    p = load_flock_params(args.preset, args.sets)
    parse_graph(args.graph)
    fig = preset_flock(args.preset)
    n = args.n if args.n is not None else (fig[0] if fig else 16)
    shape = args.shape if args.shape is not None else (fig[1] if fig else "3d")
    if n < 2:
        raise UsageError(f"--n must be >= 2 birds, got {n}")
    if n > 200:
        raise UsageError(f"--n must be <= 200 (dense 6n x 6n eigenproblems), got {n}")
    for name in ("t_relax", "dt"):
        value = getattr(args, name)
        if not (math.isfinite(value) and value > 0):
            raise UsageError(f"--{name.replace('_', '-')} must be a positive number, got {value}")
    if args.out is not None:
        check_out_dir(args.out)
    check_run("stability", steps=args.t_relax / args.dt)
    print(f"jaxflock stability: n={n}, shape={shape}, graph={args.graph}, relaxing "
          f"{args.t_relax:g} s per round", file=sys.stderr)
    report = stability.certify(n, p, args.graph, shape, seed=args.seed, t_relax=args.t_relax,
                               dt=args.dt)
    out = dict(preset=args.preset, shape=shape, seed=args.seed)
    out.update(report.as_dict(spectrum=args.spectrum))
    for line in report.messages:
        print(f"jaxflock stability: {line}", file=sys.stderr)
    if args.out is not None:
        os.makedirs(args.out, exist_ok=True)
        fig = os.path.join(args.out, "spectrum.png")
        plot.plot_spectrum(report, fig)
        full = dict(out)
        full.update(report.as_dict(spectrum=True))
        write_json(os.path.join(args.out, "stability.json"), full, indent=1)
        out["figures"] = [fig]
    emit(out, args)
    return 0
