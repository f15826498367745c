"""Theorem 2 (eq. 20) against the simulated D_p,min of a dpmin-mode sweep.

Every row of a dpmin sweep (``sweeps/theorem2.toml``, or any dpmin sweep such as
``sweeps/dpmin_quick.toml``) holds the simulated least start distance ``dpmin_m`` and, from the
run at that distance, eq. (20)'s prediction ``dpmin_theorem2_m`` = R_div cot(theta) (1 + tau_f /
tau_e) with the measured mean heading during ENGAGE ``theta_rad`` and the mean engagement and
flight times ``tau_e_s``, ``tau_f_s``. This script measures their agreement:

* the ratio r = eq. (20) / simulated: median, quartiles (IQR), min/max, the share of rows where
  eq. (20) is conservative (r >= 1), and a percentile bootstrap interval of the median;
* the same per value of every input the sweep varies (k_p, R_agg, tau_e, n, ...);
* where it fails and why. Theorem 2 rests on instantaneous switching (eq. 19): the flock is on
  v_d^par during an engagement and back on v_d at once when it ends. The real centroid velocity
  relaxes with time constant 1/k_g (eq. 14-15), so the flock keeps turning after an engagement
  and has not reached v_d^par when a short one ends. In the periodic steady state of the
  first-order model  e' = -k_g e + F_p 1[engaged]  (e = v_cg - v_d), the lateral displacement per
  cycle is F_p tau_e / k_g (the DC gain: the same as with instantaneous switching), but the part
  that eq. (20) counts, the displacement *during* ENGAGE at the measured mean heading, is only

      int_engage e dt = (F_p / k_g) [tau_e - (1 - u)(1 - e^-a) / k_g],
      a = k_g tau_e,  b = k_g tau_f,  u = (1 - e^-a) e^-b / (1 - e^-(a+b)),

  so eq. (20) with the measured theta over-predicts by the *lag factor*

      L(a, b) = a / (a - (1 - u)(1 - e^-a)),   1 <= L <= 1 + tau_f / tau_e,

  L -> 1 for k_g tau_e >> 1 (instantaneous switching) and L -> 1 + tau_f/tau_e for
  k_g (tau_e + tau_f) << 1 (the heading barely changes over a cycle). The script reports L per
  row (no free parameter: k_g and the measured tau_e, tau_f) and the lag-corrected ratio
  r / L; what remains is what the pulse model leaves out (the approach before the first
  engagement, the PZ criterion vs the line through x_div, the along-track slowing).
  Nothing here tunes the simulation towards eq. (20).

Python::

    from jaxflock.analysis.theorem2 import check, lag_factor, plot_check
    out = check(df)                         # dict: overall, lag_corrected, groups, failures...

Command line (bad input: one line on stderr, exit 2)::

    jaxflock analyse theorem2 RESULTS.parquet --out DIR [--bootstrap 2000] [--seed 0]
        [--k-g 0.2] [--json]

writes DIR/theorem2.png (the scatter), DIR/theorem2.json, DIR/theorem2_groups.csv and .md.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from jaxflock import paper
from jaxflock.analysis import common
from jaxflock.fsio import atomic_write_text, write_json
from jaxflock.fsio import write_csv




__all__ = ["REQUIRED", "INPUTS", "lag_factor", "ratio_stats", "check", "check_table",
           "plot_check", "groups_markdown", "write_outputs"]

#: columns a dpmin sweep's results must have
REQUIRED = ("dpmin_m", "dpmin_theorem2_m", "theta_rad", "tau_e_s", "tau_f_s")
#: inputs whose values the statistics are broken down by, when a sweep varies them
INPUTS = ("n", "n_pursuers", "policy", "k_p", "R_agg", "R_min", "tau_e", "k_g", "k_s", "k_a", "R_fear", "v_p_max",
          "delta_w", "t_samp_max", "s", "R_PZ", "shape", "preset", "fly_path")
#: above this median share of FLY time with a bird under eq. (5) the pulse premise of eq. (19)
#: (no stimulus during tau_f) fails, and with it the lag model (it assumes no push while flying)
PUSH_PREMISE = 0.1
#: Table I's k_g (1/s), used when the results have no k_g column
K_G_TABLE_I = paper.TABLE_I["k_g"]
#: bins of the measured heading theta (rad) for the breakdown
THETA_BINS = (0.0, 0.25, 0.5, 1.0, math.pi / 2 + 1e-9)
#: the small-angle regime of the pulse model (rad)
SMALL_ANGLE = 0.5


def lag_factor(k_g, tau_e, tau_f):
    """Over-prediction of eq. (20) by the first-order lag of the CG (see the module docstring).

    Args:
      k_g: (...) 1/s. tau_e, tau_f: (...) mean engagement and flight times, s (broadcast).

    Returns:
      (...) L(k_g tau_e, k_g tau_f) in [1, 1 + tau_f / tau_e]; NaN where an input is not
      finite or tau_e <= 0.
    """
    k_g, tau_e, tau_f = np.broadcast_arrays(*(np.asarray(v, float) for v in (k_g, tau_e, tau_f)))
    ok = np.isfinite(k_g) & np.isfinite(tau_e) & np.isfinite(tau_f) & (k_g > 0) & (tau_e > 0) \
        & (tau_f >= 0)
    a = np.where(ok, k_g * tau_e, 1.0)
    b = np.where(ok, k_g * tau_f, 1.0)
    ea = -np.expm1(-a)                       # 1 - e^-a
    u = ea * np.exp(-b) / -np.expm1(-(a + b))
    L = a / (a - (1.0 - u) * ea)
    return np.where(ok, L, np.nan)


def ratio_stats(r, B: int = 2000, seed: int = 0, level: float = 0.95) -> dict[str, Any]:
    """Summary of a sample of ratios: count, median (bootstrap CI), IQR, min/max, geometric
    mean, shares conservative (r >= 1) and within 10 % and 25 % of 1."""
    r = np.asarray(r, float)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return dict(count=0)
    out: dict[str, Any] = dict(count=int(r.size))
    out.update(common.quantiles(r))
    out["median_ci"] = common.bootstrap_ci(lambda s: np.median(s, axis=1), r, B, seed, level)
    out["geometric_mean"] = float(np.exp(np.mean(np.log(r)))) if np.all(r > 0) else float("nan")
    out["frac_conservative"] = float(np.mean(r >= 1.0))
    out["frac_within_10pct"] = float(np.mean(np.abs(r - 1.0) <= 0.10))
    out["frac_within_25pct"] = float(np.mean(np.abs(r - 1.0) <= 0.25))
    out["level"] = level
    return out


def _usable(df, path="results"):
    """Rows with a simulated D_p,min (status ok) and a finite eq. (20); notes on the rest."""
    common.require_columns(df, REQUIRED, path)
    notes = []
    keep = np.ones(len(df), bool)
    if "dpmin_status" in df.columns:
        st = df["dpmin_status"].astype(str).to_numpy()
        for s, why in (("above_hi", "no success up to the search's hi (D_p,min unknown)"),
                       ("below_lo", "success from the search's lo (D_p,min only bounded above)")):
            k = st == s
            if k.any():
                notes.append(f"{int(k.sum())} rows with dpmin_status={s} left out: {why}")
        keep &= st == "ok"
    sim = df["dpmin_m"].to_numpy(float)
    pred = df["dpmin_theorem2_m"].to_numpy(float)
    bad = keep & ~(np.isfinite(sim) & np.isfinite(pred) & (sim > 0) & (pred > 0))
    if bad.any():
        notes.append(f"{int(bad.sum())} rows without a finite eq. (20) or D_p,min left out "
                     f"(no engagement measured in the run at D_p,min)")
    keep &= ~bad
    return keep, notes



def _group_row(col, value, g, B, seed, level) -> dict:
    """The breakdown row of one group of rows: the ratio's statistics and medians."""
    s = ratio_stats(g["ratio"], B, seed, level)
    return dict(
        input=col, value=value, rows=int(len(g)),
        ratio_median=s["median"], ratio_q25=s["q25"], ratio_q75=s["q75"],
        ratio_median_ci=s["median_ci"], lag_median=float(np.median(g["lag_factor"])),
        corrected_median=float(np.median(g["ratio_lag_corrected"])),
        tau_f_over_tau_e_median=float(np.median(g["tau_f_over_tau_e"])),
        theta_median_rad=float(np.median(g["theta_rad"])),
        dpmin_median_m=float(np.median(g["dpmin_m"])),
        eq20_median_m=float(np.median(g["dpmin_theorem2_m"])))

