"""The tables of docs/interpretations.md from the two sweeps of the Alg. 1-2 readings.

    jaxflock sweep sweeps/interpretations.toml --out OUT
    jaxflock sweep sweeps/interpretations_dpmin.toml --out OUT_D
    python analysis/interpretations.py OUT/results.parquet [--dpmin OUT_D/results.parquet]

Prints markdown: per combination of (selection, sampling, node_advance, t_samp_max) the herding
distance per preset (median and IQR over the seeds, successful runs), the ratios of the medians
(Fig. 16 : 17 and 17 : 18), successes, the largest approach violation, D_p,min at n = 5 and 16
(median over seeds) where measured, and the combination's distance from the paper's five
numbers (score = mean |log(measured / paper)| over 700 / 270 / 150 m, 2.6 and 1.8); then the
main effects (level 1 minus level 0 of each switch, averaged over the other factors).
"""
from __future__ import annotations

import argparse
import math
import sys

import numpy as np
import pandas as pd

PAPER = {"paper-fig16": 700.0, "paper-fig17": 270.0, "paper-fig18": 150.0}
PAPER_RATIOS = (700.0 / 270.0, 270.0 / 150.0)  # the paper's distances' ratios: 2.59, 1.80
TARGET_RATIOS = (2.6, 1.8)  # as the paper's text rounds them
FACTORS = ["selection", "sampling", "node_advance", "t_samp_max"]


def _tsm(v) -> str:
    return "∞" if float(v) >= 1e8 else f"{float(v):g} s"


def combos(df: pd.DataFrame, dp: pd.DataFrame | None = None) -> pd.DataFrame:
    """One row per combination of FACTORS with the medians, IQRs, ratios and score."""
    rows = []
    for key, g in df.groupby(FACTORS, sort=True):
        r = dict(zip(FACTORS, key))
        ok = g[g["success"]]
        for p in PAPER:
            h = ok.loc[ok["preset"] == p, "herding_distance_m"].to_numpy(float)
            r[p] = float(np.median(h)) if h.size else math.nan
            r[p + ":iqr"] = (float(np.percentile(h, 75) - np.percentile(h, 25)) if h.size
                             else math.nan)
        r["r16_17"] = r["paper-fig16"] / r["paper-fig17"]
        r["r17_18"] = r["paper-fig17"] / r["paper-fig18"]
        r["success"] = int(g["success"].sum())
        r["runs"] = len(g)
        r["max_violation_m"] = float(g["approach_violation_m"].max())
        vals = [r[p] / PAPER[p] for p in PAPER] + [r["r16_17"] / TARGET_RATIOS[0],
                                                   r["r17_18"] / TARGET_RATIOS[1]]
        r["score"] = float(np.mean([abs(math.log(v)) for v in vals]))
        r["within_20pct"] = int(sum(0.8 <= v <= 1.2 for v in vals))
        if dp is not None:
            sel = np.ones(len(dp), bool)
            for f in FACTORS:
                if f in dp.columns and f != "sampling":
                    sel &= (dp[f] == r[f]).to_numpy() if f != "t_samp_max" else \
                        np.isclose(dp[f].to_numpy(float), float(r[f]))
            if "sampling" in dp.columns:
                sel &= (dp["sampling"] == r["sampling"]).to_numpy()
            elif r["sampling"] != "box":
                sel &= False
            for n in (5, 16):
                v = dp.loc[sel & (dp["n"] == n).to_numpy(), "dpmin_m"].to_numpy(float)
                r[f"dpmin_{n}"] = float(np.nanmedian(v)) if v.size and np.isfinite(v).any() \
                    else math.nan
        rows.append(r)
    return pd.DataFrame(rows)


