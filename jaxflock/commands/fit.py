"""``jaxflock fit``: identify eq. (4)'s gains from tracks (Section VII).

Sub-commands:
  step-response CG.csv --pursuer-distance D   the egret method of Section VII-A (eq. 19)
  lstsq TRACKS.csv [--pursuer P.csv]          least squares on differenced tracks (VII-B)
  gradient TRACKS.csv [--pursuer P.csv]       multiple-shooting fit through the simulator
  synthetic --kind egret|flock --out DIR      write synthetic tracks with known gains
"""
from __future__ import annotations

import math
import os
import sys

from jaxflock.commands._shared import UsageError, emit, parse_sets, wants_x64
from jaxflock.errors import ParameterError
from jaxflock.fsio import atomic_write, write_json
from jaxflock.paper import TABLE_I as PAPER_TABLE_I
from jaxflock.validate import (check_cap, check_number, check_out_dir, check_run,
                               estimate_run_bytes,
                               finite_float, seed_int)

RADII = ("R_safe", "R_com", "R_fear", "R_agg")


def register(sub, parents):
    p = sub.add_parser("fit", help="identify flocking gains from tracks (Section VII)",
                       description="Identify the gains of eq. (4) from tracks: the paper's "
                                   "step-response method, least squares, or a gradient fit "
                                   "through the differentiable simulator.")
    fs = p.add_subparsers(dest="fit_command", metavar="METHOD")
    p.set_defaults(func=lambda args: _no_method(p))

    s = fs.add_parser("step-response", parents=parents, help="Section VII-A: fit eq. (19)'s "
                      "first-order step response of the centroid velocity",
                      description="Fit v_cg(t) = v_par + (v_d - v_par) exp(-k_g (t - t0)) "
                                  "(as positions) to a centroid track t, x, y, z.")
    s.add_argument("track", help="centroid track, CSV or Parquet (t, north, east, up; or t, x, "
                                 "y, z)")
    s.add_argument("--pursuer-distance", type=finite_float, default=None, metavar="D",
                   help="distance D (m) between the pursuer and the engaged birds (for k_p)")
    s.add_argument("--engaged-fraction", type=finite_float, default=1.0, metavar="F",
                   help="fraction of the flock engaged, |N_p| / n (default 1)")
    s.add_argument("--t-engage", type=finite_float, default=None, metavar="T",
                   help="engagement time t0 (s); default: detected by the fit")
    s.add_argument("--paper-egret", action="store_true",
                   help="show the paper's egret figures beside the fit (automatic when the "
                        "fitted velocities match the egret case)")
    s.set_defaults(func=run_step_response)

    common = dict(parents=parents)
    ls = fs.add_parser("lstsq", help="Section VII-B: least squares of eq. (4) on differenced "
                       "tracks", description="Linear least squares of eq. (4) in (k_s, k_a, "
                       "k_g, k_g v_d, k_p) with the radii known (--set R_safe=... etc.).",
                       **common)
    _track_args(ls)
    ls.add_argument("--keep-switches", action="store_true",
                    help="keep samples whose differencing stencil straddles a switch of the "
                         "model (by default they are dropped)")
    ls.set_defaults(func=run_lstsq)

    g = fs.add_parser("gradient", help="multiple-shooting fit through the simulator (optax)",
                      description="Minimise the position error of short simulated segments "
                                  "over (k_s, k_a, k_g, k_p, v_d): Adam, then a "
                                  "Levenberg-Marquardt refinement.", **common)
    _track_args(g)
    g.add_argument("--steps", type=int, default=300, help="Adam steps (default 300)")
    g.add_argument("--lr", type=finite_float, default=0.05, help="peak learning rate (default 0.05)")
    g.add_argument("--segment", type=int, default=20,
                   help="samples per shooting segment (default 20)")
    g.add_argument("--substeps", type=int, default=4, help="model steps per sample (default 4)")
    g.add_argument("--integrator", choices=("euler", "rk4"), default="euler",
                   help="integrator of the simulated segments")
    g.add_argument("--polish", type=int, default=8,
                   help="Levenberg-Marquardt iterations after Adam (default 8)")
    g.add_argument("--fixed-initial", action="store_true",
                   help="start every segment from the observed state as is (default: the "
                        "segment-start states are fitted too)")
    g.add_argument("--relax-width", type=finite_float, default=0.0, metavar="W",
                   help="smooth relaxation: sigmoid cut-offs of width W m (default 0: exact)")
    g.add_argument("--init", choices=("paper", "lstsq"), default="paper",
                   help="initial guess: Table I gains (v_d = mean centroid velocity), or the "
                        "least-squares estimate")
    g.add_argument("--out", default=None, help="folder for loss_curve.csv and fit.json")
    g.set_defaults(func=run_gradient)

    sy = fs.add_parser("synthetic", parents=parents,
                       help="write synthetic tracks with known gains",
                       description="Egret-like centroid track (Section VII-A) or a simulated "
                                   "flock with a scripted pursuer (known, non-default gains).")
    sy.add_argument("--kind", choices=("egret", "flock"), default="flock",
                    help="egret: a centroid track (Section VII-A); flock: bird tracks")
    sy.add_argument("--out", required=True, help="output folder")
    sy.add_argument("--noise", type=finite_float, default=0.0, help="position noise sigma, m")
    sy.add_argument("--seed", type=seed_int, default=0, help="seed of the flock and the noise")
    sy.add_argument("--n", type=int, default=16, help="birds (flock)")
    sy.add_argument("--duration", type=finite_float, default=60.0, help="s (flock)")
    sy.add_argument("--no-pursuer", action="store_true", help="the pursuer never engages")
    sy.add_argument("--k-g", type=finite_float, default=math.log(2.0), help="egret k_g, 1/s")
    sy.add_argument("--force", action="store_true",
                    help="replace tracks already in --out (refused otherwise)")
    sy.set_defaults(func=run_synthetic)