def check(df, k_g: float | None = None, B: int = 2000, seed: int = 0, level: float = 0.95,
          path: str = "results") -> dict[str, Any]:
    """Eq. (20) against the simulated D_p,min, row by row.

    Args:
      df: a dpmin sweep's results (DataFrame with ``REQUIRED`` columns; ``dpmin_status``,
        ``k_g`` and the inputs of ``INPUTS`` used when present).
      k_g: the k_g (1/s) of rows without a ``k_g`` column (default Table I, 0.2).
      B, seed, level: bootstrap of the medians.
      path: name of the table in messages.

    Returns:
      dict: ``rows`` (used), ``rows_total``, ``notes``, ``overall`` (ratio_stats of
      eq. 20 / simulated), ``lag`` (ratio_stats of the lag factor L), ``lag_corrected``
      (ratio_stats of ratio / L), ``spearman_ratio_vs_lag`` (rank correlation, p-value),
      ``groups`` (per input value), ``failures`` (non-conservative rows, the worst rows),
      ``table`` (the per-row DataFrame used for the figure), ``k_g``.
    """
    import pandas as pd

    keep, notes = _usable(df, path)
    if keep.sum() == 0:
        raise common.AnalysisError(f"no usable rows in {path} (need dpmin_status ok and a "
                                   f"finite dpmin_theorem2_m)")
    d = df.loc[keep].copy().reset_index(drop=True)
    if "k_g" in d.columns:
        kg = pd.to_numeric(d["k_g"], errors="coerce").to_numpy(float)
    else:
        kg = np.full(len(d), K_G_TABLE_I if k_g is None else float(k_g))
        notes.append(f"no k_g column: k_g = {kg[0]:g} 1/s for every row"
                     + (" (Table I)" if k_g is None else ""))
    d["k_g_used"] = kg
    d["ratio"] = d["dpmin_theorem2_m"].to_numpy(float) / d["dpmin_m"].to_numpy(float)
    d["tau_f_over_tau_e"] = d["tau_f_s"] / d["tau_e_s"]
    d["kg_tau_e"] = kg * d["tau_e_s"]
    d["kg_tau_f"] = kg * d["tau_f_s"]
    d["lag_factor"] = lag_factor(kg, d["tau_e_s"], d["tau_f_s"])
    d["ratio_lag_corrected"] = d["ratio"] / d["lag_factor"]
    d["dpmin_theorem2_lag_m"] = d["dpmin_theorem2_m"] / d["lag_factor"]
    # the instantaneous-switching limits: theta alone (tau_f -> 0) gives R_div cot(theta)
    d["dpmin_eq20_no_flight_m"] = d["dpmin_theorem2_m"] / (1.0 + d["tau_f_over_tau_e"])

    out: dict[str, Any] = dict(results=path, rows=int(len(d)), rows_total=int(len(df)),
                               notes=notes, level=level, bootstrap=int(B), seed=seed)
    out["overall"] = ratio_stats(d["ratio"], B, seed, level)
    out["lag"] = ratio_stats(d["lag_factor"], B, seed, level)
    out["lag_corrected"] = ratio_stats(d["ratio_lag_corrected"], B, seed, level)
    out["tau_f_over_tau_e"] = common.quantiles(d["tau_f_over_tau_e"])
    out["kg_tau_e"] = common.quantiles(d["kg_tau_e"])
    out["theta_rad"] = common.quantiles(d["theta_rad"])
    out["k_g"] = float(np.median(kg))
    if len(d) >= 3 and np.ptp(d["lag_factor"]) > 0 and np.ptp(d["ratio"]) > 0:
        from scipy.stats import spearmanr  # heavy: imported on use

        rho, pval = spearmanr(d["lag_factor"], d["ratio"])
        out["spearman_ratio_vs_lag"] = dict(rho=float(rho), p=float(pval))
    else:
        out["spearman_ratio_vs_lag"] = None

    groups = []
    for col in INPUTS:
        if col not in d.columns or d[col].nunique(dropna=True) < 2:
            continue
        for val, g in d.groupby(col, sort=True):
            groups.append(_group_row(col, val.item() if hasattr(val, "item") else val, g,
                                     B, seed, level))
    # the small-angle regime of the pulse model against strong pushes (binned measured theta)
    bins = THETA_BINS
    lab = np.digitize(d["theta_rad"].to_numpy(float), bins[1:-1])
    for k in range(len(bins) - 1):
        g = d[lab == k]
        if len(g) == 0:
            continue
        groups.append(_group_row("theta_rad", f"[{bins[k]:.2f}, {bins[k + 1]:.2f})", g,
                                 B, seed, level))
    out["groups"] = groups
    small = d[d["theta_rad"] < SMALL_ANGLE]
    out["small_angle"] = dict(theta_below=SMALL_ANGLE, rows=int(len(small)),
                              overall=ratio_stats(small["ratio"], B, seed, level),
                              lag_corrected=ratio_stats(small["ratio_lag_corrected"], B, seed,
                                                        level))

    varied = [c for c in INPUTS if c in d.columns and d[c].nunique(dropna=True) >= 2]
    nonc = d[d["ratio"] < 1.0]
    worst = d.iloc[np.argsort(-np.abs(np.log(d["ratio"].to_numpy(float))))[:5]]
    cols = ["scenario_id", "seed"] + varied + ["dpmin_m", "dpmin_theorem2_m", "ratio",
                                               "lag_factor", "theta_rad", "tau_e_s", "tau_f_s"]
    cols = [c for c in cols if c in d.columns]
    th_all = df["theta_rad"].to_numpy(float)
    out["failures"] = dict(
        non_conservative=int(len(nonc)), non_conservative_frac=float(len(nonc) / len(d)),
        non_conservative_theta=common.quantiles(nonc["theta_rad"]) if len(nonc) else None,
        non_conservative_dpmin_m=common.quantiles(nonc["dpmin_m"]) if len(nonc) else None,
        conservative_theta=common.quantiles(d.loc[d["ratio"] >= 1.0, "theta_rad"])
        if (d["ratio"] >= 1.0).any() else None,
        theta_beyond_right_angle=int(np.sum(np.isfinite(th_all) & (th_all > math.pi / 2))),
        over_25pct=int((d["ratio"] > 1.25).sum()),
        worst=[{k: (v.item() if hasattr(v, "item") else v) for k, v in r.items()}
               for r in worst[cols].to_dict("records")],
        non_conservative_rows=[{k: (v.item() if hasattr(v, "item") else v) for k, v in r.items()}
                               for r in nonc[cols].head(20).to_dict("records")])
    out["varied"] = varied
    if "fly_push_fraction" in d.columns and d["fly_push_fraction"].notna().any():
        out["fly_push_fraction"] = common.quantiles(d["fly_push_fraction"].dropna())
    if "dpmin_eq18_m" in d.columns and d["dpmin_eq18_m"].notna().any():
        out["eq18_over_sim"] = common.quantiles((d["dpmin_eq18_m"] / d["dpmin_m"]).dropna())
    out["findings"] = _findings(out)
    out["table"] = d
    return out


