"""``jaxflock policy eval DIR --preset NAME``: a trained policy against m-waypoint on the same
scenarios (the policy's success is strict: also the pursuer never inside the PZ, ``StrictHerding``;
m-waypoint's is the paper's) (seeds S..S+K-1 of the preset at n birds), with the project's D_p,min search
(``sweep.dpmin.dpmin_search``) for both; success rates at m-waypoint's median D_p,min with
Wilson intervals; bootstrap (percentile, over seeds) intervals for the median D_p,min and
their ratio; the constraint figures (least pursuer-bird distance, approach violation, pursuer
PZ clearance) as least / largest over every run of the policy's searches and success runs.
``dpmin_eq18_m`` / ``dpmin_eq18_mwaypoint_m``: median over seeds of R_div cot(theta), theta the
mean engaged heading of the run at D_p,min (eq. 18: that push held continuously, tau_f = 0)."""
from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np

from jaxflock.stats import bootstrap_median, wilson

__all__ = ["evaluate_policy", "split_sets"]

#: --set keys the eval fixes itself (refused with one line, never silently dropped)
_FIXED = {"seed": "the seeds are --seed0/--seeds", "start_distance": "it is what the search varies",
          "policy": "the policy is the folder's (against mwaypoint)",
          "t_max": "the eval derives it from --hi", "n_max": "fixed by the engine (n)",
          "stride": "fixed by the engine (no trajectories)"}


def split_sets(sets: dict | None) -> tuple[dict, dict]:
    """``--set`` overrides split by the key table's one rule (``settings.split``: static keys
    to the config, the rest to the scenario rows). Keys the eval fixes itself (seed,
    start_distance, policy, policy.*, t_max, n_max, stride) raise ParameterError."""
    from jaxflock import settings
    from jaxflock.errors import ParameterError

    rows, config = settings.split(sets or {})
    for k in list(rows) + list(config):
        why = _FIXED.get(k) or ("the policy's parameters are the folder's theta"
                                if k.startswith(settings.POLICY_PREFIX) else None)
        if why:
            raise ParameterError(f"policy eval: --set {k} is not allowed ({why})")
    return rows, config