def _no_method(p):
    raise UsageError("choose a method: step-response, lstsq, gradient or synthetic "
                     "(jaxflock fit --help)")


def _track_args(p):
    p.add_argument("tracks", help="bird tracks, CSV or Parquet (t, id, north, east, up [, v_north, "
                                  "v_east, v_up]; or t, id, x, y, z [, vx, vy, vz])")
    p.add_argument("--pursuer", default=None,
                   help="pursuer track, CSV or Parquet (t, north, east, up; or t, x, y, z)")
    p.add_argument("--graph", default="undirected", help="undirected, knn:K or sknn:K")
    p.add_argument("--smooth", type=int, default=None, metavar="W",
                   help="Savitzky-Golay window (odd, samples) before differencing; default: "
                        "none (5-point central differences)")
    p.add_argument("--order", type=int, default=3, help="Savitzky-Golay order (default 3)")
    p.add_argument("--velocities", action="store_true",
                   help="use the file's vx, vy, vz instead of differenced velocities")


def _no_sets(args, name):
    """Commands whose parameters are all options: any --set key is unknown to them."""
    sets = parse_sets(args.sets)
    if sets:
        raise UsageError(f"unknown key(s) for {name}: {', '.join(sorted(sets))} ({name} takes "
                         "no --set; see --help for its options)")


def _x64(args):
    import jax

    jax.config.update("jax_enable_x64", wants_x64(args))  # float64 unless --precision float32


def _radii(args):
    sets = parse_sets(args.sets)
    unknown = set(sets) - set(RADII)
    if unknown:
        raise UsageError(f"unknown key(s) for fit: {', '.join(sorted(unknown))} (known: "
                         f"{', '.join(RADII)})")
    r = {k: check_number(k, sets.get(k, PAPER_TABLE_I[k])) for k in RADII}
    if not (0 < r["R_safe"] < r["R_com"]) or not (0 < r["R_agg"] < r["R_fear"]):
        raise ParameterError(f"radii must satisfy 0 < R_safe < R_com and 0 < R_agg < R_fear, "
                             f"got {r}")
    if hasattr(args, "graph"):
        from jaxflock.params import parse_graph

        parse_graph(args.graph)
    return r


def _load(args):
    from jaxflock.identify.tracks import Smoothing, load_birds, load_point, resample_point

    birds = load_birds(args.tracks)
    dt = birds.uniform_dt(name=args.tracks)
    x_p = None
    if args.pursuer:
        x_p = resample_point(load_point(args.pursuer), birds.t, name=args.pursuer)
    sm = Smoothing(window=args.smooth, order=args.order).check(len(birds.t))
    if args.velocities and birds.v is None:
        raise UsageError(f"{args.tracks}: --velocities needs columns vx, vy, vz")
    return birds, dt, x_p, sm


def _guard(fn):
    def wrapped(args):
        from jaxflock.identify.tracks import TrackError

        try:
            return fn(args)
        except TrackError as exc:
            raise UsageError(str(exc)) from exc

    return wrapped


