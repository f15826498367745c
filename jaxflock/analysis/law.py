"""The D_p,min(n) law of Section VIII / Remark 1, fitted to sweep results.

Remark 1: for small flocks the pursuer engages every bird, so D_p,min does not depend on n; for
large flocks it engages a fixed number of boundary birds, ||F_p|| ~ 1/n and D_p,min ~ n. The
paper reads "about 150 m for small n, about 17 n for large n, threshold near n = 9" off its
Figs. 17-18. Two piecewise laws, both continuous, with the breakpoint n* fitted:

* ``hinge`` (default):  D(n) = c0                      for n <= n*
                        D(n) = c0 + slope (n - n*)     for n >  n*
  three parameters (c0, slope, n*): "constant, then linear".
* ``paper``:            D(n) = max(c0, k n)            (n* = c0 / k, slope = k)
  two parameters: "constant, then proportional" -- the paper's own form (150 m, 17 n, n* ~ 9).

Least squares on every row (each seed is a row), the breakpoint by an exact profile over a fine
grid of n* (each n* has a closed-form linear fit) refined by bounded scalar minimisation.
Uncertainty: a case bootstrap (rows resampled with replacement, ``B`` times, seeded), 95 %
percentile intervals for c0, slope and n*.

Python::

    from jaxflock.analysis.law import fit_law, bootstrap_law, law_from_table
    fit = fit_law(n, d, model="hinge")            # dict: c0_m, slope_m_per_bird, n_star, ...
    res = law_from_table("runs/dpmin_vs_n/results.parquet", model="both", B=1000)

Command line (one JSON object with --json; bad input: one line on stderr, exit 2)::

    jaxflock analyse law runs/dpmin_vs_n/results.parquet --model both --json \
        [--bootstrap 1000] [--seed 0] [--drop-nan] [--plot law.png] [--out DIR]

(``python analysis/dpmin_law.py ...`` is the same study.) ``dpmin_table`` and ``write_by_n``
give the per-size table (medians, quartiles, eq. 20) that ``make run`` writes.

Rows: ``dpmin_status`` (when the column exists) ``ok`` rows are used; ``below_lo`` rows carry the
search's lower bound (D_p,min <= lo) and are kept at that value; ``above_hi`` rows (NaN: no
success within the search range) are left out and counted. NaN elsewhere is an error unless
``--drop-nan``; in a column other than ``dpmin_m`` (``--y herding_distance_m``: a failed run
has none) the rows without a value are left out and counted.
"""
from __future__ import annotations

import math
import os
from typing import Any

import numpy as np

from jaxflock import paper
from jaxflock.analysis.common import (AnalysisError, column_label, numeric_column, read_table,
                                      require_columns, save_figure)
from jaxflock.fsio import atomic_text_file, write_csv



__all__ = ["MODELS", "PAPER", "fit_law", "predict", "bootstrap_law", "load_rows",
           "law_from_table", "edge_notes", "plot_law", "dpmin_table", "write_by_n"]

MODELS = ("hinge", "paper")
#: Section VIII's reading of its own simulations (jaxflock.paper.DPMIN_LAW)
PAPER = paper.DPMIN_LAW


def _validate(n, d):
    n = np.asarray(n, dtype=float).reshape(-1)
    d = np.asarray(d, dtype=float).reshape(-1)
    if n.shape != d.shape:
        raise AnalysisError(f"n and D have different lengths ({n.size} and {d.size})")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(d))):
        raise AnalysisError("n and D must be finite (drop or fix NaN rows first)")
    if np.unique(n).size < 3:
        raise AnalysisError(f"need at least 3 distinct flock sizes to fit a breakpoint, got "
                       f"{np.unique(n).size}")
    return n, d


def _hinge_profile(n, d, grid):
    """Closed-form least squares of d ~ c0 + s relu(n - n*) for every n* in grid (vectorised)."""
    h = np.maximum(n[None, :] - grid[:, None], 0.0)
    N = n.size
    Sh, Shh = h.sum(1), (h * h).sum(1)
    Sy, Syy = d.sum(), (d * d).sum()
    Shy = h @ d
    det = N * Shh - Sh * Sh
    ok = det > 1e-12 * max(1.0, N * Shh.max())
    det = np.where(ok, det, 1.0)
    c0 = (Shh * Sy - Sh * Shy) / det
    s = (N * Shy - Sh * Sy) / det
    rss = Syy - c0 * Sy - s * Shy
    return np.where(ok, rss, np.inf), c0, s


