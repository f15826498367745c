"""Named, versioned evaluation protocols: ``jaxflock policy eval DIR --protocol NAME`` and
``jaxflock policy compare DIR... --protocol NAME``.

A protocol is a fixed suite of cells, each a combination of

- a flock generator: ``hex`` (the dense hexagonal patch of Table I's spacing, jittered and
  relaxed 200 s, the training flock's generator), ``sparse`` (the same patch relaxed under the
  sknn:3 neighbour graph: a flock spaced at R_safe, docs/model.md), ``line`` (Fig. 18's line of
  birds 8 m apart, not relaxed, at a random angle to v_d);
- a flock size n, a tracker noise sigma (``obs.sigma``, m; every herder widens its bound by
  ``margin_per_sigma`` sigma, the protocol's 4), a response model (``paper`` = eq. 5,
  ``escape+stress`` = the close-range bird of docs/model.md) and an approach bound R_min (m),

and, per cell, ``flocks`` flocks, each with its own seed (the lattice jitter and the run's
draws), heading of v_d (uniform in [0, 360) degrees: the flock's orientation to its course),
lateral offset of its CG from the line through the PZ (uniform in [-15, 15] m) and, for ``line``,
the line's angle to v_d (uniform in [0, 180) degrees). Every draw comes from
``numpy.random.default_rng([SEED_BASE, cell, flock])``, and the flock seeds lie in
``[SEED_BASE, SEED_BASE + 100 000)``, a range no training spec may draw from (a test checks the
shipped ones).

Per cell and policy: D_p,min of each flock by the project's search (``sweep.dpmin``; a search
whose largest start fails counts +inf), with the success criterion every policy shares, strict
herding (the paper's success and the pursuer never inside the PZ); then one run per flock from
1.1x that flock's own D_p,min: success and fragmentation there. Summaries against a baseline
pair each flock with itself (the same flock, seed and key for both): the per-flock ratio
D_policy / D_baseline; pooled over the suite as the interquartile mean (IQM) and the geometric
mean of the ratios, with stratified bootstrap intervals (resampling flocks within each cell),
and a performance profile (the share of flocks with ratio <= tau), as ``rliable`` recommends
(Agarwal et al. 2021).

Results are written per (policy, cell) under ``--out`` and read back by a rerun (a long protocol
resumes where it stopped); a record names the protocol, its version and the policy's theta digest,
so a changed policy or protocol is never mixed in.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import math
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

from jaxflock.errors import ParameterError
from jaxflock.stats import bootstrap_ci, iqm, performance_profile, wilson

__all__ = ["PROTOCOLS", "Protocol", "cells", "flock_rows", "names", "get", "evaluate",
           "compare", "SEED_BASE", "SEED_SPAN", "GENERATORS", "seeds"]

#: the flock seeds of every protocol lie in [SEED_BASE, SEED_BASE + SEED_SPAN)
SEED_BASE = 7_000_000
SEED_SPAN = 100_000

#: generator -> (row keys, static config keys)
GENERATORS: dict[str, tuple[dict, dict]] = {
    "hex": ({"shape": "dense"}, {}),
    "sparse": ({"shape": "dense"}, {"graph": "sknn:3"}),
    "line": ({"shape": "linear"}, {}),
}

#: the start multiple of each flock's own D_p,min where success and fragmentation are counted
SUCCESS_MULTIPLE = 1.1
#: the performance profile's thresholds on the ratio D_policy / D_baseline
PROFILE_TAUS = tuple(round(0.4 + 0.05 * i, 2) for i in range(25))


@dataclasses.dataclass(frozen=True)
class Protocol:
    """A named suite (see the module docstring).

    Attributes:
      name, version: what the records carry. doc: one line for the help.
      generators, sizes, sigmas, responses, bounds: the factors' levels.
      flocks: flocks per cell.
      fraction: ``full`` (every combination) or ``half`` (the half of the combinations where
        index(generator) + index(n) + index(response) + index(bound) + index(sigma) is even:
        every level of every factor, and every pair of levels of two factors, appears equally
        often; the design of a 2-level-per-factor half fraction extended to 3-level factors).
      search: bound -> (lo, hi, candidates, tol) of the D_p,min search, m.
      preset: the scenario every cell starts from (its flock and herding keys).
      margin_per_sigma: every policy's herder knows its tracker: its bound is R_min +
        margin_per_sigma * sigma (scored against R_min). Without it the noisy cells score only
        the hard-bound rule: a filter acting on reports 0.5 m off breaks the true bound.
    """

    name: str
    version: int
    doc: str
    generators: tuple[str, ...] = ("hex", "sparse", "line")
    sizes: tuple[int, ...] = (5, 16, 32)
    sigmas: tuple[float, ...] = (0.0, 0.5)
    responses: tuple[str, ...] = ("paper", "escape+stress")
    bounds: tuple[float, ...] = (5.0, 8.0)
    flocks: int = 3
    fraction: str = "full"
    search: tuple[tuple[float, tuple[float, float, int, float]], ...] = (
        (5.0, (20.0, 640.0, 6, 10.0)), (8.0, (40.0, 1840.0, 6, 25.0)))
    preset: str = "paper-fig17"
    margin_per_sigma: float = 4.0


PROTOCOLS: dict[str, Protocol] = {p.name: p for p in (
    Protocol("heldout-v1", 1, "every combination: 3 generators x n 5/16/32 x sigma 0/0.5 m x "
             "paper/escape+stress x bounds 5/8 m, 3 flocks each (72 cells, 216 searches)"),
    Protocol("heldout-v1-half", 1, "the balanced half of heldout-v1's cells, 2 flocks each "
             "(36 cells, 72 searches)", flocks=2, fraction="half"),
    Protocol("smoke-v1", 1, "two 5-bird cells at the 5 m bound, one flock each (tests; "
             "not a result)", generators=("hex", "line"), sizes=(5,), sigmas=(0.0,),
             responses=("paper",), bounds=(5.0,), flocks=1,
             search=((5.0, (20.0, 320.0, 4, 40.0)),)),
)}


def names() -> tuple[str, ...]:
    return tuple(PROTOCOLS)


def get(name: str) -> Protocol:
    if name not in PROTOCOLS:
        import difflib

        near = difflib.get_close_matches(name, PROTOCOLS, n=1)
        hint = f"; did you mean {near[0]}?" if near else ""
        raise ParameterError(f"unknown protocol {name!r}{hint} (choose from "
                             f"{', '.join(PROTOCOLS)})")
    return PROTOCOLS[name]


def _full_index(pr: Protocol):
    """Every combination of the levels, in a fixed order, with its index tuple."""
    levels = (pr.generators, pr.sizes, pr.responses, pr.bounds, pr.sigmas)
    for idx in itertools.product(*(range(len(lv)) for lv in levels)):
        yield idx, tuple(lv[i] for lv, i in zip(levels, idx))


def cells(pr: Protocol) -> list[dict]:
    """The protocol's cells: dicts with ``cell`` (a stable id: the index in the full
    factorial), generator, n, response, R_min, obs_sigma."""
    out = []
    for full, (idx, (g, n, resp, bound, sig)) in enumerate(_full_index(pr)):
        if pr.fraction == "half" and sum(idx) % 2:
            continue
        if pr.fraction not in ("full", "half"):
            raise ParameterError(f"protocol {pr.name}: fraction must be full or half")
        out.append(dict(cell=full, generator=g, n=int(n), response=resp, R_min=float(bound),
                        obs_sigma=float(sig)))
    return out


def seeds(pr: Protocol) -> list[int]:
    """Every flock seed the protocol uses."""
    return [r["seed"] for c in cells(pr) for r in flock_rows(pr, c)]


def flock_rows(pr: Protocol, cell: dict) -> list[dict]:
    """The flocks of a cell as rows of settings keys (one per flock)."""
    rows_, _ = GENERATORS[cell["generator"]]
    out = []
    for j in range(pr.flocks):
        seed = SEED_BASE + 100 * int(cell["cell"]) + j
        if seed >= SEED_BASE + SEED_SPAN:
            raise ParameterError(f"protocol {pr.name}: cell {cell['cell']} outside the seed range")
        rng = np.random.default_rng([SEED_BASE, int(cell["cell"]), j])
        heading = float(rng.uniform(0.0, 360.0))
        lateral = float(rng.uniform(-15.0, 15.0))
        angle = float(rng.uniform(0.0, 180.0))
        h = math.radians(heading)
        row = dict(rows_, preset=pr.preset, n=cell["n"], seed=seed, R_min=cell["R_min"],
                   lateral_offset=lateral, v_d=[math.cos(h), math.sin(h), 0.0])
        row["obs.sigma"] = cell["obs_sigma"]
        row["margin_per_sigma"] = float(pr.margin_per_sigma)
        if cell["generator"] == "line":
            row["linear_angle_deg"] = angle
        out.append(dict(row, _heading_deg=heading))
    return out


def _search(pr: Protocol, bound: float):
    for b, s in pr.search:
        if abs(b - bound) < 1e-9:
            lo, hi, k, tol = s
            return SimpleNamespace(lo=lo, hi=hi, candidates=int(k), tol=tol)
    raise ParameterError(f"protocol {pr.name}: no search bracket for the {bound:g} m bound")


# --- one policy on the suite ------------------------------------------------------------------

def policy_record(value: str) -> dict:
    """{"label", "policy" (registered name), "extra" (row keys), "digest"} for a policy folder
    or a registered policy name."""
    from jaxflock.herding.policies import names as registered
    from jaxflock.herding.policies.store import _is_folder, load, theta_digest

    if _is_folder(value):
        rec = load(value)
        theta = [float(t) for t in rec["theta"]]
        return dict(label=os.path.basename(os.path.normpath(value)), policy=rec["policy"],
                    extra={"policy.theta": theta}, digest=theta_digest(theta),
                    folder=os.path.abspath(value))
    if value not in registered():
        raise ParameterError(f"{value!r} is neither a trained policy's folder nor a registered "
                             f"policy ({', '.join(registered())})")
    return dict(label=value, policy=value, extra={}, digest="", folder=None)


def _record_path(out: Path, pr: Protocol, pol: dict, cell: dict) -> Path:
    tag = pol["label"] + ("-" + pol["digest"][:10] if pol["digest"] else "")
    return out / "cells" / tag / f"{pr.name}-v{pr.version}-cell{cell['cell']:03d}.json"


def _group_key(cell: dict):
    _, config = GENERATORS[cell["generator"]]
    return (config.get("graph", "undirected"), cell["n"], cell["response"], cell["R_min"])


def evaluate(value: str, pr: Protocol, out=None, progress: bool = True,
             lanes: int = 4) -> list[dict]:
    """The per-cell records of one policy (a folder or a registered name) on protocol ``pr``:
    cells sharing a compiled program (graph, n, response, bound) run as one batch of
    searches. With ``out``, each cell's record is written to and read back from
    ``out/cells/POLICY/``."""
    pol = policy_record(value)
    cs = cells(pr)
    done: dict[int, dict] = {}
    outp = Path(out) if out is not None else None
    if outp is not None:
        for c in cs:
            f = _record_path(outp, pr, pol, c)
            if f.is_file():
                rec = json.loads(f.read_text())
                if rec.get("protocol") == pr.name and rec.get("version") == pr.version \
                        and rec.get("policy_digest") == pol["digest"]:
                    done[c["cell"]] = rec
    todo = [c for c in cs if c["cell"] not in done]
    groups: dict[Any, list[dict]] = {}
    for c in todo:
        groups.setdefault(_group_key(c), []).append(c)
    t_all = time.perf_counter()
    for gi, (key, group) in enumerate(groups.items()):
        t0 = time.perf_counter()
        recs = _run_group(pr, pol, group, lanes)
        for c, rec in zip(group, recs):
            done[c["cell"]] = rec
            if outp is not None:
                from jaxflock.fsio import atomic_write_text

                f = _record_path(outp, pr, pol, c)
                f.parent.mkdir(parents=True, exist_ok=True)
                atomic_write_text(f, json.dumps(rec, indent=1, allow_nan=True))
        if progress:
            print(f"  {pol['label']}: {pr.name} group {gi + 1}/{len(groups)} (graph {key[0]}, "
                  f"n {key[1]}, {key[2]}, {key[3]:g} m bound: {len(group)} cells) "
                  f"{time.perf_counter() - t0:.0f} s, {time.perf_counter() - t_all:.0f} s in all",
                  file=sys.stderr, flush=True)
    return [done[c["cell"]] for c in cs]


def _run_group(pr: Protocol, pol: dict, group: list[dict], lanes: int) -> list[dict]:
    """Searches (then the 1.1x runs) of the cells of one static group, batched."""
    from jaxflock.sweep.batch import evaluate as run_batch
    from jaxflock.sweep.dpmin import dpmin_search
    from jaxflock.sweep.herding_kind import StrictHerding
    from jaxflock.sweep.registry import KINDS

    base = KINDS["herding"]
    kind = StrictHerding(base)
    c0 = group[0]
    search = _search(pr, c0["R_min"])
    _, gconf = GENERATORS[c0["generator"]]
    rows, owner = [], []
    for c in group:
        for r in flock_rows(pr, c):
            r = {k: v for k, v in r.items() if not k.startswith("_")}
            rows.append(base.resolve_row(dict(r, **pol["extra"])))
            owner.append(c["cell"])
    speed = 1.0  # |v_d| of every protocol flock (a unit heading vector)
    R_div = base.R_div(rows[0])
    t_max = math.ceil((search.hi + 2 * R_div) / speed * 1.5)
    cfg = base.make_config({**gconf, "response": c0["response"], "policy": pol["policy"],
                            "t_max": float(t_max)}, int(c0["n"]))
    ids = [int(r["seed"]) for r in rows]
    res = dpmin_search(kind, cfg, rows, ids, 0, search, max(search.candidates, lanes),
                       lanes=lanes)
    d = np.asarray(res["dpmin_m"], float)
    status = [str(s) for s in res["dpmin_status"]]
    d = np.where(np.asarray(status) == "above_hi", np.inf, d)
    # success and fragmentation from 1.1x each flock's own D_p,min (where it has one)
    fin = np.flatnonzero(np.isfinite(d))
    succ = np.zeros(len(rows), bool)
    frag = np.zeros(len(rows), bool)
    if fin.size:
        inputs = [kind.build(dict(rows[i], start_distance=SUCCESS_MULTIPLE * float(d[i])), cfg)
                  for i in fin]
        r = run_batch(kind, cfg, inputs, [ids[i] for i in fin], 0,
                      max(search.candidates, lanes), None, lanes)
        succ[fin] = np.asarray(r["success"], bool)
        frag[fin] = np.asarray(r["fragmented"], bool)
    cols = ("min_pursuer_distance_m", "theta_rad", "tau_e_s", "tau_f_s", "fly_push_fraction",
            "max_stress_s")
    out = []
    for c in group:
        ix = [i for i, o in enumerate(owner) if o == c["cell"]]
        k = int(succ[ix].sum())
        out.append(dict(
            protocol=pr.name, version=pr.version, policy=pol["label"],
            policy_name=pol["policy"], policy_digest=pol["digest"], **c,
            seeds=[ids[i] for i in ix],
            dpmin_per_flock_m=[float(d[i]) for i in ix],
            dpmin_status=[status[i] for i in ix],
            dpmin_median_m=float(np.median(d[ix])),
            success_at_1p1=k, runs_at_1p1=int(np.isfinite(d[ix]).sum()),
            fragmented_at_1p1=int(frag[ix].sum()),
            fragmented_successes=int((frag[ix] & succ[ix]).sum()),
            search=dict(lo=search.lo, hi=search.hi, candidates=search.candidates,
                        tol=search.tol),
            **{col: [float(res[col][i]) if col in res else float("nan") for i in ix]
               for col in cols}))
    return out


# --- several policies: the table and the summary ------------------------------------------------

def _paired(recs_a: Sequence[dict], recs_b: Sequence[dict]):
    """(ratios (F,), strata (F,)): per-flock D_a / D_b over the suite, paired by cell and seed
    (inf / inf -> NaN, dropped: both failed; x / inf -> 0; inf / x -> inf; a NaN, a flock that
    started fragmented, dropped)."""
    by_b = {r["cell"]: r for r in recs_b}
    ratios, strata = [], []
    for ra in recs_a:
        rb = by_b[ra["cell"]]
        for sa, da, sb, db in zip(ra["seeds"], ra["dpmin_per_flock_m"], rb["seeds"],
                                  rb["dpmin_per_flock_m"]):
            assert sa == sb
            if (math.isinf(da) and math.isinf(db)) or math.isnan(da) or math.isnan(db):
                continue  # both failed, or a flock that started in pieces (no D_p,min)
            ratios.append(da / db if math.isfinite(db) else 0.0)
            strata.append(ra["cell"])
    return np.asarray(ratios, float), np.asarray(strata)


def summary_against(recs: Sequence[dict], base: Sequence[dict], reps: int = 2000) -> dict:
    """Pooled ratio of D_p,min against a baseline (module docstring), with intervals."""
    r, strata = _paired(recs, base)
    if r.size == 0:
        return dict(flocks=0, ratio_iqm=float("nan"), ratio_iqm_ci=None,
                    ratio_geomean=float("nan"), ratio_geomean_ci=None)
    with np.errstate(divide="ignore"):
        logr = np.log(r)

    def geo(x):
        return float(np.exp(np.mean(x))) if np.all(np.isfinite(x)) else float("nan")

    return dict(
        flocks=int(r.size), ratio_iqm=float(iqm(r)),
        ratio_iqm_ci=bootstrap_ci(lambda x: float(iqm(x)), r, B=reps, strata=strata),
        ratio_geomean=geo(logr),
        ratio_geomean_ci=bootstrap_ci(geo, logr, B=reps, strata=strata),
        ratio_median=float(np.median(r)),
        share_shorter=float(np.mean(r < 1.0)),
        policy_above_hi=int(np.sum(np.isinf(r))), baseline_above_hi=int(np.sum(r == 0.0)),
        profile=dict(tau=list(PROFILE_TAUS),
                     share=[float(x) for x in performance_profile(r, PROFILE_TAUS)]))


#: what the run at each flock's D_p,min measured, summarised per policy (``behaviour``)
BEHAVIOUR = ("theta_rad", "min_pursuer_distance_m", "fly_push_fraction", "tau_e_s", "tau_f_s",
             "max_stress_s")


def behaviour(recs: Sequence[dict]) -> dict:
    """Per approach bound, medians over the flocks with a D_p,min, of the run there: theta (the mean engaged
    heading: push strength), the least pursuer-bird distance (standoff), the share of FLY time
    with a bird under eq. 5 (fly_push_fraction), tau_e and tau_f, the largest bird stress."""
    import warnings

    out = {}
    for bound in sorted({r["R_min"] for r in recs}):
        sel = [r for r in recs if r["R_min"] == bound]
        row = {}
        for col in BEHAVIOUR:
            v = np.array([x for r in sel for x, d in zip(r.get(col, []), r["dpmin_per_flock_m"])
                          if math.isfinite(d)], float)
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                row[col] = float(np.nanmedian(v)) if v.size and np.isfinite(v).any() \
                    else float("nan")
        out[f"R_min {bound:g} m"] = row
    return out


def policy_totals(recs: Sequence[dict]) -> dict:
    k = sum(r["success_at_1p1"] for r in recs)
    n = sum(r["runs_at_1p1"] for r in recs)
    return dict(behaviour=behaviour(recs), cells=len(recs), flocks=sum(len(r["seeds"]) for r in recs),
                above_hi=sum(s == "above_hi" for r in recs for s in r["dpmin_status"]),
                success_at_1p1=k, runs_at_1p1=n,
                success_rate_at_1p1=k / n if n else float("nan"),
                success_rate_at_1p1_ci=list(wilson(k, n)),
                fragmented_at_1p1=sum(r["fragmented_at_1p1"] for r in recs),
                fragmented_successes=sum(r["fragmented_successes"] for r in recs),
                dpmin_median_m=float(np.median([d for r in recs
                                                for d in r["dpmin_per_flock_m"]])))


#: the factors of a protocol cell, in the order of the tables
FACTORS = ("generator", "n", "obs_sigma", "response", "R_min")


def factor_effects(recs: Sequence[dict]) -> dict:
    """Per factor and level (over the cells holding it; balanced in both protocols, so these
    are the design's main effects): flocks, median D_p,min (+inf ranked above all), the ratio
    of that median to the factor's first level's, and success at 1.1x own D_p,min."""
    out = {}
    for f in FACTORS:
        levels = list(dict.fromkeys(r[f] for r in recs))
        rows, ref = [], None
        for lv in levels:
            sel = [r for r in recs if r[f] == lv]
            d = np.array([x for r in sel for x in r["dpmin_per_flock_m"]], float)
            k = sum(r["success_at_1p1"] for r in sel)
            n = sum(r["runs_at_1p1"] for r in sel)
            med = float(np.median(d))
            ref = med if ref is None else ref
            rows.append(dict(level=lv, flocks=int(d.size), dpmin_median_m=med,
                             dpmin_vs_first=med / ref if math.isfinite(ref) and ref > 0
                             else float("nan"),
                             above_hi=int(np.isinf(d).sum()), success_at_1p1=k, runs_at_1p1=n))
        out[f] = rows
    return out


def compare(values: Sequence[str], pr: Protocol, baselines: Sequence[str], out=None,
            progress: bool = True, lanes: int = 4) -> dict:
    """Every policy and baseline on the suite; per-cell table, per-policy totals and the pooled
    ratios of every policy against each baseline."""
    # one entry per policy (a folder named two ways, e.g. ./policies/X and policies/X, once)
    seen, order, canon = {}, [], {}
    for v in list(baselines) + list(values):
        r = policy_record(v)
        key = (r["policy"], r["digest"], r["label"])
        if key not in seen:
            seen[key] = v
            order.append(v)
        canon[v] = seen[key]
    baselines = list(dict.fromkeys(canon[b] for b in baselines))
    recs = {v: evaluate(v, pr, out, progress, lanes) for v in order}
    label = {v: recs[v][0]["policy"] for v in order}
    table = [dict({k: r[k] for k in ("cell", "generator", "n", "response", "R_min",
                                     "obs_sigma")},
                  policy=label[v], dpmin_median_m=r["dpmin_median_m"],
                  dpmin_per_flock_m=r["dpmin_per_flock_m"],
                  success_at_1p1=r["success_at_1p1"], runs_at_1p1=r["runs_at_1p1"],
                  fragmented_at_1p1=r["fragmented_at_1p1"])
             for v in order for r in recs[v]]
    summary = {}
    for v in order:
        s = dict(policy_totals(recs[v]))
        s["factors"] = factor_effects(recs[v])
        s["against"] = {label[b]: summary_against(recs[v], recs[b])
                        for b in baselines if b != v}
        summary[label[v]] = s
    return dict(protocol=pr.name, version=pr.version, doc=pr.doc,
                cells=len(cells(pr)), flocks_per_cell=pr.flocks,
                baselines=[label[b] for b in baselines], policies=[label[v] for v in order],
                table=table, summary=summary)
