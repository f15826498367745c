"""The robustness study: success rates (Wilson 95 % intervals) of each pursuer
policy against the flock's response model, the herder's belief of k_p, the tracker's position
noise and the wind, one axis at a time around a nominal point.

Input: a folder of sweep outputs (``jaxflock sweep sweeps/robustness/NAME.toml --out
DIR/NAME``), each with ``manifest.json`` (its spec: the policy and the response model are
[config] keys) and ``results.parquet``. A row's axis is read from its values: a response model
other than ``paper`` -> ``response``; ``belief.k_p`` other than the truth ``k_p`` -> ``belief``;
``obs.sigma`` > 0 -> ``sigma``; ``wind.speed`` > 0 -> ``wind``; else ``nominal``.

Outputs (``write``): ``robustness.csv`` / ``.md`` (one row per policy and point: successes,
runs, rate, Wilson interval, the true breaks of the herder's approach bound (the mean fraction
of steps, the largest shortfall), the fraction of runs that diverted the flock (reached the line,
no bird in the PZ, no fragmentation: success without the approach-bound condition), the
fraction of runs whose pursuer came inside the bound the
*true* gains give (the spec's ``R_min`` reading with the truth: a belief that underestimates k_p
plans a closer bound), the median herding distance),
``robustness.json`` (the table, per policy its start multiple, worst point per axis, D_p,min
shift and where it breaks) and one figure per
axis (``robustness_{response,belief,sigma,wind}.png``).

Margin-fair by construction, not by a score: each policy starts from the same multiple
(1.2x) of its *own* nominal D_p,min (``sweeps/robustness/*.toml``; the nominal values from
``sweeps/robustness_dpmin/``), so a success rate compares how each policy copes with the same
relative room, and ``per_policy`` reports, per policy and axis, the success at that start, the
worst point and the shift of D_p,min (median at the point / nominal median) where the dpmin
study measured it. There is no single ranking: a policy can lose on one axis what it keeps on
another. ``start_multiple`` is the start over the policy's nominal D_p,min (needs the dpmin
folder); ``equal_margins`` says whether every policy's multiple lies within 5 % of the others'.
A policy *breaks* at a point where its rate's Wilson upper bound falls below 0.5.
"""
from __future__ import annotations

import glob
import json
import math
import os
from typing import Any

import numpy as np

from jaxflock.analysis.common import AnalysisError, read_table, save_figure
from jaxflock.fsio import write_csv
from jaxflock.stats import wilson

__all__ = ["load", "summarise", "per_policy", "write", "AXES", "wilson", "dpmin_summary",
           "markdown", "dpmin_markdown", "pivot_markdown", "policies_markdown",
           "equal_margins"]

AXES = ("response", "belief", "sigma", "wind")
#: the truth's k_p (Table I) when a results table has no k_p column
_K_P = 10.0
#: the world's tolerance on the approach bound (success needs it kept within this), m
APPROACH_TOL = 0.01


def _label(config: dict, base: dict) -> str:
    pol = str(config.get("policy", "mwaypoint"))
    if pol in ("param", "mlp") and "policy.theta" in base:
        return f"{pol} (trained)"
    return pol