@_guard
def run_step_response(args):
    from jaxflock.identify.step_response import fit_step_response, is_egret_case, paper_egret
    from jaxflock.identify.tracks import load_point

    _no_sets(args, "fit step-response")
    track = load_point(args.track)
    res = fit_step_response(track, args.pursuer_distance, args.engaged_fraction, args.t_engage)
    if not res.identifiable:
        if not args.json:
            raise UsageError(f"{args.track}: {res.reason}")
        print(f"jaxflock fit step-response: {res.reason}", file=sys.stderr)
        emit(res.as_dict(), args)
        return 0
    if args.paper_egret or is_egret_case(res):
        res.paper = paper_egret(res)
        e = res.paper
        print(f"jaxflock fit: egret case (Section VII-A): paper k_g {e['k_g']:g}, ||F_p|| "
              f"{e['F_p_norm']:g}, k_p {e['k_p']:g}, k_p/k_g {e['k_p_over_k_g']:g}; this fit k_g "
              f"{res.k_g:.3g}. {e['note']}", file=sys.stderr)
    emit(res.as_dict(), args)
    return 0


@_guard
def run_lstsq(args):
    from jaxflock.identify.lstsq import check_spacing, fit_lstsq_arrays

    r = _radii(args)
    birds, dt, x_p, sm = _load(args)
    check_spacing(birds.x, r["R_safe"], ids=birds.ids, t=birds.t, name=args.tracks)
    res = fit_lstsq_arrays(birds.x, dt, x_p=x_p, smoothing=sm, R_safe=r["R_safe"],
                           R_com=r["R_com"], R_fear=r["R_fear"], graph=args.graph,
                           drop_switches=not args.keep_switches,
                           v=birds.v if args.velocities else None)
    for m in res.messages:
        print(f"jaxflock fit lstsq: {m}", file=sys.stderr)
    out = res.as_dict()
    out.update(n_birds=birds.n, samples=int(len(birds.t)), dt_s=dt, radii=r)
    emit(out, args)
    return 0


def _check_gradient_args(args, need: int) -> None:
    """The gradient fit's own options (UsageError naming the first bad one); ``need``: the least
    samples per segment."""
    if args.steps < 0 or args.segment < 1 or args.substeps < 1 or args.polish < 0:
        raise UsageError("--steps, --polish must be >= 0 and --segment, --substeps >= 1")
    if not (args.lr > 0 and math.isfinite(args.lr)):
        raise UsageError(f"--lr must be > 0, got {args.lr}")
    if not math.isfinite(args.relax_width) or args.relax_width < 0 or (
            args.relax_width > 0 and args.graph != "undirected"):
        raise UsageError("--relax-width must be a finite number >= 0 and needs --graph "
                         f"undirected, got {args.relax_width}")
    if args.segment < need:
        raise UsageError(
            f"--segment {args.segment} is too short: the model needs >= {need} samples per "
            "segment (each segment fits 6n start positions and velocities against 3n "
            "positions per sample; with K <= 2 the starts absorb the data and the gains are "
            "not identified; --fixed-initial needs >= 1)")
    check_cap("steps", args.steps, "--steps")
    check_cap("steps", args.polish, "--polish")


