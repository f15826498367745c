"""``jaxflock analyse law|theorem2|remark1|ratios|region|policies|robustness RESULTS``: the analyses of
``jaxflock.analysis`` on a sweep's results, the same numbers ``jaxflock report`` prints;
``jaxflock analyse behaviour POLICY...``: what each pursuer policy does (its own runs).

Each prints one JSON object with --json (the CLI's encoder), else readable lines; bad input
(a missing file or column, NaN data, a bad option) is one line on stderr and exit code 2.
"""
from __future__ import annotations

import json
import math
import os
import sys

from jaxflock.analysis import (behaviour, common, law, policies, ratios, region, remark1,
                               robustness, summary, theorem2)
from jaxflock.commands._shared import (UsageError, emit, fmt_value, seed_list, seeds_arg,
                                       wants_x64)
from jaxflock.fsio import write_json
from jaxflock.validate import check_cap, check_out_dir

_BOOT = dict(type=int, help="bootstrap resamples of the intervals (0: none)")


def register(sub, parents):
    p = sub.add_parser(
        "analyse", help="analyse a sweep's results (a summary, the law, Theorem 2, ...)",
        description="Turn a sweep's results.parquet into the laws and checks of the paper: "
                    "law (D_p,min(n) with bootstrap intervals), theorem2 (eq. 20 against the "
                    "simulated D_p,min), remark1 (elasticity of D_p,min in n), ratios (the "
                    "Figs. 16-18 herding-distance ratios on several neighbour graphs), region "
                    "(the success region of a two-parameter sweep), robustness (success rates "
                    "of each policy against model, belief, noise and wind), summary (success "
                    "rates, medians and counts of any sweep, by any columns).")
    kinds = p.add_subparsers(dest="analysis", metavar="ANALYSIS", required=True,
                             parser_class=type(p))

    a = kinds.add_parser("law", parents=parents, help="the D_p,min(n) law with intervals",
                         description=law.__doc__.split("\n\n")[0])
    a.add_argument("results", help="a dpmin sweep's results.parquet (or .csv): n, dpmin_m")
    a.add_argument("--model", default="both", choices=law.MODELS + ("both",),
                   help="law to fit: hinge (constant, then linear), paper (max(c0, k n)) or both")
    a.add_argument("--bootstrap", default=1000, **_BOOT)
    a.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    a.add_argument("--x", default="n", help="flock-size column")
    a.add_argument("--y", default="dpmin_m", help="D_p,min column")
    a.add_argument("--drop-nan", action="store_true", help="leave out non-finite rows")
    a.add_argument("--plot", default=None, help="write the law's figure to this PNG")
    a.add_argument("--out", default=None,
                   help="folder for dpmin_law.png, dpmin_by_n.csv/.md and law.json")
    a.set_defaults(func=run_law)

    a = kinds.add_parser("theorem2", parents=parents, help="eq. (20) against the simulation",
                         description=theorem2.__doc__.split("\n\n")[0])
    a.add_argument("results", help="a dpmin sweep's results.parquet (or .csv)")
    a.add_argument("--out", default=None, help="folder for theorem2.png/.json/_groups.*")
    a.add_argument("--bootstrap", default=2000, **_BOOT)
    a.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    a.add_argument("--k-g", type=float, default=None,
                   help="k_g (1/s) when the results have no k_g column (default: Table I)")
    a.set_defaults(func=run_theorem2)

    a = kinds.add_parser("remark1", parents=parents, help="Remark 1: D_p,min against n",
                         description=remark1.__doc__.split("\n\n")[0])
    a.add_argument("results", help="a dpmin sweep's results.parquet (or .csv): n, dpmin_m")
    a.add_argument("--split", default="auto", help="auto (the hinge fit's n*), paper or a number")
    a.add_argument("--bootstrap", default=2000, **_BOOT)
    a.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    a.add_argument("--drop-nan", action="store_true", help="leave out non-finite rows")
    a.add_argument("--plot", default=None, help="write the figure to this PNG")
    a.set_defaults(func=run_remark1)

    a = kinds.add_parser("ratios", parents=parents, help="the Figs. 16-18 ratios by graph",
                         description=ratios.__doc__.split("\n\n")[0] + " RESULTS: the JSON of "
                         "an earlier run (--out) to summarise again; without it the study runs.")
    a.add_argument("results", nargs="?", default=None,
                   help="JSON written by an earlier `analyse ratios --out` (optional)")
    a.add_argument("--graphs", nargs="+", default=list(ratios.GRAPHS),
                   help="neighbour graphs to herd on: undirected, knn:K, sknn:K")
    a.add_argument("--seeds", nargs="+", type=seeds_arg, default=[3], metavar="SEEDS",
                   help="a count N (seeds 0..N-1) or a list, 3,7,11 (or 3 7 11)")
    a.add_argument("--fig18-angle", type=float, default=None,
                   help="Fig. 18 line angle, deg (90: in file, the preset; 0: abreast)")
    a.add_argument("--out", help="write the result as JSON to this file")
    a.add_argument("--plot", help="write the figure to this PNG")
    a.add_argument("--float32", action="store_true",
                   help="run in float32 (the same as --precision float32; default float64)")
    a.set_defaults(func=run_ratios)

    a = kinds.add_parser("region", parents=parents, help="the success region of a 2-D sweep",
                         description=region.__doc__.split("\n\n")[0])
    a.add_argument("results", help="a simulate-mode sweep's folder or its results.parquet")
    a.add_argument("--x", default="k_p", help="the first swept parameter")
    a.add_argument("--y", default="R_agg", help="the second swept parameter")
    a.add_argument("--plot", help="write the heat maps to this PNG")
    a.set_defaults(func=run_region)

    a = kinds.add_parser("policies", parents=parents,
                         help="D_p,min per pursuer policy and count",
                         description=policies.__doc__.split("\n\n")[0])
    a.add_argument("results", nargs="+",
                   help="dpmin sweep folders (results.parquet + manifest.json), one per "
                        "(policy, k), or one policy_study.csv written by --out")
    a.add_argument("--out", default=None,
                   help="folder for policy_study.csv, policies.json/.png, policies_*.md")
    a.add_argument("--bootstrap", default=2000, **_BOOT)
    a.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    a.add_argument("--success", nargs="+", default=None, metavar="DIR",
                   help="simulate-mode sweeps over start_distance "
                        "(sweeps/policies/success_vs_start.toml): successes per start distance")
    a.set_defaults(func=run_policies)

    a = kinds.add_parser("robustness", parents=parents,
                         help="the robustness study: success rates per policy and axis",
                         description=robustness.__doc__.split("\n\n")[0])
    a.add_argument("results", help="folder of sweep outputs (DIR/NAME/manifest.json + "
                                   "results.parquet), e.g. out/robustness")
    a.add_argument("--out", default=None,
                   help="folder for robustness.csv/.md/.json and one figure per axis "
                        "(default: RESULTS)")
    a.add_argument("--dpmin", default=None, metavar="DIR",
                   help="folder of the study's dpmin sweep outputs (sweeps/robustness_dpmin/)")
    a.set_defaults(func=run_robustness)

    _add_summary(kinds, parents)
    _add_behaviour(kinds, parents)