def main_effects(df: pd.DataFrame) -> pd.DataFrame:
    """For each switch (and t_samp_max 60 s and ∞ against 20 s): the mean over the other factors
    of (median at the level) minus (median at the base level), per preset and per ratio."""
    c = combos(df)
    out = []
    qty = list(PAPER) + ["r16_17", "r17_18"]
    levels = {"selection": ("greedy", "paper"), "sampling": ("box", "paper"),
              "node_advance": ("latched", "paper")}
    for f, (a, b) in levels.items():
        others = [x for x in FACTORS if x != f]
        A = c[c[f] == a].set_index(others)[qty]
        B = c[c[f] == b].set_index(others)[qty]
        d = (B - A.loc[B.index]).mean()
        out.append(dict(effect=f"{f}: {a} → {b}", **d.to_dict()))
    others = [x for x in FACTORS if x != "t_samp_max"]
    base = c[np.isclose(c["t_samp_max"], 20.0)].set_index(others)[qty]
    for lv in sorted(set(c["t_samp_max"])):
        if np.isclose(lv, 20.0):
            continue
        B = c[np.isclose(c["t_samp_max"], lv)].set_index(others)[qty]
        d = (B - base.loc[B.index]).mean()
        out.append(dict(effect=f"t_samp_max: 20 s → {_tsm(lv)}", **d.to_dict()))
    return pd.DataFrame(out)


def _f(v, nd=0):
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.{nd}f}"


def markdown(c: pd.DataFrame, eff: pd.DataFrame) -> str:
    has_dp = "dpmin_16" in c.columns
    head = ("| selection | sampling | node_advance | t_samp,max | Fig. 16 m (IQR) | Fig. 17 m (IQR) "
            "| Fig. 18 m (IQR) | 16:17 | 17:18 |" + (" D_p,min(5) | D_p,min(16) |" if has_dp else "")
            + " success | max violation m | within 20 % | score |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for _, r in c.sort_values("score").iterrows():
        cells = [r["selection"], r["sampling"], r["node_advance"], _tsm(r["t_samp_max"])]
        cells += [f"{_f(r[p])} ({_f(r[p + ':iqr'])})" for p in PAPER]
        cells += [_f(r["r16_17"], 2), _f(r["r17_18"], 2)]
        if has_dp:
            cells += [_f(r["dpmin_5"]), _f(r["dpmin_16"])]
        cells += [f"{r['success']}/{r['runs']}", f"{r['max_violation_m']:.3f}",
                  f"{r['within_20pct']}/5", f"{r['score']:.3f}"]
        lines.append("| " + " | ".join(str(x) for x in cells) + " |")
    lines.append("| **paper** | | | | 700 | 270 | 150 | 2.6 | 1.8 |"
                 + (" ≈ 150 | ≈ 270 |" if has_dp else "") + " | | | |")
    lines += ["", "| effect | Fig. 16 m | Fig. 17 m | Fig. 18 m | 16:17 | 17:18 |",
              "|---|---|---|---|---|---|"]
    for _, r in eff.iterrows():
        lines.append(f"| {r['effect']} | {r['paper-fig16']:+.0f} | {r['paper-fig17']:+.0f} | "
                     f"{r['paper-fig18']:+.0f} | {r['r16_17']:+.2f} | {r['r17_18']:+.2f} |")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("results", help="results.parquet of sweeps/interpretations.toml")
    ap.add_argument("--dpmin", default=None,
                    help="results.parquet of sweeps/interpretations_dpmin.toml")
    a = ap.parse_args(argv)
    try:
        df = pd.read_parquet(a.results)
        dp = pd.read_parquet(a.dpmin) if a.dpmin else None
        missing = [k for k in FACTORS + ["preset", "success", "herding_distance_m",
                                         "approach_violation_m"] if k not in df.columns]
        if missing:
            raise ValueError(f"{a.results} lacks column(s) {', '.join(missing)}")
    except (OSError, ValueError) as exc:
        print(f"interpretations: {exc}", file=sys.stderr)
        return 2
    print(markdown(combos(df, dp), main_effects(df)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