def _findings(out) -> list[str]:
    o, c, L = out["overall"], out["lag_corrected"], out["lag"]
    lines = [
        f"eq. (20) / simulated D_p,min: median {common.fmt_ci(o['median'], o['median_ci'])} "
        f"({int(o['level'] * 100)} % bootstrap CI), IQR {o['q25']:.2f}-{o['q75']:.2f}, range "
        f"{o['min']:.2f}-{o['max']:.2f} over {o['count']} rows; conservative (>= 1) in "
        f"{100 * o['frac_conservative']:.0f} % of rows, within 25 % of the simulation in "
        f"{100 * o['frac_within_25pct']:.0f} %.",
        f"first-order lag factor L(k_g tau_e, k_g tau_f) (parameter-free): median "
        f"{L['median']:.2f} (IQR {L['q25']:.2f}-{L['q75']:.2f}); k_g tau_e median "
        f"{out['kg_tau_e']['median']:.2f}, tau_f/tau_e median {out['tau_f_over_tau_e']['median']:.2f}.",
        f"lag-corrected ratio (eq. 20 / L / simulated): median "
        f"{common.fmt_ci(c['median'], c['median_ci'])}, IQR {c['q25']:.2f}-{c['q75']:.2f}.",
    ]
    fp = out.get("fly_push_fraction")
    if fp:
        held = fp["max"] <= PUSH_PREMISE
        mixed = fp["min"] <= PUSH_PREMISE < fp["max"]
        lines.append(
            f"share of FLY time with a bird under eq. (5) (fly_push_fraction): median "
            f"{fp['median']:.2f} (range {fp['min']:.2f}-{fp['max']:.2f}): eq. (19)'s premise "
            + ("(no stimulus between engagements) holds, and the lag model applies."
               if held else
               f"(no stimulus between engagements) holds only in the rows at or below "
               f"{PUSH_PREMISE:g}, and the lag model applies to those "
               f"alone: read the fly_path breakdown, not the pooled medians." if mixed else
               "(no stimulus between engagements) fails: the pursuer pushes while it flies, the "
               "lag model (which assumes it does not) does not apply, and 1 + tau_f/tau_e "
               "over-counts a stimulus-free flight (docs/theorem2.md)."))
    e18 = out.get("eq18_over_sim")
    if e18:
        lines.append(f"eq. (18) with rho_F / simulated D_p,min: median {e18['median']:.2f} "
                     f"(range {e18['min']:.2f}-{e18['max']:.2f}).")
    sp = out.get("spearman_ratio_vs_lag")
    if sp:
        lines.append(f"Spearman rank correlation of the ratio with L: {sp['rho']:.2f} "
                     f"(p = {sp['p']:.2g}).")
    sa = out["small_angle"]
    if sa["rows"] and sa["rows"] < out["rows"]:
        lines.append(f"small-angle rows (theta < {sa['theta_below']:g} rad, {sa['rows']} rows): "
                     f"ratio median {common.fmt_ci(sa['overall']['median'], sa['overall']['median_ci'])}, "
                     f"lag-corrected {common.fmt_ci(sa['lag_corrected']['median'], sa['lag_corrected']['median_ci'])} "
                     f"(IQR {sa['lag_corrected']['q25']:.2f}-{sa['lag_corrected']['q75']:.2f}).")
    f = out["failures"]
    if f["non_conservative"]:
        th, dm = f["non_conservative_theta"], f["non_conservative_dpmin_m"]
        ct = f["conservative_theta"]
        lines.append(
            f"eq. (20) is below the simulated D_p,min (not conservative) in "
            f"{f['non_conservative']} of {out['rows']} rows: strong pushes, measured theta "
            f"{th['min']:.2f}-{th['max']:.2f} rad (median {th['median']:.2f}"
            + (f"; conservative rows: median {ct['median']:.2f}" if ct else "")
            + f"), simulated D_p,min {dm['min']:.0f}-{dm['max']:.0f} m. There eq. (20)'s "
            f"R_div cot(theta) tends to 0, while the simulated flock still needs the distance "
            f"flown before the first engagement and during the turn-in (the CG reaches its "
            f"heading only after about 1/k_g); eq. (20) has no such transient.")
    else:
        lines.append("eq. (20) is never below the simulated D_p,min (always conservative).")
    if f["theta_beyond_right_angle"]:
        lines.append(f"{f['theta_beyond_right_angle']} rows have a mean heading beyond pi/2 "
                     f"(the flock turned back): eq. (20) is undefined there.")
    # the input with the largest spread of group medians
    best = None
    for col in out["varied"]:
        g = [x for x in out["groups"] if x["input"] == col]
        meds = [x["ratio_median"] for x in g]
        if len(meds) >= 2:
            spread = max(meds) - min(meds)
            if best is None or spread > best[0]:
                best = (spread, col, g)
    if best:
        _, col, g = best
        parts = ", ".join(f"{x['value']}: {x['ratio_median']:.2f} (L {x['lag_median']:.2f})"
                          for x in g)
        lines.append(f"the ratio varies most with {col}: median per value {parts}.")
    return lines