def _add_summary(kinds, parents):
    """``analyse summary``: any sweep's success rates, medians and counts."""
    a = kinds.add_parser("summary", parents=parents,
                         help="success rates, medians and counts of any sweep, by any columns",
                         description=summary.__doc__.split("\n\n")[0])
    a.add_argument("results", help="a sweep's output folder, or its results.parquet (or .csv)")
    a.add_argument("--by", type=_columns_arg, default=None, metavar="COL,...",
                   help="columns to group by (default: the sweep's swept keys, at most 2)")
    a.add_argument("--metric", type=_columns_arg, default=None, metavar="COL,...",
                   help="numeric columns to take medians of (default: those of "
                        f"{', '.join(summary.DEFAULT_METRICS)} the results have)")
    a.add_argument("--bootstrap", default=1000, **_BOOT)
    a.add_argument("--seed", type=int, default=0, help="seed of the resampling")
    a.add_argument("--level", type=float, default=0.95, help="level of the intervals")
    a.add_argument("--format", choices=("md", "csv"), default="md",
                   help="table printed on stdout (--json prints the JSON object instead)")
    a.add_argument("--out", default=None,
                   help="folder for summary.md, summary.csv, summary.json and summary.png")
    a.add_argument("--plot", default=None, help="write the figure to this PNG")
    a.set_defaults(func=run_summary)


