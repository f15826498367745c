"""The pursuer-policy study: D_p,min of every policy and pursuer count k, per
flock size n and approach bound R_min, from dpmin-mode sweeps run one folder per (policy, k).

A sweep's folder holds ``results.parquet`` and ``manifest.json``; the policy, k and whether the
success was strict (``kind = "herding-strict"``: also the pursuer never inside the PZ, issue
13's criterion for optimised policies) are static, so they are read from the manifest's spec,
and R_min from the row (a grid axis) or the spec's preset. ``collect`` stacks the folders into
one table (one row per search: ``policy``, ``n_pursuers``, ``strict``, ``R_min``, ``n``,
``seed``, the search's columns and the metrics of the run at D_p,min, and ``bracket_m`` =
dpmin_m - dpmin_lo_m, the width of the final bracket: D_p,min lies in (dpmin_lo_m, dpmin_m]).

* ``summarise``: per (policy, k, R_min, n): the per-seed D_p,min, the median with a percentile
  bootstrap interval over seeds, the statuses, the widest final bracket, and the constraint
  figures of the runs at D_p,min (least pursuer-bird distance, pursuer in the PZ, fragmented);
* ``pursuer_value``: D(k) / D(1) per policy, bound and n, paired by seed (median of the
  per-seed quotients with its interval), i.e. what the k-th drone is worth as a fraction of
  one drone's D_p,min;
* ``versus``: median(D_policy) / median(D_mwaypoint, k = 1) on the same seeds, with the
  bootstrap interval of the quotient of medians (as ``jaxflock policy eval``);
* ``theorem2_by_k``: eq. (20) with the measured theta (the summed push enters through it),
  tau_e, tau_f over the simulated D_p,min, per k (m-waypoint: the only policy with tau_e, tau_f);
* ``plot``: D_p,min against k (per bound) and against n (per policy);
* ``success_vs_start``: from simulate-mode sweeps over ``start_distance``
  (``sweeps/policies/success_vs_start.toml``), successes per policy, bound and start distance,
  the check that success holds beyond D_p,min (the search's premise).

Command line::

    jaxflock analyse policies DIR [DIR ...] --out OUT [--bootstrap 2000] [--json]

writes OUT/policy_study.csv (the stacked rows, the input of the report's section and of
``jaxflock analyse theorem2``), OUT/policies.json, OUT/policies.png and the tables as .md.
"""
from __future__ import annotations

import glob
import json
import math
import os
from typing import Any, Sequence

import numpy as np

from jaxflock.analysis import common
from jaxflock.fsio import write_csv

__all__ = ["collect", "policy_label", "summarise", "pursuer_value", "versus", "theorem2_by_k", "plot",
           "analyse", "success_vs_start", "STUDY_COLUMNS"]

#: the columns ``collect`` keeps (those present)
STUDY_COLUMNS = ("study", "policy", "n_pursuers", "strict", "R_min", "n", "seed", "dpmin_m",
                 "dpmin_lo_m", "bracket_m", "dpmin_status", "dpmin_evaluations",
                 "dpmin_theorem2_m", "theta_rad", "tau_e_s", "tau_f_s", "herding_distance_m",
                 "min_pursuer_distance_m", "approach_violation_m", "pursuer_entered_pz",
                 "min_pursuer_pz_clearance_m", "min_pursuer_separation_m", "fragmented",
                 "entered_pz", "success", "lo", "hi", "candidates", "tol")
_KEY = ["policy", "n_pursuers", "strict", "R_min", "n"]


#: the shipped trained policies (``policies/NAME/policy.json`` of the source checkout)
SHIPPED = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__)))), "policies")


def policy_label(name: str, theta=None, root: str | None = None) -> str:
    """A study row's policy: ``name``, or for a trained policy's theta (``[base]
    policy.theta``, put there by ``[config] policy = DIR``) the name of the shipped folder
    under ``root`` (default ``SHIPPED``) whose policy.json has that policy and theta, so that
    two trained policies of one kind are told apart (``param-fig17``, ``param-fig16``);
    ``name`` when none matches."""
    if theta is None:
        return name
    th = [float(t) for t in (theta if isinstance(theta, (list, tuple)) else [theta])]
    for f in sorted(glob.glob(os.path.join(root or SHIPPED, "*", "policy.json"))):
        try:
            with open(f) as fh:
                rec = json.load(fh)
        except (OSError, ValueError):
            continue
        if rec.get("policy") == name and [float(t) for t in rec.get("theta", [])] == th:
            return os.path.basename(os.path.dirname(f))
    return name