def load(folder: str, mode: str = "simulate"):
    """Every sweep output of ``mode`` (simulate | dpmin) under ``folder`` as one DataFrame with
    ``policy``, ``response``, ``axis`` and ``value`` columns added."""
    import pandas as pd

    from jaxflock import presets

    parts = []
    for man in sorted(glob.glob(os.path.join(folder, "*", "manifest.json"))):
        d = os.path.dirname(man)
        res = os.path.join(d, "results.parquet")
        if not os.path.exists(res):
            continue
        with open(man) as fh:
            spec = json.load(fh).get("spec", {})
        if spec.get("mode", "simulate") != mode:
            continue
        config, base = spec.get("config", {}), spec.get("base", {})
        df = read_table(res)
        # the approach bound eq. (13) reading with the *true* gains (the herder's own bound, the
        # row's R_min, comes from its belief): how often the pursuer came inside it
        reading = base.get("R_min")
        truth = {k: base[k] for k in ("k_p", "k_s", "R_safe", "R_com", "R_agg") if k in base}
        df["true_R_min_m"] = (presets.approach_bound(reading, truth) if isinstance(reading, str)
                              else float(reading) if reading is not None else np.nan)
        df["policy"] = _label(config, base)
        df["response"] = str(config.get("response", "paper"))
        df["source"] = os.path.basename(d)
        parts.append(df)
    if not parts:
        raise AnalysisError(f"{folder}: no {mode} sweep output (*/manifest.json + "
                            f"results.parquet)")
    df = pd.concat(parts, ignore_index=True)
    for col, default in (("belief.k_p", np.nan), ("obs.sigma", 0.0), ("wind.speed", 0.0),
                         ("wind.heading_deg", 0.0), ("k_p", _K_P)):
        if col not in df.columns:
            df[col] = default
        df[col] = df[col].astype(float).fillna(default if not np.isnan(default) else _K_P)
    for col in ("approach_break_fraction", "approach_violation_m", "herding_distance_m",
                "min_pursuer_distance_m"):
        if col not in df.columns:
            df[col] = np.nan
    resp = df["response"].to_numpy()
    kb = df["belief.k_p"].to_numpy(float)
    kp = df["k_p"].to_numpy(float)
    sg = df["obs.sigma"].to_numpy(float)
    ws = df["wind.speed"].to_numpy(float)
    wh = df["wind.heading_deg"].to_numpy(float)
    ax = np.where(resp != "paper", "response",
                  np.where(~np.isclose(kb, kp), "belief",
                           np.where(sg > 0, "sigma", np.where(ws > 0, "wind", "nominal"))))
    val = []
    for a, r, b, k, s, w, h in zip(ax, resp, kb, kp, sg, ws, wh):
        val.append(r if a == "response" else f"x{b / k:.2f}" if a == "belief" else
                   f"{s:g} m" if a == "sigma" else f"{w:g} m/s to {h:g} deg" if a == "wind"
                   else "nominal")
    df["axis"] = ax
    df["value"] = val
    df["x"] = np.select([ax == "belief", ax == "sigma", ax == "wind"], [kb / kp, sg, ws], 0.0)
    return df


def summarise(df) -> list[dict[str, Any]]:
    """One dict per (policy, axis, value): runs, successes, rate, Wilson interval, the true
    approach-bound breaks (mean fraction of steps, largest violation), median herding distance."""
    rows = []
    for (pol, axis, value), g in df.groupby(["policy", "axis", "value"], sort=False):
        n = int(len(g))
        k = int(np.sum(g["success"].astype(bool)))
        lo, hi = wilson(k, n)
        hd = g["herding_distance_m"].to_numpy(float)
        # diverted: the flock reached the line, no bird in the PZ, not fragmented (success
        # without the approach-bound condition: what a noisy tracker costs beyond the bound)
        div = (g["reached_line"].astype(bool) & ~g["entered_pz"].astype(bool)
               & ~g["fragmented"].astype(bool)) if "reached_line" in g else g["success"]
        inside = g["min_pursuer_distance_m"].to_numpy(float) < g["true_R_min_m"].to_numpy(
            float) - APPROACH_TOL
        rows.append(dict(policy=pol, axis=axis, value=value, x=float(g["x"].iloc[0]),
                         heading_deg=float(g["wind.heading_deg"].iloc[0]), runs=n,
                         successes=k, rate=k / n, lo=lo, hi=hi,
                         diverted=float(np.mean(div.astype(bool))),
                         break_fraction=float(np.nanmean(g["approach_break_fraction"])),
                         max_violation_m=float(np.nanmax(g["approach_violation_m"])),
                         inside_true_bound=float(np.mean(inside)),
                         herding_m=float(np.nanmedian(hd)) if np.any(np.isfinite(hd))
                         else float("nan"),
                         start_m=float(np.nanmedian(g["start_distance_m"].to_numpy(float)))
                         if "start_distance_m" in g else float("nan")))
    order = {a: i for i, a in enumerate(("nominal",) + AXES)}
    rows.sort(key=lambda r: (r["policy"], order[r["axis"]], r["x"], r["heading_deg"],
                             r["value"]))
    return rows