def _add_behaviour(kinds, parents):
    """``analyse behaviour``: what each pursuer policy does, on its own runs."""
    a = kinds.add_parser("behaviour", parents=parents,
                         help="what policies do: where they push from, how long, how often",
                         description=behaviour.__doc__.split("\n\n")[0])
    a.add_argument("policies", nargs="+", metavar="POLICY",
                   help="registered policy names (mwaypoint, hold, drive) or trained policy "
                        "folders, run on the same scenarios")
    a.add_argument("--preset", default="paper-fig17", help="named scenario (jaxflock.presets)")
    a.add_argument("--start", type=float, required=True, help="start distance, m")
    a.add_argument("--n", type=int, default=None, help="number of birds (default: the preset's)")
    a.add_argument("--seeds", type=seeds_arg, default=4, metavar="K|S1,S2,...",
                   help="seeds: a count K (seeds S..S+K-1, S = --seed0) or a list 3,7,11")
    a.add_argument("--seed0", type=int, default=1000, help="first seed S")
    a.add_argument("--stride", type=int, default=40,
                   help="steps between records (a multiple of the block, 40)")
    a.add_argument("--out", default=None, help="folder for behaviour.json/.md/.png")
    a.set_defaults(func=run_behaviour)


def _columns_arg(text: str) -> list[str]:
    """``"n,start_distance"`` -> ``["n", "start_distance"]`` (``""``: no columns)."""
    return [c.strip() for c in text.split(",") if c.strip()]


def run_summary(args):
    _check(args)
    if not 0 < args.level < 1:
        raise UsageError(f"--level must be in (0, 1), got {args.level}")
    if args.out:
        check_out_dir(args.out, "--out")
    _check_out_file(args.plot, "--plot")
    df = summary.load(args.results)
    out = summary.summarise(df, by=args.by, metrics=args.metric, B=args.bootstrap,
                            seed=args.seed, level=args.level)
    out["results"] = args.results
    if args.out:
        out["files"] = summary.write_outputs(out, args.out)
    if args.plot:
        import matplotlib.pyplot as plt

        fig = summary.plot_summary(out)
        fig.savefig(args.plot, dpi=120)
        plt.close(fig)
        out["figure"] = args.plot
    if args.json:
        emit(out, args)
        return 0
    if args.format == "csv":
        sys.stdout.write(summary.to_frame(out).to_csv(index=False))
    else:
        print(summary.markdown(out))
    files = list((out.get("files") or {}).values()) + ([args.plot] if args.plot else [])
    for path in files:
        print(f"wrote {path}", file=sys.stderr if args.format == "csv" else sys.stdout)
    return 0


def _check(args) -> None:
    if args.sets:
        raise UsageError("analyse takes no --set")
    if getattr(args, "bootstrap", 0) < 0:
        raise UsageError(f"--bootstrap must be >= 0, got {args.bootstrap}")
    check_cap("bootstrap", getattr(args, "bootstrap", 0), "--bootstrap")
    seed = getattr(args, "seed", 0)
    if not 0 <= seed < 2**31:
        raise UsageError(f"--seed must be an integer in [0, 2^31), got {seed}")


def _note(name: str, notes) -> None:
    for note in notes:
        print(f"analyse {name}: {note}", file=sys.stderr)