def check_table(path: str, **kw) -> dict[str, Any]:
    """``check`` on a results file (.parquet or .csv)."""
    return check(common.read_table(path), path=path, **kw)


def plot_check(out: dict[str, Any], path: str, title: str | None = None) -> str:
    """Two panels: (a) eq. (20) against the simulated D_p,min, log-log (y = x: agreement; colour:
    measured tau_f / tau_e; crosses: eq. 20 divided by the lag factor L), (b) the ratio against
    L (y = x: the first-order lag explains the whole disagreement; colour: measured theta).
    PNG at ``path``."""
    import matplotlib.pyplot as plt

    d = out["table"]
    sim = d["dpmin_m"].to_numpy(float)
    pred = d["dpmin_theorem2_m"].to_numpy(float)
    cval = d["tau_f_over_tau_e"].to_numpy(float)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.6))
    sc = ax.scatter(sim, pred, c=cval, cmap="viridis", s=16, alpha=0.8, edgecolors="none")
    ax.scatter(sim, d["dpmin_theorem2_lag_m"], s=10, marker="x", color="C3", alpha=0.5,
               label="eq. (20) / lag factor L")
    allv = np.concatenate([sim, pred, d["dpmin_theorem2_lag_m"].to_numpy(float)])
    allv = allv[np.isfinite(allv) & (allv > 0)]
    lo, hi = float(allv.min()) / 1.3, float(allv.max()) * 1.3
    ax.plot([lo, hi], [lo, hi], "k-", lw=0.8, label="y = x (agreement)")
    ax.plot([lo, hi], [2 * lo, 2 * hi], "k:", lw=0.8, label="y = 2x")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlim(lo, hi)
    ax.set_ylim(lo, hi)
    ax.set_xlabel("simulated D_p,min (m)")
    ax.set_ylabel("Theorem 2, eq. (20) (m)")
    o = out["overall"]
    ax.set_title(f"(a) eq. (20) vs simulation: median ratio {o['median']:.2f} "
                 f"(IQR {o['q25']:.2f}-{o['q75']:.2f}), {o['count']} rows", fontsize=9)
    fig.colorbar(sc, ax=ax, label="measured tau_f / tau_e")
    ax.legend(fontsize=7, loc="upper left")
    ax.grid(alpha=0.3)
    L = d["lag_factor"].to_numpy(float)
    r = d["ratio"].to_numpy(float)
    colour = d["theta_rad"].to_numpy(float)
    sc2 = ax2.scatter(L, r, c=colour, cmap="plasma", s=16, alpha=0.8, edgecolors="none")
    g = np.linspace(min(1.0, L.min(), r.min()) * 0.95, max(L.max(), r.max()) * 1.05, 10)
    ax2.plot(g, g, "k-", lw=0.8, label="ratio = L (lag explains all)")
    ax2.axhline(1.0, color="0.5", ls="--", lw=0.8, label="ratio = 1")
    ax2.set_xlabel("first-order lag factor L(k_g tau_e, k_g tau_f)")
    ax2.set_ylabel("eq. (20) / simulated D_p,min")
    c = out["lag_corrected"]
    ax2.set_title(f"(b) ratio vs CG-lag model: corrected median {c['median']:.2f}", fontsize=9)
    fig.colorbar(sc2, ax=ax2, label="measured theta (rad)")
    ax2.legend(fontsize=7, loc="upper left")
    ax2.grid(alpha=0.3)
    return common.save_figure(fig, path, title)


