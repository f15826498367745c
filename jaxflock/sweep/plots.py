"""D_p,min against flock size n from a dpmin-mode sweep: a figure and a table.

    python -m jaxflock.sweep.plots OUT/dpmin_quick            # reads OUT/dpmin_quick/results.parquet
    python -m jaxflock.sweep.plots DIR --out FIGDIR

Writes ``dpmin_vs_n.png`` (per-seed points, median and quartiles per n, Theorem 2's eq. 20 from
the measured theta/tau_e/tau_f, and Section VIII's reading of the paper: ~150 m for small flocks,
~17 n m for large ones) and ``dpmin_vs_n.csv`` / ``dpmin_vs_n.md`` (one row per n), and prints
the table as JSON on stdout. Also fits D_p,min = a n + b over n >= 9 (the paper's "large n").
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np
import pandas as pd

__all__ = ["dpmin_table", "plot_dpmin_vs_n", "main"]

#: Section VIII: D_p,min(n) ~ 17 n for large n, ~150 m for small n, threshold near n = 9
PAPER_SLOPE_M = 17.0
PAPER_SMALL_M = 150.0


def dpmin_table(df: pd.DataFrame) -> pd.DataFrame:
    """One row per n: seeds, found (status ok), median/quartiles of dpmin_m, median eq. 20."""
    rows = []
    for n, g in df.groupby("n"):
        ok = g[g["dpmin_status"] == "ok"] if "dpmin_status" in g else g
        d = ok["dpmin_m"].to_numpy(float)
        th = ok["dpmin_theorem2_m"].to_numpy(float) if "dpmin_theorem2_m" in ok else d * np.nan
        th = th[np.isfinite(th)]
        rows.append(dict(
            n=int(n), seeds=int(len(g)), found=int(len(ok)),
            below_lo=int((g.get("dpmin_status") == "below_lo").sum()),
            above_hi=int((g.get("dpmin_status") == "above_hi").sum()),
            dpmin_median_m=float(np.median(d)) if len(d) else np.nan,
            dpmin_q25_m=float(np.quantile(d, 0.25)) if len(d) else np.nan,
            dpmin_q75_m=float(np.quantile(d, 0.75)) if len(d) else np.nan,
            dpmin_theorem2_median_m=float(np.median(th)) if len(th) else np.nan,
            theta_median_rad=float(np.nanmedian(ok["theta_rad"])) if len(ok) else np.nan,
            tau_f_over_tau_e_median=float(np.nanmedian(ok["tau_f_s"] / ok["tau_e_s"]))
            if len(ok) else np.nan,
            paper_m=max(PAPER_SMALL_M, PAPER_SLOPE_M * n),
        ))
    return pd.DataFrame(rows)


def _fit_large(table: pd.DataFrame, n_min: int = 9):
    t = table[(table["n"] >= n_min) & np.isfinite(table["dpmin_median_m"])]
    if len(t) < 2:
        return None
    a, b = np.polyfit(t["n"].to_numpy(float), t["dpmin_median_m"].to_numpy(float), 1)
    return float(a), float(b)


def plot_dpmin_vs_n(df: pd.DataFrame, path: str, title: str = "") -> str:
    """The D_p,min(n) figure (png); returns its path."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = dpmin_table(df)
    fig, ax = plt.subplots(figsize=(6.4, 4.2), dpi=120)
    ok = df[df["dpmin_status"] == "ok"] if "dpmin_status" in df else df
    jitter = np.random.default_rng(0).uniform(-0.15, 0.15, len(ok))
    ax.scatter(ok["n"] + jitter, ok["dpmin_m"], s=10, alpha=0.35, color="C0",
               label="simulated, per seed")
    ax.errorbar(table["n"], table["dpmin_median_m"],
                yerr=[table["dpmin_median_m"] - table["dpmin_q25_m"],
                      table["dpmin_q75_m"] - table["dpmin_median_m"]],
                fmt="o-", color="C0", capsize=3, label="simulated, median (quartiles)")
    if np.isfinite(table["dpmin_theorem2_median_m"]).any():
        ax.plot(table["n"], table["dpmin_theorem2_median_m"], "s--", color="C3",
                label="Theorem 2, eq. (20), measured θ, τ_e, τ_f")
    ns = np.linspace(table["n"].min(), table["n"].max(), 200)
    ax.plot(ns, np.maximum(PAPER_SMALL_M, PAPER_SLOPE_M * ns), ":", color="k",
            label="paper, Sec. VIII: max(150 m, 17 n)")
    fit = _fit_large(table)
    if fit:
        ax.plot(ns[ns >= 9], fit[0] * ns[ns >= 9] + fit[1], "-", color="C2", lw=1,
                label=f"fit n ≥ 9: {fit[0]:.1f} n {fit[1]:+.0f} m")
    ax.set_xlabel("flock size n")
    ax.set_ylabel("D_p,min (m)")
    ax.set_title(title or "least successful herding start distance")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m jaxflock.sweep.plots",
                                 description="D_p,min vs n figure and table from a dpmin sweep")
    ap.add_argument("dir", help="sweep output folder (holds results.parquet)")
    ap.add_argument("--out", default=None, help="where to write (default: the sweep folder)")
    args = ap.parse_args(argv)
    path = os.path.join(args.dir, "results.parquet")
    if not os.path.isfile(path):
        sys.stderr.write(f"plots: error: file not found: {path}\n")
        return 2
    df = pd.read_parquet(path)
    for col in ("n", "dpmin_m"):
        if col not in df:
            sys.stderr.write(f"plots: error: {path} has no column {col!r} (not a dpmin sweep)\n")
            return 2
    out = args.out or args.dir
    os.makedirs(out, exist_ok=True)
    table = dpmin_table(df)
    table.to_csv(os.path.join(out, "dpmin_vs_n.csv"), index=False)
    fit = _fit_large(table)
    with open(os.path.join(out, "dpmin_vs_n.md"), "w") as fh:
        fh.write("| n | seeds | found | median D_p,min (m) | quartiles (m) | eq. 20 median (m) "
                 "| θ median (rad) | τ_f/τ_e median | paper max(150, 17 n) (m) |\n")
        fh.write("|---|---|---|---|---|---|---|---|---|\n")
        for r in table.itertuples():
            fh.write(f"| {r.n} | {r.seeds} | {r.found} | {r.dpmin_median_m:.0f} | "
                     f"{r.dpmin_q25_m:.0f}-{r.dpmin_q75_m:.0f} | {r.dpmin_theorem2_median_m:.0f} "
                     f"| {r.theta_median_rad:.3f} | {r.tau_f_over_tau_e_median:.2f} | "
                     f"{r.paper_m:.0f} |\n")
        if fit:
            fh.write(f"\nLinear fit over n >= 9: D_p,min = {fit[0]:.1f} n {fit[1]:+.0f} m "
                     f"(paper: 17 n).\n")
    fig = plot_dpmin_vs_n(df, os.path.join(out, "dpmin_vs_n.png"))
    result = dict(figure=os.path.abspath(fig), table=os.path.abspath(os.path.join(out, "dpmin_vs_n.csv")),
                  fit_slope_m_per_bird=fit[0] if fit else None,
                  rows=json.loads(table.to_json(orient="records")))
    sys.stdout.write(json.dumps(result) + "\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