def run_law(args):
    _check(args)
    out = law.law_from_table(args.results, args.model, args.bootstrap, args.seed, args.drop_nan,
                             args.x, args.y)
    out["notes"] += law.edge_notes(out)
    _note("law", out["notes"])
    if args.plot or args.out:
        n, d, _ = law.load_rows(args.results, args.x, args.y, args.drop_nan)
    if args.plot:
        out["figure"] = law.plot_law(n, d, out["fits"], args.plot, x=args.x, y=args.y)
    if args.out:
        os.makedirs(args.out, exist_ok=True)
        dpmin = (args.x, args.y) == ("n", "dpmin_m")
        fig = law.plot_law(n, d, out["fits"], os.path.join(
            args.out, "dpmin_law.png" if dpmin else f"law_{args.y}.png"), x=args.x, y=args.y)
        out["files"] = dict(figure=fig, json=os.path.join(args.out, "law.json"))
        if dpmin:  # the per-size table of D_p,min (medians, quartiles, eq. 20)
            table = law.dpmin_table(common.read_table(args.results))
            files = law.write_by_n(table, args.out, out["fits"].get("hinge"))
            out["files"].update(by_n_csv=files[0], by_n_md=files[1])
        write_json(out["files"]["json"], out)
    if args.json:
        emit(out, args)
        return 0
    for name, fit in out["fits"].items():
        ci = {k: f" [{fmt_value(v)}]" if v else "" for k, v in (fit.get("ci") or {}).items()}
        print(f"{name}: c0 = {fit['c0_m']:.4g} m{ci.get('c0_m', '')}, slope = "
              f"{fit['slope_m_per_bird']:.4g} m/bird{ci.get('slope_m_per_bird', '')}, n* = "
              f"{fit['n_star']:.4g}{ci.get('n_star', '')}, rmse = {fit['rmse_m']:.4g} m")
    if (args.x, args.y) == ("n", "dpmin_m"):  # the paper's law is one of D_p,min against n
        print(f"paper: c0 = {law.PAPER['c0_m']:g} m, slope = {law.PAPER['slope_m_per_bird']:g} "
              f"m/bird, n* = {law.PAPER['n_star']:.2f}")
    for path in (out.get("files") or {}).values():
        print(f"wrote {path}")
    return 0


def run_theorem2(args):
    _check(args)
    if args.k_g is not None and not args.k_g > 0:
        raise UsageError(f"--k-g must be > 0, got {args.k_g}")
    out = theorem2.check_table(args.results, k_g=args.k_g, B=args.bootstrap, seed=args.seed)
    _note("theorem2", out["notes"])
    if args.out:
        out["files"] = theorem2.write_outputs(out, args.out)
    body = {k: v for k, v in out.items() if k != "table"}
    if args.json:
        emit(body, args)
        return 0
    for line in out["findings"]:
        print(line)
    if args.out:
        print(f"wrote {', '.join(out['files'].values())}")
    return 0


def run_remark1(args):
    _check(args)
    out = remark1.remark1_table(args.results, remark1.split_arg(args.split), args.bootstrap,
                                args.seed, args.drop_nan)
    _note("remark1", out["notes"])
    if args.plot:
        out["figure"] = remark1.plot_remark1(out, args.plot)
    if args.json:
        emit({k: v for k, v in out.items() if k != "data"}, args)
        return 0
    for line in out["findings"]:
        print(line)
    return 0


def _check_out_file(path: str | None, flag: str) -> None:
    """A file to be written after a long run: not a folder, and its folder exists or can be
    created and is writable (``validate.check_out_dir``), checked before the run."""
    if path is None:
        return
    if not path or os.path.isdir(path):
        raise UsageError(f"{flag} must be a file name, got {path!r}")
    check_out_dir(os.path.dirname(os.path.abspath(path)), flag)


def run_ratios(args):
    _check(args)
    check_cap("seeds", len(args.seeds), "--seeds")
    for s_ in args.seeds:
        if not 0 <= s_ < 2**31:
            raise UsageError(f"--seeds must be integers in [0, 2^31), got {s_}")
    _check_out_file(args.out, "--out")  # before the minutes-long study, not after it
    _check_out_file(args.plot, "--plot")
    if args.results is not None:
        if not os.path.isfile(args.results):
            raise FileNotFoundError(2, "no such file", args.results)
        try:
            with open(args.results) as fh:
                out = json.load(fh)
            out["graphs"], out["rows"], out["paper"]  # noqa: B018 - the keys the study writes
        except (ValueError, KeyError, TypeError) as exc:
            raise common.AnalysisError(f"{args.results} is not the JSON of `analyse ratios "
                                       f"--out` ({type(exc).__name__}: {exc})") from None
    else:
        if not args.float32 and wants_x64(args):
            import jax

            jax.config.update("jax_enable_x64", True)
        out = ratios.study(args.graphs, _ratio_seeds(args.seeds), fig18_angle_deg=args.fig18_angle,
                           progress=lambda s: print(s, file=sys.stderr, flush=True))
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        write_json(args.out, out)
    if args.plot:
        ratios.plot_study(out, args.plot)
    if args.json:
        emit(out, args)
    else:
        print(ratios.markdown_table(out))
    return 0