def _folder_rows(folder: str):
    """One sweep folder's rows with the static settings of its manifest as columns."""
    from jaxflock import presets

    res = os.path.join(folder, "results.parquet")
    man = os.path.join(folder, "manifest.json")
    if not os.path.exists(man):
        raise common.AnalysisError(f"{folder}: no manifest.json (not a sweep folder)")
    if os.path.exists(res) or not os.path.isdir(os.path.join(folder, "parts")):
        df = common.read_table(res)
    else:  # a stopped sweep: its finished parts (each a whole task's searches)
        import pandas as pd

        parts = sorted(glob.glob(os.path.join(folder, "parts", "*.parquet")))
        if not parts:
            raise common.AnalysisError(f"{folder}: no results.parquet and no finished part")
        df = pd.concat([common.read_table(p) for p in parts], ignore_index=True)
    with open(man) as fh:
        spec = json.load(fh)["spec"]
    if spec.get("mode") != "dpmin":
        raise common.AnalysisError(f"{folder}: not a dpmin-mode sweep")
    common.require_columns(df, ["n", "seed", "dpmin_m", "dpmin_lo_m", "dpmin_status"], res)
    cfg, base = spec.get("config", {}), spec.get("base", {})
    df = df.copy()
    df["study"] = os.path.basename(os.path.normpath(folder))
    df["policy"] = policy_label(str(cfg.get("policy", "mwaypoint")),
                                base.get("policy.theta"))
    df["n_pursuers"] = int(cfg.get("n_pursuers", 1))
    df["strict"] = spec.get("kind") == "herding-strict"
    if "R_min" not in df.columns:
        r = base.get("R_min")
        if r is None or r == "R_agg":
            r = presets.get(base.get("preset", "paper-fig17")).get("R_min", 5.0)
        df["R_min"] = float(r)
    for k in ("lo", "hi", "candidates", "tol"):
        df[k] = float(spec["dpmin"][k])
    df["bracket_m"] = df["dpmin_m"] - df["dpmin_lo_m"]
    return df[[c for c in STUDY_COLUMNS if c in df.columns]]


def collect(folders: Sequence[str]):
    """The stacked study table of sweep folders (see the module docstring)."""
    import pandas as pd

    if not folders:
        raise common.AnalysisError("no sweep folders given")
    return pd.concat([_folder_rows(f) for f in folders], ignore_index=True)


def _median_ci(x, B: int, seed: int):
    """(median, percentile-bootstrap interval over the entries) ignoring NaN entries (an
    all-NaN resample is dropped); no interval with fewer than 2 finite entries or B = 0."""
    import warnings

    x = np.asarray(x, float)

    def stat(r):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            return np.nanmedian(r, axis=1)

    ci = common.bootstrap_ci(stat, x, B=B, seed=seed) if B and np.isfinite(x).sum() >= 2 \
        else None
    return (float(np.nanmedian(x)) if np.isfinite(x).any() else float("nan")), ci


def _dist(g) -> np.ndarray:
    """D_p,min of the rows with a search whose every candidate failed (``above_hi``) as +inf:
    such a D_p,min is above the bracket, so it ranks above every measured one in a median (a
    median that lands on one reads '> hi')."""
    d = g["dpmin_m"].to_numpy(float).copy()
    d[(g["dpmin_status"].astype(str) == "above_hi").to_numpy()] = np.inf
    return d


def _groups(df):
    for key, g in df.groupby(_KEY, sort=True):
        yield dict(zip(_KEY, [v.item() if hasattr(v, "item") else v for v in key])), \
            g.sort_values("seed")


