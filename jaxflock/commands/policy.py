"""``jaxflock policy train SPEC.toml --out DIR``, ``jaxflock policy eval DIR --preset NAME`` or
``--protocol NAME``, and ``jaxflock policy compare DIR... --protocol NAME`` (herding policies
optimised on the batch simulator, and their evaluation)."""
from __future__ import annotations

import os
import sys

from jaxflock.commands._shared import UsageError, emit, parse_sets, seed_list, seeds_arg
from jaxflock.catalog import PROTOCOL_NAMES
from jaxflock.validate import finite_float, seed_int


def register(sub, parents):
    p = sub.add_parser("policy", help="train / evaluate an optimised pursuer policy",
                       description="Evolution-strategy training of a pursuer policy on the "
                                   "batch simulator and its evaluation against m-waypoint.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    t = verbs.add_parser("train", parents=parents, help="train a policy from a spec (TOML)",
                         description="Train (or resume) a param / mlp / mwaypoint policy with "
                                     "OpenAI-ES or CMA-ES (es.method); checkpoints "
                                     "DIR/ckpt.npz every generation; rerun the same "
                                     "command to resume after a kill.")
    t.add_argument("spec", help="training spec (TOML: [policy] [es] [scenarios] [fitness])")
    t.add_argument("--out", required=True, help="output folder (the trained policy's folder)")
    t.set_defaults(func=run_train)
    e = verbs.add_parser("eval", parents=parents, help="D_p,min of a policy vs m-waypoint",
                         description="D_p,min (the dpmin search) of the policy and of mwaypoint "
                                     "on seeds S..S+K-1, success rates at m-waypoint's median "
                                     "D_p,min (Wilson intervals), bootstrap intervals.")
    e.add_argument("folder", help="a trained policy's folder (policy.json)")
    e.add_argument("--protocol", default=None, choices=PROTOCOL_NAMES,
                   help="run the named evaluation protocol (docs/evaluation.md) against the "
                        "baselines instead of the one-preset search; --preset, --n, --seeds, "
                        "--lo, --hi, --candidates, --tol do not apply")
    _protocol_options(e)
    e.add_argument("--preset", default="paper-fig17", help="named scenario (jaxflock.presets)")
    e.add_argument("--n", type=int, default=None, help="number of birds (default: the preset's)")
    e.add_argument("--seeds", type=seeds_arg, default=8, metavar="K|S1,S2,...",
                   help="seeds: a count K (seeds S..S+K-1, S = --seed0) or a list 3,7,11")
    e.add_argument("--seed0", type=seed_int, default=1000, help="first seed S (held out: >= 1000)")
    e.add_argument("--lo", type=finite_float, default=25.0,
                   help="least candidate start distance of the D_p,min search, m")
    e.add_argument("--hi", type=finite_float, default=600.0,
                   help="largest candidate start distance of the D_p,min search, m")
    e.add_argument("--candidates", type=int, default=8,
                   help="start distances evaluated together in each round of the search")
    e.add_argument("--tol", type=finite_float, default=5.0, help="bracket width to stop at, m")
    e.set_defaults(func=run_eval)
    c = verbs.add_parser("compare", parents=parents,
                         help="several policies and the baselines on an evaluation protocol",
                         description="Every policy and baseline on the protocol's suite: "
                                     "D_p,min per cell (per flock), success and fragmentation "
                                     "at 1.1x each policy's own D_p,min, and each policy's "
                                     "pooled D_p,min ratio against each baseline with "
                                     "stratified bootstrap intervals (docs/evaluation.md).")
    c.add_argument("folders", nargs="+", help="trained policies' folders or registered names")
    c.add_argument("--protocol", required=True, choices=PROTOCOL_NAMES,
                   help="the evaluation protocol")
    _protocol_options(c)
    c.set_defaults(func=run_compare)


def _protocol_options(p) -> None:
    p.add_argument("--baseline", action="append", default=None, metavar="POLICY",
                   help="a baseline (folder or registered name; repeatable; default: mwaypoint "
                        "and ./policies/mwaypoint-tuned where that folder exists)")
    p.add_argument("--out", default=None,
                   help="folder for the per-cell records (a rerun reads them back and resumes) "
                        "and the performance-profile figure")


def run_train(args):
    from jaxflock.optimise.train import load_spec, train

    spec = load_spec(args.spec)
    res = train(spec, args.out, progress=True)
    emit(res, args)
    return 0