def _paper_profile(n, d, grid):
    """Least squares of d ~ c0 max(1, n / n*) for every n* in grid."""
    g = np.maximum(1.0, n[None, :] / grid[:, None])
    c0 = (g @ d) / (g * g).sum(1)
    r = d[None, :] - c0[:, None] * g
    return (r * r).sum(1), c0, c0 / grid


def _profile(model):
    if model == "hinge":
        return _hinge_profile
    if model == "paper":
        return _paper_profile
    raise AnalysisError(f"model must be one of {', '.join(MODELS)}, got {model!r}")


def fit_law(n, d, model: str = "hinge", grid_points: int = 800) -> dict[str, Any]:
    """Fit one piecewise law to (n, D_p,min) pairs.

    Args:
      n: (N,) flock sizes (birds); at least 3 distinct values.
      d: (N,) D_p,min values, m.
      model: ``"hinge"`` (c0, then c0 + slope (n - n*)) or ``"paper"`` (max(c0, k n)).
      grid_points: breakpoint grid size before refinement.

    Returns:
      dict with ``model``, ``c0_m`` (small-flock constant, m), ``slope_m_per_bird`` (dD/dn for
      n > n*, m per bird; k for the paper form), ``n_star`` (breakpoint, birds), ``rss`` (m^2),
      ``rmse_m``, ``n_rows``.
    """
    n, d = _validate(n, d)
    prof = _profile(model)
    sizes = np.unique(n)
    # n* between the smallest size and the second largest: at least one size on each side
    lo, hi = float(sizes[0]), float(sizes[-2])
    grid = np.linspace(lo, hi, grid_points)
    rss, c0, s = prof(n, d, grid)
    k = int(np.argmin(rss))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, grid.size - 1)]
    best = (float(rss[k]), float(c0[k]), float(s[k]), float(grid[k]))
    if b > a:
        from scipy.optimize import minimize_scalar  # heavy: imported on use

        res = minimize_scalar(lambda t: float(prof(n, d, np.array([t]))[0][0]), bounds=(a, b),
                              method="bounded", options=dict(xatol=1e-6 * max(1.0, hi - lo)))
        if res.success and res.fun < best[0]:
            r2, c2, s2 = prof(n, d, np.array([res.x]))
            best = (float(r2[0]), float(c2[0]), float(s2[0]), float(res.x))
    rss_b, c0_b, s_b, ns_b = best
    # a breakpoint on the edge of the searched range means the data resolve no plateau (at the
    # low end) or no linear regime (at the high end): the law's form is then not supported
    edge = bool(min(ns_b - lo, hi - ns_b) <= 1e-3 * max(1.0, hi - lo))
    return dict(model=model, c0_m=c0_b, slope_m_per_bird=s_b, n_star=ns_b, rss=rss_b,
                rmse_m=math.sqrt(max(rss_b, 0.0) / n.size), n_rows=int(n.size),
                n_sizes=int(sizes.size), n_star_at_edge=edge)


def predict(fit: dict[str, Any], n) -> np.ndarray:
    """The fitted law at flock sizes ``n`` (m)."""
    n = np.asarray(n, dtype=float)
    if fit["model"] == "hinge":
        return fit["c0_m"] + fit["slope_m_per_bird"] * np.maximum(n - fit["n_star"], 0.0)
    return np.maximum(fit["c0_m"], fit["slope_m_per_bird"] * n)


def bootstrap_law(n, d, model: str = "hinge", B: int = 1000, seed: int = 0,
                  level: float = 0.95, grid_points: int = 400) -> dict[str, Any]:
    """``fit_law`` plus case-bootstrap percentile intervals.

    Args:
      n, d: as ``fit_law``.
      model: ``"hinge"`` or ``"paper"``.
      B: bootstrap resamples (rows drawn with replacement); 0 for no intervals.
      seed: seed of the resampling.
      level: interval level (0.95: the 2.5 and 97.5 percentiles).

    Returns:
      ``fit_law``'s dict with ``ci`` = {c0_m, slope_m_per_bird, n_star: [lo, hi]},
      ``bootstrap`` (B used) and ``bootstrap_skipped`` (resamples with < 3 distinct sizes).
    """
    n, d = _validate(n, d)
    out = fit_law(n, d, model)
    if not (0 < level < 1):
        raise AnalysisError(f"level must be in (0, 1), got {level}")
    if B < 0:
        raise AnalysisError(f"bootstrap count must be >= 0, got {B}")
    rng = np.random.default_rng(seed)
    keys = ("c0_m", "slope_m_per_bird", "n_star")
    samples = {k: [] for k in keys}
    skipped = 0
    for _ in range(int(B)):
        idx = rng.integers(0, n.size, n.size)
        if np.unique(n[idx]).size < 3:
            skipped += 1
            continue
        f = fit_law(n[idx], d[idx], model, grid_points=grid_points)
        for k in keys:
            samples[k].append(f[k])
    q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
    out["ci"] = {k: ([float(v) for v in np.percentile(samples[k], q)] if samples[k] else None)
                 for k in keys}
    out["level"] = level
    out["bootstrap"] = int(B) - skipped
    out["bootstrap_skipped"] = skipped
    out["seed"] = seed
    return out


