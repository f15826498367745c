"""``jaxflock policy train SPEC.toml --out DIR`` and ``jaxflock policy eval DIR --preset NAME``
(herding policies optimised on the batch simulator)."""
from __future__ import annotations

import os
import sys

from jaxflock.commands._shared import UsageError, emit, parse_sets, seed_list, seeds_arg
from jaxflock.validate import finite_float, seed_int


def register(sub, parents):
    p = sub.add_parser("policy", help="train / evaluate an optimised pursuer policy",
                       description="Evolution-strategy training of a pursuer policy on the "
                                   "batch simulator and its evaluation against m-waypoint.")
    verbs = p.add_subparsers(dest="verb", metavar="VERB", required=True)
    t = verbs.add_parser("train", parents=parents, help="train a policy from a spec (TOML)",
                         description="Train (or resume) a param / mlp / mwaypoint policy with OpenAI-ES; "
                                     "checkpoints DIR/ckpt.npz every generation; rerun the same "
                                     "command to resume after a kill.")
    t.add_argument("spec", help="training spec (TOML: [policy] [es] [scenarios] [fitness])")
    t.add_argument("--out", required=True, help="output folder (the trained policy's folder)")
    t.set_defaults(func=run_train)
    e = verbs.add_parser("eval", parents=parents, help="D_p,min of a policy vs m-waypoint",
                         description="D_p,min (the dpmin search) of the policy and of mwaypoint "
                                     "on seeds S..S+K-1, success rates at m-waypoint's median "
                                     "D_p,min (Wilson intervals), bootstrap intervals.")
    e.add_argument("folder", help="a trained policy's folder (policy.json)")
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