def _ratio_seeds(values) -> list[int]:
    """``--seeds`` of ratios: one value is a count or a list (``seeds_arg``); several values
    (``--seeds 3 7 11``) are the seeds themselves."""
    if len(values) == 1:
        if not isinstance(values[0], list):
            check_cap("seeds", values[0], "--seeds")
        return seed_list(values[0])
    seeds = []
    for v in values:
        seeds += v if isinstance(v, list) else [v]
    if len(set(seeds)) != len(seeds):
        raise UsageError(f"--seeds must not repeat, got {seeds}")
    return seeds


def run_region(args):
    _check(args)
    out = region.success_region(summary.load(args.results), args.x, args.y)
    _note("region", out.get("notes", []))
    if args.plot:
        out["figure"] = region.plot_success_region(out, args.plot)
    if args.json:
        emit(out, args)
    else:
        print("\n".join(region.text_table(out, args.x, args.y)))
    return 0


def run_policies(args):
    _check(args)
    if args.out:
        check_out_dir(args.out, "--out")
    table = None
    if len(args.results) == 1 and args.results[0].endswith(".csv"):
        table = common.read_table(args.results[0])
        folders = None
    else:
        for f in args.results:
            if not os.path.isdir(f):
                raise FileNotFoundError(2, "not a sweep folder", f)
        folders = args.results
    out = policies.analyse(folders, table=table, B=args.bootstrap, seed=args.seed, out=args.out)
    if args.success:
        for f in args.success:
            if not os.path.isdir(f):
                raise FileNotFoundError(2, "not a sweep folder", f)
        out["success_vs_start"] = policies.success_vs_start(args.success)
        if args.out:
            from jaxflock.fsio import atomic_write_text

            atomic_write_text(os.path.join(args.out, "policies_success_vs_start.md"),
                              policies.success_markdown(out["success_vs_start"]) + "\n")
            write_json(os.path.join(args.out, "policies_success_vs_start.json"),
                       out["success_vs_start"], indent=1)
    if args.json:
        emit(out, args)
        return 0
    print(policies.summary_markdown(out["summary"]))
    if out["pursuer_value"]:
        print()
        print(policies.value_markdown(out["pursuer_value"]))
    for v in out["versus_mwaypoint"]:
        print(f"{v['policy']} / mwaypoint at R_min {v['R_min']:g} m, n = {v['n']}: "
              f"{common.fmt_ci(v['ratio'], v['ratio_ci'], 3)} ({v['seeds']} seeds)")
    if args.success:
        print()
        print(policies.success_markdown(out["success_vs_start"]))
        for w in out["success_vs_start"]["windows"]:
            if w["fails_again_at_m"]:
                print(f"{w['policy']} k={w['n_pursuers']} at {w['R_min']:g} m: succeeds from "
                      f"{w['first_all_success_m']:g} m, fails again at "
                      f"{', '.join(f'{x:g}' for x in w['fails_again_at_m'])} m")
    for t in out["theorem2_by_k"]:
        print(f"eq. (20) / simulated, {t['policy']} k = {t['n_pursuers']}, R_min "
              f"{t['R_min']:g} m: {common.fmt_ci(t['ratio_median'], t['ratio_ci'])} "
              f"(lag-corrected {common.fmt_ci(t['lag_corrected_median'], t['lag_corrected_ci'])}"
              f", {t['rows']} rows)")
    if args.out:
        print(f"wrote {args.out}/policy_study.csv, policies.json, policies.png")