def load_rows(path: str, x: str = "n", y: str = "dpmin_m", drop_nan: bool = False):
    """(n, D, notes) from a results table (.parquet or .csv).

    Raises FileNotFoundError for a missing file and AnalysisError for a missing column or NaN data
    (unless ``drop_nan``); ``notes`` lists the rows left out and why."""
    import pandas as pd

    df = read_table(path)
    require_columns(df, (x, y), path)
    numeric_column(df, x, "--x", path)
    numeric_column(df, y, "--y", path)
    if x == y:
        raise AnalysisError(f"--x and --y are the same column ({x!r})")
    notes: list[str] = []
    keep = np.ones(len(df), bool)
    if "dpmin_status" in df.columns and y == "dpmin_m":
        status = df["dpmin_status"].astype(str).to_numpy()
        above = status == "above_hi"
        if above.any():
            notes.append(f"{int(above.sum())} rows with dpmin_status=above_hi (no success up to "
                         f"the search's hi) left out")
        keep &= ~above
        split = status == "start_fragmented"
        if split.any():
            notes.append(f"{int(split.sum())} rows with dpmin_status=start_fragmented (the initial "
                         f"flock already in several groups: no D_p,min) left out")
        keep &= ~split
        below = status == "below_lo"
        if below.any():
            notes.append(f"{int(below.sum())} rows with dpmin_status=below_lo kept at the "
                         f"search's lower bound (D_p,min <= lo)")
    xs = pd.to_numeric(df[x], errors="coerce").to_numpy(float)
    ys = pd.to_numeric(df[y], errors="coerce").to_numpy(float)
    bad = keep & ~(np.isfinite(xs) & np.isfinite(ys))
    failed = keep & np.isfinite(xs) & ~np.isfinite(ys)
    if y != "dpmin_m" and failed.any():  # e.g. the herding distance of a failed run: none
        notes.append(f"{int(failed.sum())} rows with no {y} (NaN: a failed run) left out")
        keep &= ~failed
        bad &= ~failed
    if bad.any():
        if not drop_nan:
            raise AnalysisError(f"{int(bad.sum())} rows of {path} have a non-finite {x} or {y} "
                           f"(pass --drop-nan to leave them out)")
        notes.append(f"{int(bad.sum())} rows with non-finite {x} or {y} left out (--drop-nan)")
        keep &= ~bad
    if keep.sum() == 0:
        raise AnalysisError(f"no usable rows in {path}")
    return xs[keep], ys[keep], notes


def law_from_table(path: str, model: str = "both", B: int = 1000, seed: int = 0,
                   drop_nan: bool = False, x: str = "n", y: str = "dpmin_m") -> dict[str, Any]:
    """Load ``path`` and fit ``model`` (``hinge``, ``paper`` or ``both``) with intervals."""
    n, d, notes = load_rows(path, x, y, drop_nan)
    models = MODELS if model == "both" else (model,)
    for m in models:
        _profile(m)
    fits = {m: bootstrap_law(n, d, m, B=B, seed=seed) for m in models}
    sizes, counts = np.unique(n, return_counts=True)
    med = [float(np.median(d[n == s])) for s in sizes]
    return dict(results=path, rows=int(n.size), sizes=sizes.tolist(),
                rows_per_size=counts.tolist(), median_dpmin_m=med, fits=fits, paper=dict(PAPER),
                notes=notes)