def dpmin_summary(df) -> list[dict[str, Any]]:
    """One dict per (policy, axis, value) of a dpmin-mode study: the median D_p,min over seeds,
    the per-seed values and how many searches ended above ``hi`` (herding failed from every
    candidate: reported as inf in the median)."""
    rows = []
    for (pol, axis, value), g in df.groupby(["policy", "axis", "value"], sort=False):
        st = g["dpmin_status"].astype(str).to_numpy()
        d = np.where(st == "above_hi", np.inf, g["dpmin_m"].to_numpy(float))
        rows.append(dict(policy=pol, axis=axis, value=value, seeds=int(len(g)),
                         dpmin_median_m=float(np.median(d)), dpmin_m=[float(v) for v in d],
                         above_hi=int(np.sum(st == "above_hi"))))
    return rows


#: start multiples within this relative spread of each other count as equal margins
EQUAL_MARGIN_TOL = 0.05


def per_policy(rows, dpmin_rows=None) -> dict[str, dict[str, Any]]:
    """Per policy: the nominal rate, the start (m) and, with ``dpmin_rows``
    (``dpmin_summary``), the nominal D_p,min, the start multiple and the D_p,min shift per
    measured point; the worst rate per axis (and where), the points where it breaks (Wilson
    upper bound < 0.5). No ranking (module docstring)."""
    dp = {(r["policy"], r["axis"], r["value"]): r for r in (dpmin_rows or [])}
    out = {}
    for pol in sorted({r["policy"] for r in rows}):
        mine = [r for r in rows if r["policy"] == pol]
        nom = [r for r in mine if r["axis"] == "nominal"]
        nominal = nom[0]["rate"] if nom else float("nan")
        start = nom[0]["start_m"] if nom else float("nan")
        worst = {}
        for a in AXES:
            pts = [r for r in mine if r["axis"] == a]
            if pts:
                w = min(pts, key=lambda r: r["rate"])
                worst[a] = dict(rate=w["rate"], at=w["value"])
        d_nom = dp.get((pol, "nominal", "nominal"), {}).get("dpmin_median_m", float("nan"))
        shift = {f"{r['axis']}: {r['value']}": (r["dpmin_median_m"] / d_nom
                                                if math.isfinite(d_nom) else float("nan"))
                 for (p, a, v), r in dp.items() if p == pol and a != "nominal"}
        out[pol] = dict(nominal=nominal, start_m=start, dpmin_nominal_m=d_nom,
                        start_multiple=start / d_nom if math.isfinite(d_nom) and d_nom > 0
                        else float("nan"), worst=worst, dpmin_shift=shift,
                        breaks=[f"{r['axis']}: {r['value']}" for r in mine if r["hi"] < 0.5])
    return out


def equal_margins(pp: dict[str, dict[str, Any]]) -> bool | None:
    """Whether every policy's start multiple lies within EQUAL_MARGIN_TOL of the others'
    (None when some multiple is unknown: no dpmin folder)."""
    m = [v["start_multiple"] for v in pp.values()]
    if not m or not all(math.isfinite(x) for x in m):
        return None
    return bool(max(m) / min(m) - 1.0 <= EQUAL_MARGIN_TOL)