def summarise(df, B: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """One dict per (policy, k, strict, R_min, n): see the module docstring. A search whose
    every candidate failed (``above_hi``) counts as D_p,min = +inf (above the bracket) in the
    per-seed list, the median and its interval; the count is ``above_hi``."""
    out = []
    for key, g in _groups(df):
        d = _dist(g)
        med, ci = _median_ci(d, B, seed)
        st = g["dpmin_status"].astype(str)
        at = g[np.isfinite(d)]
        row = dict(key, seeds=[int(s) for s in g["seed"]], dpmin_per_seed_m=[float(x) for x in d],
                   median_m=med, ci_m=ci, ok=int((st == "ok").sum()),
                   below_lo=int((st == "below_lo").sum()), above_hi=int((st == "above_hi").sum()),
                   bracket_max_m=float(np.nanmax(g["bracket_m"])) if np.isfinite(
                       g["bracket_m"]).any() else float("nan"),
                   tol_m=float(g["tol"].iloc[0]) if "tol" in g else float("nan"),
                   lo_m=float(g["lo"].iloc[0]) if "lo" in g else float("nan"),
                   hi_m=float(g["hi"].iloc[0]) if "hi" in g else float("nan"))
        for col, agg, name in (("min_pursuer_distance_m", np.nanmin, "min_pursuer_distance_m"),
                               ("approach_violation_m", np.nanmax, "approach_violation_m"),
                               ("min_pursuer_pz_clearance_m", np.nanmin,
                                "min_pursuer_pz_clearance_m"),
                               ("min_pursuer_separation_m", np.nanmin,
                                "min_pursuer_separation_m")):
            v = at[col].to_numpy(float) if col in at else np.array([])
            row[name] = float(agg(v)) if np.isfinite(v).any() else float("nan")
        for col in ("pursuer_entered_pz", "fragmented"):
            row[col] = int(np.nansum(at[col].to_numpy(float))) if col in at else 0
        t2 = (at["dpmin_theorem2_m"] / at["dpmin_m"]).to_numpy(float) \
            if "dpmin_theorem2_m" in at else np.array([])
        row["theorem2_ratio_median"] = float(np.nanmedian(t2)) if np.isfinite(t2).any() \
            else float("nan")
        out.append(row)
    return out


def _paired(df, num_sel: dict, den_sel: dict):
    """(seeds, D_num, D_den) on the seeds both tables have, by seed."""
    def pick(sel):
        m = np.ones(len(df), bool)
        for k, v in sel.items():
            m &= (df[k] == v).to_numpy()
        g = df[m]
        return pd.Series(_dist(g), index=g["seed"].to_numpy())

    import pandas as pd

    a, b = pick(num_sel), pick(den_sel)
    seeds = sorted(set(a.index) & set(b.index))
    return seeds, a.loc[seeds].to_numpy(float), b.loc[seeds].to_numpy(float)


def pursuer_value(df, B: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """D(k) / D(1) of each policy, bound and n with k > 1, paired by seed: the median of the
    per-seed quotients and its bootstrap interval; ``saving`` = 1 - that (the share of one
    drone's D_p,min that the extra k - 1 drones save)."""
    out = []
    for key, g in _groups(df):
        if key["n_pursuers"] == 1:
            continue
        base = dict(key, n_pursuers=1)
        seeds, dk, d1 = _paired(df, key, base)
        if not seeds:
            continue
        q = dk / d1
        med, ci = _median_ci(q, B, seed)
        out.append(dict(key, k=key["n_pursuers"], seeds=len(seeds), ratio_median=med,
                        ratio_ci=ci, saving=1 - med if math.isfinite(med) else float("nan"),
                        saving_m_median=float(np.nanmedian(d1 - dk)),
                        dpmin_k1_median_m=float(np.nanmedian(d1)),
                        dpmin_k_median_m=float(np.nanmedian(dk)),
                        shorter_on=int(np.sum(dk < d1)), ratios=[float(x) for x in q]))
    return out


def versus(df, reference: str = "mwaypoint", B: int = 2000, seed: int = 0) -> list[dict]:
    """median(D_policy) / median(D_reference) at k = 1 on the paired seeds of each (R_min, n),
    with the bootstrap interval of the quotient of medians (``jaxflock policy eval``'s)."""
    from jaxflock.stats import bootstrap_median

    out = []
    one = df[df["n_pursuers"] == 1]
    for key, g in _groups(one):
        if key["policy"] == reference:
            continue
        ref = dict(policy=reference, n_pursuers=1, R_min=key["R_min"], n=key["n"])
        seeds, dp, dr = _paired(one, {k: key[k] for k in _KEY}, ref)
        if not seeds:
            continue
        mp, mr = float(np.nanmedian(dp)), float(np.nanmedian(dr))
        ci = bootstrap_median(dp, dr, reps=B, seed=seed) if B else None
        out.append(dict(key, reference=reference, seeds=len(seeds), dpmin_median_m=mp,
                        reference_median_m=mr, ratio=mp / mr if mr > 0 else float("nan"),
                        ratio_ci=ci, worse_on=int(np.sum(dp > dr))))
    return out


def theorem2_by_k(df, B: int = 2000, seed: int = 0) -> list[dict[str, Any]]:
    """Eq. (20) / simulated D_p,min per (policy, k, R_min) over the rows that have both (the
    shipped station policies report no tau_e, tau_f: no eq. 20 for them)."""
    from jaxflock.analysis.theorem2 import lag_factor, K_G_TABLE_I

    out = []
    d = df[np.isfinite(df["dpmin_theorem2_m"].to_numpy(float))
           & (df["dpmin_status"].astype(str) == "ok")] if "dpmin_theorem2_m" in df else df[:0]
    for key, g in d.groupby(["policy", "n_pursuers", "R_min"], sort=True):
        r = (g["dpmin_theorem2_m"] / g["dpmin_m"]).to_numpy(float)
        L = np.asarray(lag_factor(K_G_TABLE_I, g["tau_e_s"].to_numpy(float),
                                  g["tau_f_s"].to_numpy(float)), float)
        med, ci = _median_ci(r, B, seed)
        medc, cic = _median_ci(r / L, B, seed)
        out.append(dict(policy=key[0], n_pursuers=int(key[1]), R_min=float(key[2]),
                        rows=int(len(g)), ratio_median=med, ratio_ci=ci,
                        conservative=int(np.sum(r >= 1)), lag_median=float(np.median(L)),
                        lag_corrected_median=medc, lag_corrected_ci=cic,
                        tau_f_over_tau_e=float(np.median(g["tau_f_s"] / g["tau_e_s"])),
                        theta_rad=float(np.median(g["theta_rad"]))))
    return out


def _label(policy: str, strict: bool) -> str:
    return policy + (" (strict)" if strict else "")


def plot(summary: list[dict], path: str, title: str = "") -> str:
    """D_p,min against k (left, n = 16 or the most common n) and against n (right), medians with
    their bootstrap intervals, one line per policy and bound."""
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    ns = [s["n"] for s in summary]
    n0 = 16 if 16 in ns else max(set(ns), key=ns.count)
    styles = {5.0: "-", 8.0: "--"}
    pols = sorted({(s["policy"], s["strict"]) for s in summary})
    colors = {p: f"C{i}" for i, p in enumerate(pols)}

    def err(rows):  # a median above the bracket is not drawn, an open interval only below
        y = np.array([r["median_m"] for r in rows], float)
        lo = np.array([r["ci_m"][0] if r["ci_m"] else r["median_m"] for r in rows], float)
        hi = np.array([r["ci_m"][1] if r["ci_m"] else r["median_m"] for r in rows], float)
        y[~np.isfinite(y)] = np.nan
        hi = np.where(np.isfinite(hi), hi, y)
        return y, np.nan_to_num(np.vstack([y - lo, hi - y]), nan=0.0)

    for ip, (pol, strict) in enumerate(pols):
        dx = 0.05 * (ip - (len(pols) - 1) / 2)  # side by side at one k
        for R in sorted({s["R_min"] for s in summary}):
            rows = sorted([s for s in summary if s["policy"] == pol and s["strict"] == strict
                           and s["R_min"] == R and s["n"] == n0], key=lambda s: s["n_pursuers"])
            if rows:
                y, e = err(rows)
                ax1.errorbar([r["n_pursuers"] + dx for r in rows], y, yerr=e, marker="o",
                             ls=styles.get(R, ":"), color=colors[(pol, strict)], capsize=3,
                             label=f"{_label(pol, strict)}, {R:g} m")
            for k in (1, 2):
                rows = sorted([s for s in summary if s["policy"] == pol and s["strict"] == strict
                               and s["R_min"] == R and s["n_pursuers"] == k],
                              key=lambda s: s["n"])
                if len(rows) >= 2:
                    y, e = err(rows)
                    ax2.errorbar([r["n"] for r in rows], y, yerr=e, marker="o" if k == 1 else "s",
                                 ls=styles.get(R, ":"), color=colors[(pol, strict)], capsize=3,
                                 alpha=1.0 if k == 1 else 0.6,
                                 label=f"{_label(pol, strict)} k={k}, {R:g} m")
    ax1.set_xlabel("pursuers k")
    ax1.set_ylabel("D_p,min (m), median and 95 % interval")
    ax1.set_title(f"n = {n0}")
    ax1.set_xticks(sorted({s["n_pursuers"] for s in summary}))
    ax1.set_yscale("log")
    ax1.legend(fontsize=7)
    ax2.set_xscale("log", base=2)
    ax2.set_yscale("log")
    ax2.set_xlabel("birds n")
    ax2.set_ylabel("D_p,min (m)")
    ax2.set_title("against n (solid 5 m, dashed 8 m bound)")
    if ax2.get_legend_handles_labels()[0]:
        ax2.legend(fontsize=6, ncol=2)
    common.save_figure(fig, path, title)
    return path


def _m(x: float) -> str:
    return "> hi" if x == np.inf else ("n/a" if not math.isfinite(x) else f"{x:.0f}")


def _fmt_ci(ci):
    return "" if not ci else f"[{_m(ci[0])}, {_m(ci[1])}]"


def summary_markdown(summary: list[dict]) -> str:
    from jaxflock.analysis.common import md_table

    rows = []
    for s in summary:
        per = ", ".join(_m(x) for x in s["dpmin_per_seed_m"])
        rows.append([_label(s["policy"], s["strict"]), s["n_pursuers"], f"{s['R_min']:g}", s["n"],
                     f"{_m(s['median_m'])} {_fmt_ci(s['ci_m'])}", per,
                     f"{s['ok']}/{s['below_lo']}/{s['above_hi']}", f"{s['bracket_max_m']:.2f}",
                     f"{s['min_pursuer_distance_m']:.2f}", s["pursuer_entered_pz"],
                     s["fragmented"]])
    return md_table(["policy", "k", "R_min (m)", "n", "D_p,min median [95 % CI] (m)",
                     "per seed (m)", "ok/below lo/above hi", "widest bracket (m)",
                     "least pursuer-bird (m)", "pursuer in PZ", "fragmented"], rows)


def value_markdown(value: list[dict]) -> str:
    from jaxflock.analysis.common import md_table

    rows = [[_label(v["policy"], v["strict"]), f"{v['R_min']:g}", v["n"], v["k"],
             f"{v['dpmin_k1_median_m']:.0f}", f"{v['dpmin_k_median_m']:.0f}",
             f"{v['ratio_median']:.3f} " + ("" if not v["ratio_ci"] else
                                             f"[{v['ratio_ci'][0]:.3f}, {v['ratio_ci'][1]:.3f}]"),
             f"{v['saving']:.2f}", f"{v['shorter_on']}/{v['seeds']}"] for v in value]
    return md_table(["policy", "R_min (m)", "n", "k", "D(1) median (m)", "D(k) median (m)",
                     "D(k)/D(1) per seed, median [95 % CI]", "saved share", "shorter on"], rows)


def analyse(folders: Sequence[str] | None = None, table=None, B: int = 2000, seed: int = 0,
            out: str | None = None) -> dict[str, Any]:
    """Everything above from sweep folders (or an already stacked ``table``); with ``out``,
    writes policy_study.csv, policies.json, policies.png and policies_*.md there."""
    from jaxflock.fsio import atomic_write_text, write_json

    df = collect(folders) if table is None else table
    if table is not None:  # a policy_study.csv: the columns the study reads
        common.require_columns(df, list(_KEY) + ["seed", "dpmin_m", "dpmin_status",
                                                 "bracket_m"], "policy study table")
    summ = summarise(df, B, seed)
    res = dict(rows=int(len(df)), summary=summ, pursuer_value=pursuer_value(df, B, seed),
               versus_mwaypoint=versus(df, "mwaypoint", B, seed),
               theorem2_by_k=theorem2_by_k(df, B, seed), bootstrap=int(B))
    if out:
        os.makedirs(out, exist_ok=True)
        write_csv(os.path.join(out, "policy_study.csv"), df)
        write_json(os.path.join(out, "policies.json"), res, indent=1, default=str)
        atomic_write_text(os.path.join(out, "policies_summary.md"), summary_markdown(summ) + "\n")
        atomic_write_text(os.path.join(out, "policies_value.md"),
                          value_markdown(res["pursuer_value"]) + "\n")
        res["figure"] = plot(summ, os.path.join(out, "policies.png"),
                             "D_p,min per pursuer policy and count")
    return res


def success_vs_start(folders: Sequence[str]) -> dict[str, Any]:
    """Per (policy, strict, R_min, start distance): runs, successes, runs whose pursuer entered
    the PZ, from simulate-mode sweep folders (one per policy). ``windows``: per (policy, strict,
    R_min) the start distances where success fails again above a success (the success set is
    then not of the form [D, inf) and a D_p,min search reports the edge inside its bracket)."""
    import pandas as pd

    parts = []
    for f in folders:
        with open(os.path.join(f, "manifest.json")) as fh:
            spec = json.load(fh)["spec"]
        df = common.read_table(os.path.join(f, "results.parquet"))
        common.require_columns(df, ["start_distance", "R_min", "success"], f)
        df = df.copy()
        df["policy"] = str(spec.get("config", {}).get("policy", "mwaypoint"))
        df["n_pursuers"] = int(spec.get("config", {}).get("n_pursuers", 1))
        df["strict"] = spec.get("kind") == "herding-strict"
        if df["strict"].iloc[0]:
            df["success"] = df["success"].astype(bool) & ~df["pursuer_entered_pz"].astype(bool)
        parts.append(df)
    d = pd.concat(parts, ignore_index=True)
    rows, windows = [], []
    for key, g in d.groupby(["policy", "strict", "n_pursuers", "R_min", "start_distance"],
                            sort=True):
        rows.append(dict(policy=key[0], strict=bool(key[1]), n_pursuers=int(key[2]),
                         R_min=float(key[3]), start_distance_m=float(key[4]), runs=int(len(g)),
                         successes=int(g["success"].astype(bool).sum()),
                         pursuer_entered_pz=int(g["pursuer_entered_pz"].astype(bool).sum())))
    for key, g in pd.DataFrame(rows).groupby(["policy", "strict", "n_pursuers", "R_min"],
                                             sort=True):
        g = g.sort_values("start_distance_m")
        ok = (g["successes"] == g["runs"]).to_numpy()
        first = int(np.argmax(ok)) if ok.any() else len(ok)
        again = [float(x) for x, o in zip(g["start_distance_m"].to_numpy()[first:], ok[first:])
                 if not o]
        windows.append(dict(policy=key[0], strict=bool(key[1]), n_pursuers=int(key[2]),
                            R_min=float(key[3]),
                            first_all_success_m=float(g["start_distance_m"].iloc[first])
                            if ok.any() else float("nan"),
                            fails_again_at_m=again))
    return dict(rows=rows, windows=windows)


def success_markdown(res: dict) -> str:
    """The success counts as a table: one row per start distance, one column per policy/bound."""
    from jaxflock.analysis.common import md_table

    cols = sorted({(r["policy"], r["strict"], r.get("n_pursuers", 1), r["R_min"])
                   for r in res["rows"]}, key=lambda c: (c[3], c[0], c[2]))
    dists = sorted({r["start_distance_m"] for r in res["rows"]})
    cell = {(r["policy"], r["strict"], r.get("n_pursuers", 1), r["R_min"], r["start_distance_m"]): r
            for r in res["rows"]}
    body = []
    for dd in dists:
        line = [f"{dd:g}"]
        for c in cols:
            r = cell.get(c + (dd,))
            line.append("" if r is None else f"{r['successes']}/{r['runs']}"
                        + (f" (PZ {r['pursuer_entered_pz']})" if r["pursuer_entered_pz"] else ""))
        body.append(line)
    return md_table(["start (m)"] + [f"{_label(p, s)}{f' k={k}' if k > 1 else ''} {R:g} m"
                                     for p, s, k, R in cols], body)
