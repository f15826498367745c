"""The herding success region over two swept parameters (default k_p x R_agg), from a
simulate-mode sweep such as ``sweeps/kp_ragg.toml``.

Per grid cell: the success rate over seeds, the median herding distance of the successful runs,
and the rates of PZ entry and fragmentation. With the approach bound at R_agg (the spec's
``R_min = "R_agg"``), eq. (5) puts a push of k_p / R_agg^2 on a bird at the bound. So the
summary also orders the cells by that push per bird, ``push = k_p / R_agg^2`` (m/s^2), and
reports the transition it finds:
* ``push_all_fail_max``: every cell with at most this push failed in every run;
* ``push_all_ok_min``: every cell with at least this push succeeded in every run;
* ``band``: the cells in between, where the outcome is not set by the push alone.

A log-log least-squares fit of the successful herding distances, D ~ k_p^a R_agg^b, says how
far the distance follows the push alone. The push alone would give a = -1 and b = 2.

Python::

    from jaxflock.analysis.region import success_region
    out = success_region(df)                    # dict: cells, threshold, fit

Command line (bad input: one line on stderr, exit 2)::

    jaxflock analyse region RESULTS.parquet [--x k_p] [--y R_agg] [--plot F.png]
        [--json]
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from jaxflock.analysis.common import AnalysisError, save_figure



__all__ = ["success_region", "plot_success_region", "text_table"]

NEEDED = ("success", "herding_distance_m")


def success_region(df, x: str = "k_p", y: str = "R_agg") -> dict[str, Any]:
    """Success rate and herding distance per (x, y) cell; the push threshold; the D fit."""
    missing = [c for c in (x, y, *NEEDED) if c not in df.columns]
    if missing:
        raise AnalysisError(f"results lack column(s) {', '.join(missing)} (a simulate-mode sweep "
                         f"over {x} and {y} is needed)")
    if len(df) == 0:
        raise AnalysisError("results are empty")
    ok = df["success"].astype(bool)
    cells = []
    for (xv, yv), g in df.groupby([x, y]):
        s = g["success"].astype(bool)
        hd = g.loc[s, "herding_distance_m"].to_numpy(float)
        cells.append(dict(
            x=float(xv), y=float(yv), runs=int(len(g)), success_rate=float(s.mean()),
            herding_median_m=float(np.median(hd)) if len(hd) else math.nan,
            entered_pz_rate=float(g["entered_pz"].astype(bool).mean()) if "entered_pz" in g
            else math.nan,
            fragmented_rate=float(g["fragmented"].astype(bool).mean()) if "fragmented" in g
            else math.nan,
            push=float(xv) / float(yv) ** 2 if (x, y) == ("k_p", "R_agg") else math.nan))
    out: dict[str, Any] = dict(x=x, y=y, cells=cells, runs=int(len(df)),
                               successes=int(ok.sum()))
    if (x, y) == ("k_p", "R_agg"):
        push = np.array([c["push"] for c in cells])
        rate = np.array([c["success_rate"] for c in cells])
        levels = np.unique(push)
        # lo: every cell at or below it failed in every run; hi: every cell at or above it
        # succeeded in every run; the cells strictly between are the transition band
        lo = [p for p in levels if np.all(rate[push <= p] == 0.0)]
        hi = [p for p in levels if np.all(rate[push >= p] == 1.0)]
        lo = float(max(lo)) if lo else math.nan
        hi = float(min(hi)) if hi else math.nan
        band = [dict(x=c["x"], y=c["y"], push=c["push"], success_rate=c["success_rate"])
                for c in sorted(cells, key=lambda c: c["push"])
                if not (c["push"] <= lo) and not (c["push"] >= hi)]
        out["threshold"] = dict(push_all_fail_max=lo, push_all_ok_min=hi, band=band)
    s = df[ok & (df["herding_distance_m"] > 0)]
    if len(s) >= 3 and s[x].nunique() > 1 and s[y].nunique() > 1:
        X = np.column_stack([np.ones(len(s)), np.log(s[x].to_numpy(float)),
                             np.log(s[y].to_numpy(float))])
        yv = np.log(s["herding_distance_m"].to_numpy(float))
        coef, *_ = np.linalg.lstsq(X, yv, rcond=None)
        res = yv - X @ coef
        out["fit"] = dict(exponent_x=float(coef[1]), exponent_y=float(coef[2]),
                          prefactor_m=float(math.exp(coef[0])),
                          residual_sd_log=float(res.std()), rows=int(len(s)))
    return out


def plot_success_region(out: dict, path: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xs = sorted({c["x"] for c in out["cells"]})
    ys = sorted({c["y"] for c in out["cells"]})
    R = np.full((len(ys), len(xs)), np.nan)
    D = np.full_like(R, np.nan)
    for c in out["cells"]:
        i, j = ys.index(c["y"]), xs.index(c["x"])
        R[i, j], D[i, j] = c["success_rate"], c["herding_median_m"]
    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.4))
    im = a.imshow(R, origin="lower", cmap="RdYlGn", vmin=0, vmax=1, aspect="auto")
    fig.colorbar(im, ax=a, label="success rate")
    im2 = b.imshow(D, origin="lower", cmap="viridis", aspect="auto")
    fig.colorbar(im2, ax=b, label="median herding distance (m)")
    for ax, M, fmt in ((a, R, "{:.2f}"), (b, D, "{:.0f}")):
        ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
        ax.set_yticks(range(len(ys)), [f"{v:g}" for v in ys])
        ax.set_xlabel(out["x"])
        ax.set_ylabel(out["y"])
        for i in range(len(ys)):
            for j in range(len(xs)):
                if np.isfinite(M[i, j]):
                    ax.text(j, i, fmt.format(M[i, j]), ha="center", va="center", fontsize=7)
    a.set_title("herding success over seeds")
    b.set_title("herding distance of the successful runs")
    return save_figure(fig, path)


def text_table(out: dict, x: str = "k_p", y: str = "R_agg") -> list[str]:
    """``success_region``'s result as text lines: the success-rate grid (Markdown), the push
    threshold and the herding-distance fit."""
    xs = sorted({c["x"] for c in out["cells"]})
    ys = sorted({c["y"] for c in out["cells"]})
    by = {(c["x"], c["y"]): c for c in out["cells"]}
    lines = [f"success rate ({y} down, {x} across)",
             "| " + y + " \\ " + x + " | " + " | ".join(f"{v:g}" for v in xs) + " |",
             "|---" * (len(xs) + 1) + "|"]
    for yv in ys:
        lines.append(f"| {yv:g} | " + " | ".join(
            f"{by[(xv, yv)]['success_rate']:.2f}" if (xv, yv) in by else "" for xv in xs) + " |")
    if "threshold" in out:
        t = out["threshold"]
        lines.append(
            f"push k_p/R_agg^2 (m/s^2): every cell fails at <= {t['push_all_fail_max']:.3g}, "
            f"every cell succeeds at >= {t['push_all_ok_min']:.3g}; between: " + ", ".join(
                f"({c['x']:g}, {c['y']:g}) push {c['push']:.3g} rate {c['success_rate']:.2f}"
                for c in t["band"]))
    if "fit" in out:
        f = out["fit"]
        lines.append(f"herding distance ~ {x}^{f['exponent_x']:.2f} {y}^{f['exponent_y']:.2f} "
                     f"(residual sd {f['residual_sd_log']:.2f} in log, {f['rows']} runs)")
    return lines