def _plot_axis(rows, axis: str, path: str) -> str | None:
    import matplotlib.pyplot as plt

    pols = sorted({r["policy"] for r in rows})
    pts = [r for r in rows if r["axis"] == axis]
    if not pts:
        return None
    nom = {r["policy"]: r for r in rows if r["axis"] == "nominal"}
    if axis == "wind":
        heads = sorted({r["heading_deg"] for r in pts})
        fig, axs = plt.subplots(1, len(heads), figsize=(3.6 * len(heads), 3.4), sharey=True)
        axs = np.atleast_1d(axs)
        for a, h in zip(axs, heads):
            for j, pol in enumerate(pols):
                rs = ([nom[pol]] if pol in nom else []) + sorted(
                    [r for r in pts if r["policy"] == pol and r["heading_deg"] == h],
                    key=lambda r: r["x"])
                x = np.array([r["x"] for r in rs]) + 0.04 * (j - len(pols) / 2)
                y = np.array([r["rate"] for r in rs])
                err = np.array([[r["rate"] - r["lo"] for r in rs], [r["hi"] - r["rate"]
                                                                   for r in rs]])
                a.errorbar(x, y, yerr=err, marker="o", capsize=3, label=pol)
            a.set_title(f"wind towards {h:g} deg (flock flies to 0)")
            a.set_xlabel("wind speed (m/s)")
        axs[0].set_ylabel("success rate (Wilson 95 %)")
        axs[-1].legend(fontsize=8)
    else:
        fig, a = plt.subplots(figsize=(6.4, 4.0))
        if axis == "response":
            names = ["paper"] + sorted({r["value"] for r in pts})
            for j, pol in enumerate(pols):
                rs = ([nom[pol]] if pol in nom else []) + [
                    next(r for r in pts if r["policy"] == pol and r["value"] == v)
                    for v in names[1:] if any(r["policy"] == pol and r["value"] == v
                                              for r in pts)]
                xs = np.arange(len(rs)) + 0.08 * (j - len(pols) / 2)
                err = np.array([[r["rate"] - r["lo"] for r in rs],
                                [r["hi"] - r["rate"] for r in rs]])
                a.errorbar(xs, [r["rate"] for r in rs], yerr=err, marker="o", ls="none",
                           capsize=3, label=pol)
            a.set_xticks(range(len(names)), names)
            a.set_xlabel("the flock's response model (nominal: paper, eq. 5)")
        else:
            for j, pol in enumerate(pols):
                rs = sorted(([nom[pol]] if pol in nom else [])
                            + [r for r in pts if r["policy"] == pol], key=lambda r: r["x"])
                x = np.array([r["x"] if axis != "belief" or r["axis"] != "nominal" else 1.0
                              for r in rs])
                err = np.array([[r["rate"] - r["lo"] for r in rs],
                                [r["hi"] - r["rate"] for r in rs]])
                a.errorbar(x * (1 + 0.01 * (j - len(pols) / 2)), [r["rate"] for r in rs],
                           yerr=err, marker="o", capsize=3, label=pol)
            if axis == "belief":
                a.set_xscale("log", base=2)
                a.set_xlabel("herder's belief of k_p / true k_p")
            else:
                a.set_xlabel("tracker position noise sigma (m, per axis)")
        a.set_ylabel("success rate (Wilson 95 %)")
        a.set_ylim(-0.05, 1.05)
        a.legend(fontsize=8)
    return save_figure(fig, path, title=f"robustness: {axis}")


def write(folder: str, out: str, dpmin_folder: str | None = None) -> dict[str, Any]:
    """Load, summarise and write the table, the JSON and the four figures into ``out``; with
    ``dpmin_folder`` (dpmin-mode sweep outputs) also the D_p,min table and the per-policy table
    (start multiple, D_p,min shift per point)."""
    from jaxflock.fsio import atomic_write_text, write_json

    df = load(folder)
    rows = summarise(df)
    dp = dpmin_summary(load(dpmin_folder, "dpmin")) if dpmin_folder else None
    pp = per_policy(rows, dp)
    os.makedirs(out, exist_ok=True)
    import pandas as pd

    csv = os.path.join(out, "robustness.csv")
    write_csv(csv, pd.DataFrame(rows))
    md = os.path.join(out, "robustness.md")
    atomic_write_text(md, markdown(rows) + "\n")
    atomic_write_text(os.path.join(out, "robustness_pivot.md"), pivot_markdown(rows) + "\n")
    figs = {}
    for a in AXES:
        p = _plot_axis(rows, a, os.path.join(out, f"robustness_{a}.png"))
        if p:
            figs[a] = p
    result = dict(rollouts=int(len(df)), points=len(rows), per_policy=pp,
                  equal_margins=equal_margins(pp),
                  rows=rows, files=dict(csv=csv, md=md, figures=figs))
    if dp is not None:
        result["dpmin"] = dp
        result["files"]["dpmin_md"] = os.path.join(out, "robustness_dpmin.md")
        atomic_write_text(result["files"]["dpmin_md"], dpmin_markdown(dp) + "\n")
        result["files"]["policies_md"] = os.path.join(out, "robustness_policies.md")
        atomic_write_text(result["files"]["policies_md"], policies_markdown(pp) + "\n")
    write_json(os.path.join(out, "robustness.json"), result)
    result["files"]["json"] = os.path.join(out, "robustness.json")
    return result