def evaluate_policy(rec: dict, preset: str, n: int | None, seeds: int, seed0: int,
                    lo: float = 25.0, hi: float = 600.0, candidates: int = 8, tol: float = 5.0,
                    lanes: int = 4, sets: dict | None = None) -> dict:
    """The eval result (see the module docstring). ``rec``: a policy folder's record."""
    from jaxflock.errors import ParameterError
    from jaxflock.sweep.batch import evaluate
    from jaxflock.sweep.dpmin import dpmin_search
    from jaxflock.sweep.herding_kind import DEFAULT_V_D, StrictHerding
    from jaxflock.sweep.registry import KINDS

    kind = KINDS["herding"]
    name = rec["policy"]
    row_sets, config_sets = split_sets(sets)
    kind.check_config(config_sets)
    base = {"preset": preset, **row_sets}
    if n is not None:
        base["n"] = int(n)
    settings = SimpleNamespace(lo=lo, hi=hi, candidates=candidates, tol=tol)
    seeds_ = list(range(seed0, seed0 + seeds))
    out, rows_of = {}, {}
    for who, extra in (("policy", {"policy.theta": [float(t) for t in rec["theta"]]}),
                       ("mwaypoint", {})):
        pol = name if who == "policy" else "mwaypoint"
        rows = [kind.resolve_row(dict(base, seed=s, **extra)) for s in seeds_]
        n_birds = int(rows[0]["n"])
        v_d = rows[0].get("v_d", DEFAULT_V_D)
        speed = math.hypot(float(v_d[0]), float(v_d[1]))
        R_div = kind.R_div(rows[0])
        t_max = math.ceil((hi + 2 * R_div) / speed * 1.5)
        cfg = kind.make_config({**config_sets, "policy": pol, "t_max": float(t_max)}, n_birds)
        k_ = StrictHerding(kind) if who == "policy" else kind
        res = dpmin_search(k_, cfg, rows, seeds_, 0, settings, max(candidates, lanes),
                           lanes=lanes)
        out[who] = res
        rows_of[who] = (rows, cfg)
    # a search whose largest start failed (above_hi, NaN) ranks above every measured D_p,min
    # (as analysis.policies does): +inf in the medians, never dropped
    d_pol, d_mw = (np.where(np.asarray(out[w]["dpmin_status"]) == "above_hi", np.inf,
                            np.asarray(out[w]["dpmin_m"], float)) for w in ("policy", "mwaypoint"))
    med_pol, med_mw = float(np.nanmedian(d_pol)), float(np.nanmedian(d_mw))
    if not math.isfinite(med_mw):
        raise ParameterError(f"policy eval: m-waypoint's D_p,min is above --hi {hi:g} m on most "
                             "seeds; raise --hi")
    # success at m-waypoint's median D_p,min, both policies, same scenarios and keys
    succ, runs = {}, {}
    for who in ("policy", "mwaypoint"):
        rows, cfg = rows_of[who]
        inputs = [kind.build(dict(r, start_distance=med_mw), cfg) for r in rows]
        k_ = StrictHerding(kind) if who == "policy" else kind
        r = evaluate(k_, cfg, inputs, seeds_, 0, max(candidates, lanes), None, lanes)
        succ[who] = np.asarray(r["success"], bool)
        runs[who] = r
    # the policy's runs at its D_p,min (none where no search succeeded) and at m-waypoint's
    pol_runs = [x for x in (out["policy"], runs["policy"]) if "min_pursuer_distance_m" in x]
    min_pd = float(np.nanmin(np.concatenate([np.asarray(x["min_pursuer_distance_m"], float)
                                             for x in pol_runs])))
    viol = float(np.nanmax(np.concatenate([np.asarray(x["approach_violation_m"], float)
                                           for x in pol_runs])))
    pz = float(np.nanmin(np.concatenate([np.asarray(x["min_pursuer_pz_clearance_m"], float)
                                         for x in pol_runs])))
    ks, km = int(succ["policy"].sum()), int(succ["mwaypoint"].sum())
    frag_succ = int(np.sum(np.asarray(runs["policy"]["fragmented"], bool) & succ["policy"]))
    # eq. (18)-style limit: R_div cot(theta) with the run's mean engaged heading theta (tau_f = 0)
    R_div = kind.R_div(rows_of["policy"][0][0])
    eq18 = {}
    for who in ("policy", "mwaypoint"):
        th = np.asarray(out[who].get("theta_rad", np.full(seeds, np.nan)), float)
        with np.errstate(all="ignore"):
            lim = np.where((th > 0) & (th <= math.pi / 2), R_div / np.tan(th), np.nan)
        eq18[who] = float(np.nanmedian(lim)) if np.isfinite(lim).any() else float("nan")
    return dict(
        dpmin_eq18_m=eq18["policy"], dpmin_eq18_mwaypoint_m=eq18["mwaypoint"],
        policy=name, preset=preset, n=int(rows_of["policy"][0][0]["n"]), seeds=seeds,
        seed0=seed0, dpmin_m=med_pol, dpmin_mwaypoint_m=med_mw,
        dpmin_ratio=med_pol / med_mw if med_mw > 0 else float("nan"),
        dpmin_above_hi=int(np.sum(np.isinf(d_pol))),
        dpmin_m_ci=bootstrap_median(d_pol), dpmin_mwaypoint_m_ci=bootstrap_median(d_mw),
        dpmin_ratio_ci=bootstrap_median(d_pol, d_mw),
        dpmin_per_seed_m=[float(x) for x in d_pol],
        dpmin_mwaypoint_per_seed_m=[float(x) for x in d_mw],
        dpmin_status=[str(x) for x in out["policy"]["dpmin_status"]],
        dpmin_mwaypoint_status=[str(x) for x in out["mwaypoint"]["dpmin_status"]],
        success_rate=ks / seeds, success_rate_ci=wilson(ks, seeds),
        success_rate_mwaypoint=km / seeds, success_rate_mwaypoint_ci=wilson(km, seeds),
        success_start_distance_m=med_mw,
        min_pursuer_distance_m=min_pd, approach_violation_m=viol,
        min_pursuer_pz_clearance_m=pz, fragmented_successes=frag_succ,
        search=dict(lo=lo, hi=hi, candidates=candidates, tol=tol),
    )