def _seeds_text(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[0] + len(seeds))):
        return f"{seeds[0]}..{seeds[-1]}"
    return ", ".join(map(str, seeds))


def run_eval(args):
    if args.protocol is not None:
        return _run_protocol([args.folder], args)
    from jaxflock import presets
    from jaxflock.optimise.evaluate import evaluate_policy
    from jaxflock.herding.policies.store import load

    if args.preset not in presets.names():
        raise UsageError(f"unknown preset {args.preset!r}; choose from {', '.join(presets.names())}")
    if args.n is not None and args.n < 1:
        raise UsageError(f"--n must be >= 1, got {args.n}")
    if not (args.candidates >= 2 and 0 < args.lo < args.hi and args.tol > 0):
        raise UsageError("need --candidates >= 2, 0 < --lo < --hi, --tol > 0")
    from jaxflock.validate import check_cap, check_run

    count = len(args.seeds) if isinstance(args.seeds, list) else args.seeds
    check_cap("seeds", count, "--seeds")
    if not isinstance(args.seeds, list) and not 0 <= args.seed0 < 2**31 - count:
        raise UsageError(f"seeds --seed0 .. --seed0 + --seeds - 1 must lie in [0, 2^31), got "
                         f"--seed0 {args.seed0}")
    seeds = seed_list(args.seeds, args.seed0)
    check_cap("candidates", args.candidates, "--candidates")
    from jaxflock.validate import estimate_run_bytes

    # the flight time grows with --hi: about 1.5 hi / ||v_d|| s (1 m/s) at 0.05 s steps; every
    # seed's candidates are held at once
    n_est = args.n or int(presets.get(args.preset).get("n", 16))
    check_run("policy eval", steps=1.5 * args.hi / 0.05, bytes_=estimate_run_bytes(
        n_est, lanes=args.candidates, scenarios=count * args.candidates))
    _check_step(args, n_est)
    rec = load(args.folder)
    print(f"jaxflock policy eval: {rec['policy']} from {args.folder} vs mwaypoint, "
          f"{args.preset}, seeds {_seeds_text(seeds)}", file=sys.stderr)
    res = evaluate_policy(rec, args.preset, args.n, seeds, args.seed0, args.lo, args.hi,
                          args.candidates, args.tol, sets=parse_sets(args.sets))
    from jaxflock.herding.policies.store import describe

    res.update(describe(str(args.folder) if os.sep in str(args.folder)
                        else os.path.join(".", str(args.folder))))
    emit(res, args)
    return 0


def _check_step(args, n: int) -> None:
    """The eval's time step against the stability limit of its flock (``validate.step_limit``)
    before any search starts."""
    from jaxflock import presets
    from jaxflock.params import FlockParams
    from jaxflock.validate import check_step

    vals = dict(presets.get(args.preset), **parse_sets(args.sets))
    p = FlockParams.paper(**{k: vals[k] for k in ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com",
                                                  "R_fear", "R_agg") if k in vals})
    R_min = vals.get("R_min")
    R_min = float(R_min) if isinstance(R_min, (int, float)) and R_min > 0 else float(p.R_agg)
    dt = vals.get("dt", 0.05)
    if isinstance(dt, (int, float)) and not isinstance(dt, bool) and dt > 0:
        check_step("policy eval", float(dt), n=n, k_s=float(p.k_s), k_a=float(p.k_a),
                   k_g=float(p.k_g), R_safe=float(p.R_safe), R_com=float(p.R_com),
                   k_p=float(p.k_p), R_min=R_min,
                   n_pursuers=int(vals.get("n_pursuers", 1)) if isinstance(
                       vals.get("n_pursuers", 1), int) else 1,
                   integrator=str(vals.get("integrator", "euler")))


def run_compare(args):
    return _run_protocol(list(args.folders), args)


def _baselines(args) -> list[str]:
    if args.baseline:
        return list(args.baseline)
    tuned = os.path.join("policies", "mwaypoint-tuned")
    return ["mwaypoint"] + ([os.path.join(".", tuned)]
                           if os.path.isfile(os.path.join(tuned, "policy.json")) else [])