def markdown(rows) -> str:
    head = ("| policy | axis | point | success | rate [Wilson 95 %] | true breaks of the "
            "herder's bound (mean % of steps) | largest true violation (m) | runs inside the "
            "true eq.-13 bound | diverted (bound aside) | median herding distance (m) |")
    lines = [head, "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        hd = "n/a" if not math.isfinite(r["herding_m"]) else f"{r['herding_m']:.0f}"
        lines.append(f"| {r['policy']} | {r['axis']} | {r['value']} | {r['successes']}/"
                     f"{r['runs']} | {r['rate']:.2f} [{r['lo']:.2f}, {r['hi']:.2f}] | "
                     f"{100 * r['break_fraction']:.2f} | {r['max_violation_m']:.2f} | "
                     f"{r['inside_true_bound']:.2f} | {r['diverted']:.2f} | {hd} |")
    return "\n".join(lines)


def policies_markdown(pp) -> str:
    """Per policy: nominal D_p,min, start and its multiple, nominal success, worst success per
    axis, the D_p,min shift per measured point."""
    def f(x, fmt):
        return "n/a" if not math.isfinite(x) else format(x, fmt)

    lines = ["| policy | nominal D_p,min (m) | start (m) | start / D_p,min | nominal success | "
             "worst success per axis | D_p,min / nominal per point |",
             "|---|---|---|---|---|---|---|"]
    for pol, g in pp.items():
        worst = "; ".join(f"{a} {w['rate']:.2f} ({w['at']})" for a, w in g["worst"].items())
        shift = "; ".join(f"{k} {'> hi' if math.isinf(v) else f(v, '.2f')}"
                          for k, v in g["dpmin_shift"].items())
        lines.append(f"| {pol} | {f(g['dpmin_nominal_m'], '.0f')} | {f(g['start_m'], '.0f')} | "
                     f"{f(g['start_multiple'], '.2f')} | {g['nominal']:.2f} | {worst} | "
                     f"{shift or 'n/a'} |")
    return "\n".join(lines)


def dpmin_markdown(rows) -> str:
    lines = ["| policy | axis | point | D_p,min median (m) | per seed (m) | above hi |",
             "|---|---|---|---|---|---|"]
    for r in rows:
        per = ", ".join("> hi" if math.isinf(v) else f"{v:.0f}" for v in r["dpmin_m"])
        med = "> hi" if math.isinf(r["dpmin_median_m"]) else f"{r['dpmin_median_m']:.0f}"
        lines.append(f"| {r['policy']} | {r['axis']} | {r['value']} | {med} | {per} | "
                     f"{r['above_hi']}/{r['seeds']} |")
    return "\n".join(lines)


def pivot_markdown(rows) -> str:
    """The compact table of docs/results.md: one row per point, one column per policy (rate
    [Wilson 95 %]); wind rows per speed, the rates towards each heading in one cell."""
    pols = sorted({r["policy"] for r in rows})
    by = {(r["policy"], r["axis"], r["value"]): r for r in rows}
    pts = []
    for r in rows:
        key = (r["axis"], r["value"] if r["axis"] != "wind" else f"{r['x']:g} m/s")
        if key not in pts:
            pts.append(key)
    order = {a: i for i, a in enumerate(("nominal",) + AXES)}
    pts.sort(key=lambda k: order[k[0]])  # (stable: within an axis, the rows' own order)
    heads = sorted({r["heading_deg"] for r in rows if r["axis"] == "wind"})
    lines = ["| axis | point | " + " | ".join(pols) + " |", "|---|---|" + "---|" * len(pols)]
    for axis, value in pts:
        cells = []
        for pol in pols:
            if axis == "wind":
                rs = [next((r for r in rows if r["policy"] == pol and r["axis"] == "wind"
                            and f"{r['x']:g} m/s" == value and r["heading_deg"] == h), None)
                      for h in heads]
                cells.append(" / ".join("-" if r is None else f"{r['rate']:.2f}" for r in rs))
            else:
                r = by.get((pol, axis, value))
                cells.append("-" if r is None else
                             f"{r['rate']:.2f} [{r['lo']:.2f}, {r['hi']:.2f}]")
        label = value if axis != "wind" else (f"{value} towards "
                                              + " / ".join(f"{h:g}" for h in heads) + " deg")
        lines.append(f"| {axis} | {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)