@_guard
def run_gradient(args):
    _x64(args)
    import jax
    import numpy as np
    from jaxflock.identify import gradient as G
    from jaxflock.identify.lstsq import check_spacing, engaged_samples, fit_lstsq_arrays
    from jaxflock.identify.tracks import derivatives
    _check_gradient_args(args, G.min_segment(not args.fixed_initial))
    if args.out is not None:
        check_out_dir(args.out)
    r = _radii(args)
    birds, dt, x_p, sm = _load(args)
    check_spacing(birds.x, r["R_safe"], ids=birds.ids, t=birds.t, name=args.tracks)
    check_run("fit gradient", steps=args.segment * args.substeps,
              # the Jacobians: every segment at once, 7 + 6n tangent directions each (a
              # tangent carries a few (n, n) arrays; the primal's distances are shared)
              bytes_=estimate_run_bytes(birds.n, lanes=max(len(birds.t) // args.segment, 1)
                                        * (7 + 6 * birds.n), records=len(birds.t),
                                        pair_temporaries=4))
    radii = tuple(r[k] for k in RADII)
    data = G.make_shooting_data(birds.x, dt, x_p=x_p, segment=args.segment, smoothing=sm,
                                radii=radii, v=birds.v if args.velocities else None)
    xs, vs, _, _ = derivatives(birds.x, dt, sm)
    n_eng = 0
    if x_p is not None:
        xps, vps, _, _ = derivatives(x_p, dt, sm)
        n_eng = int(engaged_samples(xs, vs, xps, vps, r["R_fear"]).sum())
    v_cg = np.mean(vs, axis=(0, 1))
    if args.init == "lstsq":
        ls = fit_lstsq_arrays(birds.x, dt, x_p=x_p, smoothing=sm, R_safe=r["R_safe"],
                              R_com=r["R_com"], R_fear=r["R_fear"], graph=args.graph)
        g0 = [ls.k_s, ls.k_a, ls.k_g, ls.k_p]
        defaults = [PAPER_TABLE_I[k] for k in ("k_s", "k_a", "k_g", "k_p")]
        g0 = [d if (v is None or not v > 0) else v for v, d in zip(g0, defaults)]
        phi0 = G.from_params(*g0, ls.v_d if ls.v_d is not None else v_cg)
    else:
        phi0 = G.from_params(PAPER_TABLE_I["k_s"], PAPER_TABLE_I["k_a"], PAPER_TABLE_I["k_g"],
                             PAPER_TABLE_I["k_p"], v_cg)
    cfg = G.GradientConfig(dt=dt, steps=args.steps, lr=args.lr, substeps=args.substeps,
                           integrator=args.integrator, graph=args.graph,
                           relax_width=args.relax_width, polish=args.polish,
                           free_initial=not args.fixed_initial)
    print(f"jaxflock fit gradient: {birds.n} birds, {len(birds.t)} samples, "
          f"{data.x0.shape[0]} segments of {args.segment}; compiling...", file=sys.stderr)
    res = G.fit_jit(jax.numpy.asarray(phi0), data, cfg)
    jax.block_until_ready(res)
    phi = np.asarray(res.phi)
    se = np.asarray(res.stderr).astype(object)
    gains = np.exp(phi[:4])
    messages = []
    singular = G.singular_parameters(res.fisher)
    scale = max(float(np.abs(birds.x).max()), 1.0)
    roundoff = float(res.loss) <= (1e-10 * scale) ** 2
    if roundoff:
        messages.append(f"loss {float(res.loss):.3g} m^2 is at round-off level: the model "
                        "interpolates the data (noise-free tracks from this very model, or more "
                        "free values than the data constrain); standard errors are undefined")
        singular[:] = True
    if singular.any() and not roundoff:
        messages.append("covariance singular for " + ", ".join(
            n for n, s_ in zip(G.PARAM_NAMES, singular) if s_) + ": no standard error")
    se = [None if singular[i] or not math.isfinite(float(se[i])) else float(se[i])
          for i in range(7)]
    k_p_ok = n_eng >= 6
    if not k_p_ok:
        messages.append("k_p not identifiable: no pursuer track given" if x_p is None else
                        "k_p not identifiable: the pursuer never engaged the flock (fewer "
                        "than 6 samples with ||r_pi|| < R_fear and r_pi.rdot_pi < 0)")
    single = birds.n < 2
    out = dict(
        k_s=None if single else float(gains[0]), k_a=None if single else float(gains[1]),
        k_g=float(gains[2]), k_p=float(gains[3]) if k_p_ok else None,
        v_d=phi[4:7].tolist(), loss=float(res.loss),
        stderr=dict(k_s=None if single else se[0], k_a=None if single else se[1],
                    k_g=se[2], k_p=se[3] if k_p_ok else None, v_d=se[4:7]),
        loss_at_roundoff=roundoff,
        k_p_identifiable=k_p_ok, engaged_samples=n_eng, loss_initial=float(res.loss_curve[0])
        if args.steps else None, loss_after_adam=float(res.loss_curve[-1]) if args.steps
        else None, rms_position_error_m=float(np.sqrt(res.loss)), segments=int(data.x0.shape[0]),
        n_birds=birds.n, samples=int(len(birds.t)), dt_s=dt, radii=r, messages=messages,
        config=dict(steps=args.steps, lr=args.lr, segment=args.segment,
                    substeps=args.substeps, integrator=args.integrator, polish=args.polish,
                    free_initial=not args.fixed_initial, relax_width=args.relax_width,
                    init=args.init, smooth=args.smooth),
    )
    diverged = not (math.isfinite(float(res.loss)) and np.all(np.isfinite(phi))
                    and np.all(np.isfinite(gains)))
    out["diverged"] = bool(diverged)
    if diverged:
        reason = (f"the optimisation diverged (loss {float(res.loss):.3g} m^2, gains not "
                  "finite): no fit; try a smaller --lr, fewer --steps or --init lstsq")
        if not args.json:
            raise UsageError(f"{args.tracks}: {reason}")
        messages.insert(0, reason)
        for k in ("k_s", "k_a", "k_g", "k_p"):
            out[k] = None
        out["v_d"] = [None, None, None]
    for m in messages:
        print(f"jaxflock fit gradient: {m}", file=sys.stderr)
    if args.out is not None:
        _write_gradient_outputs(args.out, res.loss_curve, out)
    emit(out, args)
    return 0


def _write_gradient_outputs(folder: str, loss_curve, out: dict) -> None:
    """The gradient fit's loss curve (CSV) and result (fit.json) in ``folder``; ``out`` gains
    the curve's path."""
    import numpy as np

    os.makedirs(folder, exist_ok=True)
    curve = os.path.join(folder, "loss_curve.csv")
    atomic_write(curve, lambda tmp: np.savetxt(
        tmp, np.column_stack([np.arange(len(loss_curve)), np.asarray(loss_curve)]),
        delimiter=",", header="step,loss_m2", comments=""))
    out["loss_curve"] = curve
    write_json(os.path.join(folder, "fit.json"), out, indent=2)


def _write_csv(path, df):
    atomic_write(path, lambda tmp: df.to_csv(tmp, index=False))


@_guard
def run_synthetic(args):
    import numpy as np

    from jaxflock.identify import synthetic
    from jaxflock.identify.tracks import birds_to_frame, point_to_frame

    _no_sets(args, "fit synthetic")
    if not (math.isfinite(args.noise) and args.noise >= 0):
        raise UsageError(f"--noise must be a finite number >= 0, got {args.noise}")
    check_out_dir(args.out)
    names = ["cg.csv"] if args.kind == "egret" else ["tracks.csv", "pursuer.csv"]
    there = [n for n in names if os.path.exists(os.path.join(args.out, n))]
    if there and not args.force:
        raise UsageError(f"{args.out} already holds {', '.join(there)} (the fits' input "
                         "files); use another --out, or --force to replace them")
    if args.kind == "flock":
        if args.n < 1 or not args.duration > 1:
            raise UsageError("--n must be >= 1 and --duration > 1 s")
        steps = args.duration / 0.01  # flock_tracks: 10 fine steps per 0.1 s sample
        check_run("fit synthetic", steps=steps)
        check_run("fit synthetic", steps=steps,
                  bytes_=estimate_run_bytes(args.n,
                                            records=int(min(args.duration / 0.1, 1e15)) + 1))
    os.makedirs(args.out, exist_ok=True)
    if args.kind == "egret":
        if not args.k_g > 0:
            raise UsageError(f"--k-g must be > 0, got {args.k_g}")
        t, x = synthetic.egret_cg_track(k_g=args.k_g, noise=args.noise, seed=args.seed)
        path = os.path.join(args.out, "cg.csv")
        _write_csv(path, point_to_frame(t, x))
        truth = dict(k_g=args.k_g, v_d=list(synthetic.EGRET["v_d"]),
                     v_par=list(synthetic.EGRET["v_par"]), t_engage=synthetic.EGRET["t_engage"])
        emit(dict(files=[path], truth=truth), args)
        return 0
    _x64(args)
    if args.n < 1 or not args.duration > 1:
        raise UsageError("--n must be >= 1 and --duration > 1 s")
    f = synthetic.flock_tracks(seed=args.seed, n=args.n, duration=args.duration,
                               pursuer=not args.no_pursuer)
    x = synthetic.add_noise(f.x, args.noise, args.seed + 1) if args.noise else f.x
    xp = synthetic.add_noise(f.x_p, args.noise, args.seed + 2) if args.noise else f.x_p

    birds = os.path.join(args.out, "tracks.csv")
    purs = os.path.join(args.out, "pursuer.csv")
    _write_csv(birds, birds_to_frame(f.t, x))
    _write_csv(purs, point_to_frame(f.t, xp))
    p = f.params
    truth = dict(k_s=float(p.k_s), k_a=float(p.k_a), k_g=float(p.k_g), k_p=float(p.k_p),
                 v_d=np.asarray(p.v_d).tolist(), R_safe=float(p.R_safe), R_com=float(p.R_com),
                 R_fear=float(p.R_fear), engaged_samples=int(f.engaged.sum()))
    emit(dict(files=[birds, purs], truth=truth), args)
    return 0