def _run_protocol(values: list[str], args):
    from jaxflock.optimise import protocol as prot

    pr = prot.get(args.protocol)
    baselines = _baselines(args)
    for v in baselines + values:
        prot.policy_record(v)  # every folder / name checked before any search starts
    if args.out is not None:
        _check_out(args.out)
    n_cells = len(prot.cells(pr))
    print(f"jaxflock policy: protocol {pr.name} v{pr.version} ({n_cells} cells x {pr.flocks} "
          f"flocks), policies {', '.join(values)} against {', '.join(baselines)}",
          file=sys.stderr)
    res = prot.compare(values, pr, baselines, out=args.out, progress=True)
    if args.out is not None:
        from jaxflock.fsio import write_json

        write_json(os.path.join(args.out, "compare.json"), res)
        _profile_figure(res, os.path.join(args.out, "profile.png"))
    if getattr(args, "json", False):
        emit(res, args)
    else:
        for line in _human(res):
            print(line)
    return 0


def _check_out(out: str) -> None:
    """--out: a new folder, or one this command wrote before (it holds cells/ or
    compare.json); anything else is refused before a search starts."""
    if os.path.exists(out) and not os.path.isdir(out):
        raise UsageError(f"--out {out} exists and is not a folder")
    if os.path.isdir(out) and os.listdir(out) and not (
            os.path.isdir(os.path.join(out, "cells"))
            or os.path.isfile(os.path.join(out, "compare.json"))):
        raise UsageError(f"--out {out} is a folder of something else (no cells/ or "
                         "compare.json); choose a new or empty folder")
    os.makedirs(out, exist_ok=True)
    if not os.access(out, os.W_OK):
        raise UsageError(f"--out {out} is not writable")


def _human(res: dict) -> list[str]:
    from jaxflock.commands._shared import fmt_value as fmt

    pols = res["policies"]
    lines = [f"protocol {res['protocol']} v{res['version']}: {res['doc']}",
             "median D_p,min per cell (m), success at 1.1x own D_p,min:",
             "cell gen    n  response       bound sigma  " + "  ".join(f"{p:>18}" for p in pols)]
    by = {(r["cell"], r["policy"]): r for r in res["table"]}
    for c in sorted({r["cell"] for r in res["table"]}):
        r0 = by[(c, pols[0])]
        cols = []
        for p in pols:
            r = by[(c, p)]
            cols.append(f"{fmt(r['dpmin_median_m']):>10} {r['success_at_1p1']}/{r['runs_at_1p1']:<5}")
        lines.append(f"{c:>4} {r0['generator']:<6} {r0['n']:>2}  {r0['response']:<14} "
                     f"{r0['R_min']:>4g}  {r0['obs_sigma']:>4g}  " + "  ".join(
                         f"{x:>18}" for x in cols))
    for p in pols:
        s = res["summary"][p]
        lines.append(f"{p}: success at 1.1x {s['success_at_1p1']}/{s['runs_at_1p1']}, "
                     f"fragmented successes {s['fragmented_successes']}, searches above the "
                     f"bracket {s['above_hi']}")
        for f, rows in s.get("factors", {}).items():
            lines.append(f"  {f}: " + "; ".join(
                f"{r['level']} {fmt(r['dpmin_median_m'])} m ({r['success_at_1p1']}/"
                f"{r['runs_at_1p1']} at 1.1x)" for r in rows))
        for b, a in s["against"].items():
            ci = a["ratio_iqm_ci"] or [float("nan")] * 2
            lines.append(f"  vs {b}: D_p,min ratio IQM {fmt(a['ratio_iqm'])} "
                         f"[{fmt(ci[0])}, {fmt(ci[1])}] over {a['flocks']} flocks, geometric "
                         f"mean {fmt(a['ratio_geomean'])}, shorter on "
                         f"{100 * a.get('share_shorter', float('nan')):.0f} %")
    return lines


def _profile_figure(res: dict, path: str) -> None:
    from jaxflock.plot import _pyplot

    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4))
    for p, s in res["summary"].items():
        for b, a in s["against"].items():
            if a.get("profile"):
                ax.step(a["profile"]["tau"], a["profile"]["share"], where="post",
                        label=f"{p} vs {b}")
    ax.axvline(1.0, color="0.6", lw=0.8)
    ax.set_xlabel("tau: D_p,min ratio (policy / baseline)")
    ax.set_ylabel("share of flocks with ratio <= tau")
    ax.set_title(f"performance profiles, protocol {res['protocol']}")
    ax.legend(fontsize=7)
    from jaxflock.fsio import save_figure

    save_figure(fig, path, dpi=120)
    plt.close(fig)