def run_robustness(args):
    _check(args)
    if not os.path.isdir(args.results):
        raise FileNotFoundError(2, "no such folder", args.results)
    out_dir = args.out or args.results
    check_out_dir(out_dir, "--out")
    if args.dpmin is not None and not os.path.isdir(args.dpmin):
        raise FileNotFoundError(2, "no such folder", args.dpmin)
    out = robustness.write(args.results, out_dir, args.dpmin)
    if args.json:
        emit({k: v for k, v in out.items() if k != "rows"}, args)
        return 0
    print(robustness.markdown(out["rows"]))
    for pol, g in out["per_policy"].items():
        worst = ", ".join(f"{a} {w['rate']:.2f} at {w['at']}" for a, w in g["worst"].items())
        mult = (f" = {g['start_multiple']:.2f}x its D_p,min {g['dpmin_nominal_m']:.0f} m"
                if math.isfinite(g["start_multiple"]) else "")
        print(f"{pol}: from {g['start_m']:.0f} m{mult}, nominal {g['nominal']:.2f} "
              f"(worst: {worst}); breaks at: {'; '.join(g['breaks']) or 'none'}")
    eq = out["equal_margins"]
    print(f"{out['rollouts']} rollouts; start multiples "
          + ("unknown (no --dpmin)" if eq is None else "equal within 5 %" if eq else
             "NOT equal: compare each policy with itself only"))
    if "dpmin" in out:
        print(robustness.dpmin_markdown(out["dpmin"]))
        print(robustness.policies_markdown(out["per_policy"]))
    return 0


def run_behaviour(args):
    from jaxflock import presets
    from jaxflock.commands._shared import parse_sets

    if args.preset not in presets.names():
        raise UsageError(f"unknown preset {args.preset!r}; choose from {', '.join(presets.names())}")
    if not args.start > 0:
        raise UsageError(f"--start must be > 0 m, got {args.start}")
    count = len(args.seeds) if isinstance(args.seeds, list) else args.seeds
    if (args.n is not None and args.n < 2) or args.stride < 1:
        raise UsageError("need --n >= 2, --stride >= 1")
    check_cap("seeds", count, "--seeds")
    if not (math.isfinite(args.start) and (isinstance(args.seeds, list)
                                           or 0 <= args.seed0 < 2**31 - count)):
        raise UsageError(f"need a finite --start and seeds --seed0 .. --seed0 + --seeds - 1 in "
                         f"[0, 2^31), got --start {args.start}, --seed0 {args.seed0}")
    for pol in args.policies:  # every policy (a name or a trained policy's folder) first
        from jaxflock.herding.policies.store import resolve_policy

        resolve_policy(pol)
    if args.out:
        check_out_dir(args.out, "--out")
    sets = parse_sets(args.sets)
    for k in ("seed", "start_distance", "policy", "stride"):
        if k in sets:
            raise UsageError(f"--set {k}: behaviour sets it itself (use --seed0, --start, POLICY, "
                             "--stride)")
    res = behaviour.run(args.policies, args.preset, args.start, seed_list(args.seeds, args.seed0),
                        args.seed0, args.n,
                        args.stride, sets,
                        progress=lambda p, s: print(f"analyse behaviour: {p} seed {s} done",
                                                    file=sys.stderr))
    body = {p: dict(median=r["median"], runs=r["runs"], R_min=r["R_min"]) for p, r in res.items()}
    from jaxflock.herding.policies.store import describe

    body = dict(preset=args.preset, start_distance_m=args.start, n=args.n,
                seeds=len(seed_list(args.seeds, args.seed0)),
                seed_list=seed_list(args.seeds, args.seed0), seed0=args.seed0, policies=body,
                policy_folders={p: d for p in args.policies if (d := describe(p))})
    if args.out:
        from jaxflock.fsio import atomic_write_text

        os.makedirs(args.out, exist_ok=True)
        write_json(os.path.join(args.out, "behaviour.json"), body, indent=1)
        atomic_write_text(os.path.join(args.out, "behaviour.md"), behaviour.markdown(res) + "\n")
        behaviour.figure(res, os.path.join(args.out, "behaviour.png"),
                         title=f"{args.preset}, start {args.start:g} m, seed "
                               f"{seed_list(args.seeds, args.seed0)[0]}")
    if args.json:
        emit(body, args)
        return 0
    print(behaviour.markdown(res))
    if args.out:
        print(f"wrote {args.out}/behaviour.json, behaviour.md, behaviour.png")
    return 0