def groups_markdown(out: dict[str, Any]) -> str:
    """The per-input breakdown as a Markdown table."""
    lines = ["| input | value | rows | ratio median [95 % CI] | IQR | lag L median | "
             "corrected median | τ_f/τ_e | θ (rad) | sim D_p,min (m) | eq. 20 (m) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for g in out["groups"]:
        lines.append(
            f"| {g['input']} | {g['value']} | {g['rows']} | "
            f"{common.fmt_ci(g['ratio_median'], g['ratio_median_ci'])} | "
            f"{g['ratio_q25']:.2f}-{g['ratio_q75']:.2f} | {g['lag_median']:.2f} | "
            f"{g['corrected_median']:.2f} | {g['tau_f_over_tau_e_median']:.2f} | "
            f"{g['theta_median_rad']:.3f} | {g['dpmin_median_m']:.0f} | {g['eq20_median_m']:.0f} |")
    return "\n".join(lines) + "\n"


def write_outputs(out: dict[str, Any], out_dir: str, title: str | None = None,
                  figure: bool = True) -> dict[str, str]:
    """theorem2.png (unless ``figure`` is False), theorem2.json, theorem2_groups.csv/.md and
    theorem2_rows.csv in out_dir; returns their paths by role."""
    import pandas as pd

    os.makedirs(out_dir, exist_ok=True)
    files = {}
    if figure:
        files["figure"] = plot_check(out, os.path.join(out_dir, "theorem2.png"), title)
    body = {k: v for k, v in out.items() if k != "table"}
    files["json"] = os.path.join(out_dir, "theorem2.json")
    write_json(files["json"], body, indent=2)
    files["groups_csv"] = os.path.join(out_dir, "theorem2_groups.csv")
    write_csv(files["groups_csv"], pd.DataFrame(out["groups"]))
    files["groups_md"] = os.path.join(out_dir, "theorem2_groups.md")
    atomic_write_text(files["groups_md"], groups_markdown(out))
    files["rows_csv"] = os.path.join(out_dir, "theorem2_rows.csv")
    write_csv(files["rows_csv"], out["table"])
    return files





def kg_table(df) -> list[dict]:
    """Theorem 2 on the k_g axis, per FLY reading: one dict per (fly_path, k_g) of a dpmin
    table with ``fly_path``, ``k_g``, ``dpmin_m``, ``dpmin_theorem2_m``, ``dpmin_eq18_m``,
    ``tau_e_s``, ``tau_f_s``, ``fly_push_fraction``: the searches that found a D_p,min, and the
    medians over seeds of D_p,min, eq.20/sim, the lag factor L, eq.20/L/sim, 1 + tau_f/tau_e,
    eq.18/sim and fly_push_fraction. The lag model explains eq.20/sim where eq.20/L/sim is
    near 1; where the pursuer pushes while it flies, eq.20/sim follows 1 + tau_f/tau_e instead."""
    import pandas as pd

    common.require_columns(df, ["fly_path", "k_g", "dpmin_m", "dpmin_theorem2_m", "tau_e_s",
                                "tau_f_s", "fly_push_fraction"], "k_g table")
    d = pd.DataFrame(df)
    if "dpmin_status" in d:
        d = d[d["dpmin_status"] == "ok"]
    d = d.assign(eq20_sim=d["dpmin_theorem2_m"] / d["dpmin_m"],
                 L=lag_factor(d["k_g"].to_numpy(float), d["tau_e_s"].to_numpy(float),
                              d["tau_f_s"].to_numpy(float)),
                 one_plus=1.0 + d["tau_f_s"] / d["tau_e_s"])
    d = d.assign(eq20_L_sim=d["eq20_sim"] / d["L"])
    if "dpmin_eq18_m" in d:
        d = d.assign(eq18_sim=d["dpmin_eq18_m"] / d["dpmin_m"])
    out = []
    for (fly, k_g), g in d.groupby(["fly_path", "k_g"], sort=True):
        row = dict(fly_path=str(fly), k_g=float(k_g), searches=int(len(g)))
        for c in ("dpmin_m", "eq20_sim", "L", "eq20_L_sim", "one_plus", "eq18_sim",
                  "fly_push_fraction"):
            row[c] = float(np.nanmedian(g[c])) if c in g and len(g) else float("nan")
        out.append(row)
    return out