def plot_law(n, d, fits: dict[str, dict], path: str | None = None, title: str | None = None,
             x: str = "n", y: str = "dpmin_m", ax=None):
    """Scatter of (n, D_p,min) with per-size medians, the fitted laws and (for D_p,min against
    n) the paper's max(150, 17 n). The axes are labelled after the columns ``x`` and ``y``.
    Written to ``path`` (PNG; returns the path); without ``path`` returns the Figure (drawn on
    ``ax`` where given)."""
    import matplotlib.pyplot as plt

    n = np.asarray(n, float)
    d = np.asarray(d, float)
    fig, ax = plt.subplots(figsize=(6.4, 4.2)) if ax is None else (ax.figure, ax)
    ax.scatter(n, d, s=10, alpha=0.35, color="0.4", label="scenarios")
    sizes = np.unique(n)
    ax.plot(sizes, [np.median(d[n == s]) for s in sizes], "ko", ms=4, label=f"median per {x}")
    grid = np.linspace(sizes.min(), sizes.max(), 400)
    styles = {"hinge": ("C0", "-"), "paper": ("C1", "--")}
    for name, fit in fits.items():
        c, ls = styles.get(name, ("C2", "-"))
        lab = (f"{name}: c0={fit['c0_m']:.4g}, slope={fit['slope_m_per_bird']:.3g}, "
               f"breakpoint={fit['n_star']:.3g}" if (x, y) != ("n", "dpmin_m") else
               f"{name}: c0={fit['c0_m']:.0f} m, slope={fit['slope_m_per_bird']:.1f} m/bird, "
               f"n*={fit['n_star']:.1f}")
        ax.plot(grid, predict(fit, grid), color=c, ls=ls, label=lab)
    if (x, y) == ("n", "dpmin_m"):
        ax.plot(grid, np.maximum(PAPER["c0_m"], PAPER["slope_m_per_bird"] * grid), color="C3",
                ls=":", label="paper: max(150 m, 17 n)")
    ax.set_xlabel(column_label(x))
    ax.set_ylabel(column_label(y))
    ax.set_title(title or ("Least herding start distance against flock size"
                           if (x, y) == ("n", "dpmin_m") else
                           f"{column_label(y)} against {column_label(x)}"))
    ax.legend(fontsize=7)
    if path is None:
        return fig
    return save_figure(fig, path)


def edge_notes(out: dict[str, Any]) -> list[str]:
    """One note per fit of ``law_from_table``'s result whose breakpoint sits on the edge of
    the sizes swept (the data then resolve no plateau, or no linear regime)."""
    notes = []
    for name, fit in out["fits"].items():
        if fit["n_star_at_edge"]:
            regime = "plateau" if fit["n_star"] < np.median(out["sizes"]) else "linear regime"
            notes.append(f"{name}: the breakpoint n* = {fit['n_star']:.3g} sits on the edge of "
                         f"the sizes swept: the data resolve no {regime}")
    return notes


def dpmin_table(df):
    """One row per n of a dpmin sweep's results: seeds, found (status ok), median and quartiles
    of dpmin_m, the median of eq. (20), and the paper's max(150 m, 17 n)."""
    import pandas as pd

    require_columns(df, ("n", "dpmin_m"), "results")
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
            paper_m=float(paper.dpmin_law(n)),
        ))
    return pd.DataFrame(rows)


def write_by_n(table, out_dir: str, fit: dict[str, Any] | None = None) -> list[str]:
    """dpmin_by_n.csv and dpmin_by_n.md (``dpmin_table``'s rows; the hinge law under the table
    when ``fit`` is given) in ``out_dir``; returns both paths."""
    os.makedirs(out_dir, exist_ok=True)
    csv = os.path.join(out_dir, "dpmin_by_n.csv")
    write_csv(csv, table)
    md = os.path.join(out_dir, "dpmin_by_n.md")
    with atomic_text_file(md) as fh:
        fh.write("| n | seeds | found | median D_p,min (m) | quartiles (m) | eq. 20 median (m) "
                 "| θ median (rad) | τ_f/τ_e median | paper max(150, 17 n) (m) |\n")
        fh.write("|---|---|---|---|---|---|---|---|---|\n")
        for r in table.itertuples():
            fh.write(f"| {r.n} | {r.seeds} | {r.found} | {r.dpmin_median_m:.0f} | "
                     f"{r.dpmin_q25_m:.0f}-{r.dpmin_q75_m:.0f} | {r.dpmin_theorem2_median_m:.0f} "
                     f"| {r.theta_median_rad:.3f} | {r.tau_f_over_tau_e_median:.2f} | "
                     f"{r.paper_m:.0f} |\n")
        if fit:
            fh.write(f"\n{fit['model']} law: c0 = {fit['c0_m']:.1f} m, slope = "
                     f"{fit['slope_m_per_bird']:.2f} m/bird, n* = {fit['n_star']:.2f} "
                     f"(paper: 150 m, 17 m/bird, n* = {PAPER['n_star']:.2f}).\n")
    return [csv, md]
