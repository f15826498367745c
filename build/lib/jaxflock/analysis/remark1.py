"""Remark 1 tested on D_p,min(n) sweep results: independent of n for small flocks,
proportional to n for large ones.

Remark 1 (Section VI): for a small flock the pursuer engages every bird, F_p of eq. (14) does not
depend on n and neither does D_p,min; for a large flock it engages a fixed number of boundary
birds, ||F_p|| ~ 1/n, and D_p,min ~ n. Section VIII reads "about 150 m, then about 17 n, threshold
near n = 9" off the simulations.

The flock sizes are split at a breakpoint n* (default: the hinge fit of ``jaxflock.analysis.law``,
falling back to the paper's 150/17 = 8.8 when that fit puts n* on the edge of the sizes or leaves
fewer than two sizes on a side) and each range is tested on its own:

* **elasticity** e = d log D / d log n (least squares on log D vs log n): 0 means independent of
  n, 1 means proportional. The verdicts are "independent" if the 95 % interval of e over the
  small range contains 0, "proportional" if the interval over the large range contains 1;
* the slope dD/dn (m per bird) in each range;
* large range: the intercept b of D = a n + b (proportional: b = 0) and the slope of D/n against
  n (proportional: 0);
* small range: the ratio of the per-size medians of D at the largest and the smallest size
  (independent: 1).

Intervals: a stratified bootstrap (rows resampled within each flock size, so every size keeps
its seed count; seeded), percentile 95 %.

Python::

    from jaxflock.analysis.remark1 import remark1, remark1_table
    out = remark1(n, d)                     # dict: split, small, large, verdicts, findings

Command line (bad input: one line on stderr, exit 2)::

    jaxflock analyse remark1 RESULTS.parquet [--split auto|paper|N] [--bootstrap 2000]
        [--seed 0] [--plot F.png] [--json]
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from jaxflock import paper
from jaxflock.analysis import common, law



__all__ = ["remark1", "remark1_table", "range_stats", "mechanism", "plot_remark1", "PAPER_SPLIT",
           "split_arg"]

#: the paper's threshold: 150 m = 17 n at n = 150 / 17
PAPER_SPLIT = paper.DPMIN_N_STAR


def _ols(x, y):
    """(slope, intercept) of y ~ x, vectorised over a leading batch axis."""
    x = np.asarray(x, float)
    y = np.asarray(y, float)
    xm = x.mean(-1, keepdims=True)
    ym = y.mean(-1, keepdims=True)
    sxx = ((x - xm) ** 2).sum(-1)
    sxy = ((x - xm) * (y - ym)).sum(-1)
    slope = np.where(sxx > 0, sxy / np.where(sxx > 0, sxx, 1.0), np.nan)
    return slope, (ym[..., 0] - slope * xm[..., 0])


def range_stats(n, d, B: int = 2000, seed: int = 0, level: float = 0.95) -> dict[str, Any]:
    """Elasticity, slope, intercept, slope of D/n and the end-to-end median ratio over one
    range of flock sizes, with stratified-bootstrap intervals.

    Args:
      n: (N,) flock sizes (>= 2 distinct). d: (N,) D_p,min, m (> 0).

    Returns:
      dict with ``sizes``, ``rows``, ``elasticity``, ``slope_m_per_bird``, ``intercept_m``,
      ``slope_d_over_n`` (m per bird per bird), ``end_ratio`` (median D at the largest size over
      the median at the smallest), each with ``*_ci``, and ``median_m`` per size.
    """
    n = np.asarray(n, float)
    d = np.asarray(d, float)
    sizes = np.unique(n)
    if sizes.size < 2:
        raise common.AnalysisError(f"a range needs at least 2 distinct flock sizes, got "
                                   f"{sizes.tolist()}")
    if np.any(d <= 0):
        raise common.AnalysisError("D_p,min must be > 0 for the log-log elasticity")
    X = np.column_stack([n, d])

    def elast(s):
        return _ols(np.log(s[:, 0]), np.log(s[:, 1]))[0]

    def slope(s):
        return _ols(s[:, 0], s[:, 1])[0]

    def inter(s):
        return _ols(s[:, 0], s[:, 1])[1]

    def slope_dn(s):
        return _ols(s[:, 0], s[:, 1] / s[:, 0])[0]

    def end_ratio(s):
        lo = s[s[:, 0] == sizes[0], 1]
        hi = s[s[:, 0] == sizes[-1], 1]
        return np.median(hi) / np.median(lo)

    out: dict[str, Any] = dict(sizes=sizes.tolist(), rows=int(n.size),
                               median_m=[float(np.median(d[n == s])) for s in sizes])
    for name, fn in (("elasticity", elast), ("slope_m_per_bird", slope), ("intercept_m", inter),
                     ("slope_d_over_n", slope_dn), ("end_ratio", end_ratio)):
        out[name] = float(fn(X))
        out[name + "_ci"] = common.bootstrap_ci(fn, X, B, seed, level, strata=n)
    return out


def _contains(ci, v) -> bool | None:
    if not ci:
        return None
    return bool(ci[0] <= v <= ci[1])


def _choose_split(n, d, split):
    fit = None
    sizes = np.unique(n)
    if isinstance(split, (int, float)) and not isinstance(split, bool):
        value, source = float(split), "given"
    elif split == "paper":
        value, source = PAPER_SPLIT, "paper (150 m / 17 m per bird)"
    elif split in (None, "auto"):
        fit = law.fit_law(n, d, "hinge")
        value, source = float(fit["n_star"]), "hinge fit (jaxflock.analysis.law)"
        small = sizes[sizes <= value]
        large = sizes[sizes > value]
        if fit["n_star_at_edge"] or small.size < 2 or large.size < 2:
            why = ("is on the edge of the sizes swept" if fit["n_star_at_edge"] else
                   f"leaves {small.size} sizes below and {large.size} above")
            source = (f"paper (150 m / 17 m per bird): the hinge fit's n* = {value:.3g} "
                      f"{why}")
            value = PAPER_SPLIT
    else:
        raise common.AnalysisError(f"split must be 'auto', 'paper' or a number, got {split!r}")
    return value, source, fit


def remark1(n, d, split: Any = "auto", B: int = 2000, seed: int = 0,
            level: float = 0.95) -> dict[str, Any]:
    """Remark 1's two claims tested on (n, D_p,min) pairs.

    Args:
      n: (N,) flock sizes. d: (N,) D_p,min, m.
      split: ``"auto"`` (hinge fit's n*, else the paper's 8.8), ``"paper"`` or a number: sizes
        n <= split form the small range, n > split the large one.
      B, seed, level: the stratified bootstrap.

    Returns:
      dict: ``split``, ``split_source``, ``hinge`` (the hinge fit, if used), ``small`` and
      ``large`` (``range_stats``; None if a range has < 2 sizes), ``small_independent`` (0 in the
      small range's elasticity interval), ``large_proportional`` (1 in the large range's
      elasticity interval), ``large_intercept_zero`` (0 in the intercept interval),
      ``findings`` (sentences).
    """
    n = np.asarray(n, float).reshape(-1)
    d = np.asarray(d, float).reshape(-1)
    if n.shape != d.shape:
        raise common.AnalysisError(f"n and D have different lengths ({n.size}, {d.size})")
    if not (np.all(np.isfinite(n)) and np.all(np.isfinite(d))):
        raise common.AnalysisError("n and D must be finite")
    if np.unique(n).size < 3:
        raise common.AnalysisError(f"need at least 3 distinct flock sizes, got "
                                   f"{np.unique(n).size}")
    value, source, fit = _choose_split(n, d, split)
    sm = n <= value
    out: dict[str, Any] = dict(split=value, split_source=source, level=level, bootstrap=int(B),
                               seed=seed, rows=int(n.size), sizes=np.unique(n).tolist())
    if fit is not None:
        out["hinge"] = {k: v for k, v in fit.items()}
    out["small"] = range_stats(n[sm], d[sm], B, seed, level) if np.unique(n[sm]).size >= 2 \
        else None
    out["large"] = range_stats(n[~sm], d[~sm], B, seed, level) \
        if np.unique(n[~sm]).size >= 2 else None
    S, L = out["small"], out["large"]
    out["small_independent"] = _contains(S["elasticity_ci"], 0.0) if S else None
    out["small_not_proportional"] = (not _contains(S["elasticity_ci"], 1.0)) if S and \
        S["elasticity_ci"] else None
    out["large_proportional"] = _contains(L["elasticity_ci"], 1.0) if L else None
    out["large_grows"] = bool(L["elasticity_ci"][0] > 0) if L and L["elasticity_ci"] else None
    out["large_intercept_zero"] = _contains(L["intercept_m_ci"], 0.0) if L else None
    out["findings"] = _findings(out)
    return out


def _findings(out) -> list[str]:
    f = common.fmt_ci
    lines = [f"split at n = {out['split']:.2f} ({out['split_source']})."]
    S, L = out["small"], out["large"]
    if S:
        lines.append(
            f"small flocks (n = {', '.join(f'{s:g}' for s in S['sizes'])}): elasticity "
            f"d log D / d log n = {f(S['elasticity'], S['elasticity_ci'])}, slope "
            f"{f(S['slope_m_per_bird'], S['slope_m_per_bird_ci'], 1)} m/bird, D(n_max)/D(n_min) "
            f"= {f(S['end_ratio'], S['end_ratio_ci'])}: "
            + ("consistent with independence of n (0 in the interval)."
               if out["small_independent"] else
               "NOT independent of n (0 outside the interval)."))
    else:
        lines.append("small flocks: fewer than 2 sizes below the split, not tested.")
    if L:
        lines.append(
            f"large flocks (n = {', '.join(f'{s:g}' for s in L['sizes'])}): elasticity "
            f"{f(L['elasticity'], L['elasticity_ci'])}, slope "
            f"{f(L['slope_m_per_bird'], L['slope_m_per_bird_ci'], 1)} m/bird (paper 17), "
            f"intercept {f(L['intercept_m'], L['intercept_m_ci'], 0)} m, slope of D/n "
            f"{f(L['slope_d_over_n'], L['slope_d_over_n_ci'], 3)} m/bird^2: "
            + ("consistent with D proportional to n (1 in the interval)."
               if out["large_proportional"] else
               "NOT proportional to n (1 outside the elasticity interval)"
               + ("; D grows with n, more slowly than n." if out["large_grows"] and
                  L["elasticity"] < 1 else "."))
        )
    else:
        lines.append("large flocks: fewer than 2 sizes above the split, not tested.")
    return lines


def mechanism(df, split: float, B: int = 2000, seed: int = 0,
              level: float = 0.95) -> dict[str, Any] | None:
    """Remark 1's mechanism, measured: how the push and the flock scale with n.

    Below eq. (19), tan(theta) = ||F_p|| / (k_g ||v_d||), so the measured mean heading during
    ENGAGE (``theta_rad``) gives ||F_p|| up to a constant, and n tan(theta) ~ sum over engaged
    birds of |H| (eq. 14: F_p = (k_p / n) sum H). Remark 1's large-flock regime is "a fixed number
    of boundary birds engaged": ||F_p|| ~ 1/n, elasticity of tan(theta) = -1. Also the relaxed
    flock's radius (``initial_radius_m``) against n: while R_F stays below about R_fear, a
    pursuer at the approach bound reaches a fixed *fraction* of the flock, not a fixed number.

    Args:
      df: results with ``n``, ``dpmin_m``, ``theta_rad`` (and ``initial_radius_m``, optional).
      split: the flock-size split of ``remark1``.

    Returns:
      dict per range (``small``, ``large``) of ``tan_theta`` and ``radius`` elasticities with
      intervals and per-size medians, or None without a ``theta_rad`` column.
    """
    if "theta_rad" not in df.columns:
        return None
    ok = np.ones(len(df), bool)
    if "dpmin_status" in df.columns:
        ok &= df["dpmin_status"].astype(str).to_numpy() == "ok"
    n = df["n"].to_numpy(float)
    th = df["theta_rad"].to_numpy(float)
    ok &= np.isfinite(n) & np.isfinite(th) & (th > 0) & (th < np.pi / 2)
    out: dict[str, Any] = {}
    for key, sel in (("small", n <= split), ("large", n > split)):
        m = ok & sel
        if np.unique(n[m]).size < 2:
            out[key] = None
            continue
        entry = dict(tan_theta=range_stats(n[m], np.tan(th[m]), B, seed, level))
        if "initial_radius_m" in df.columns:
            R = df["initial_radius_m"].to_numpy(float)
            mm = m & np.isfinite(R) & (R > 0)
            if np.unique(n[mm]).size >= 2:
                entry["radius"] = range_stats(n[mm], R[mm], B, seed, level)
        out[key] = entry
    sizes = np.unique(n[ok])
    out["per_size"] = [dict(n=float(s), tan_theta=float(np.median(np.tan(th[ok & (n == s)]))),
                            n_tan_theta=float(s * np.median(np.tan(th[ok & (n == s)]))),
                            radius_m=(float(np.median(df["initial_radius_m"].to_numpy(float)[ok & (n == s)]))
                                      if "initial_radius_m" in df.columns else None))
                       for s in sizes]
    return out


def _mechanism_findings(mech) -> list[str]:
    lines = []
    f = common.fmt_ci
    for key in ("small", "large"):
        e = mech.get(key) if mech else None
        if not e:
            continue
        t = e["tan_theta"]
        line = (f"{key} flocks: tan(theta) ~ ||F_p|| has elasticity "
                f"{f(t['elasticity'], t['elasticity_ci'])} in n (Remark 1's fixed number of engaged "
                f"birds: -1)")
        if "radius" in e:
            r = e["radius"]
            line += (f"; the relaxed flock radius has elasticity "
                     f"{f(r['elasticity'], r['elasticity_ci'])} ({r['median_m'][0]:.1f} m at "
                     f"n = {r['sizes'][0]:g}, {r['median_m'][-1]:.1f} m at n = {r['sizes'][-1]:g})")
        lines.append(line + ".")
    return lines


def remark1_table(path: str, split: Any = "auto", B: int = 2000, seed: int = 0,
                  drop_nan: bool = False) -> dict[str, Any]:
    """Load a dpmin sweep's results with ``law.load_rows`` and test Remark 1 (and its
    mechanism, ``mechanism``, when the results have ``theta_rad``)."""
    n, d, notes = law.load_rows(path, drop_nan=drop_nan)
    out = remark1(n, d, split, B, seed)
    out["results"] = path
    out["notes"] = notes
    out["data"] = dict(n=n.tolist(), d=d.tolist())
    out["mechanism"] = mechanism(common.read_table(path), out["split"], B, seed)
    out["findings"] += _mechanism_findings(out["mechanism"])
    return out


def plot_remark1(out: dict[str, Any], path: str, title: str | None = None) -> str:
    """(a) D_p,min against n on log-log axes with the power laws fitted in each range and
    reference slopes 0 and 1; (b) D_p,min / n against n (flat where D is proportional)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    n = np.asarray(out["data"]["n"], float)
    d = np.asarray(out["data"]["d"], float)
    sizes = np.unique(n)
    med = np.array([np.median(d[n == s]) for s in sizes])
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.3))
    ax.scatter(n, d, s=10, color="0.5", alpha=0.4, label="per seed")
    ax.plot(sizes, med, "ko", ms=4, label="median per n")
    for key, col in (("small", "C0"), ("large", "C1")):
        R = out.get(key)
        if not R:
            continue
        s = np.asarray(R["sizes"], float)
        g = np.geomspace(s.min(), s.max(), 50)
        x, y = np.log(n[np.isin(n, s)]), np.log(d[np.isin(n, s)])
        a, b = _ols(x, y)
        ax.plot(g, np.exp(b) * g ** a, color=col,
                label=f"{key}: elasticity {R['elasticity']:.2f}")
    ax.plot(sizes, np.maximum(150.0, 17.0 * sizes), "r:", label="paper: max(150 m, 17 n)")
    ax.axvline(out["split"], color="0.6", ls="--", lw=0.8, label=f"split n = {out['split']:.1f}")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("flock size n")
    ax.set_ylabel("D_p,min (m)")
    ax.set_title("(a) Remark 1: slope 0 (independent), 1 (proportional) on log-log", fontsize=9)
    ax.legend(fontsize=7)
    ax.grid(alpha=0.3, which="both")
    ax2.scatter(n, d / n, s=10, color="0.5", alpha=0.4)
    ax2.plot(sizes, med / sizes, "ko-", ms=4, label="median D_p,min / n")
    ax2.axhline(17.0, color="r", ls=":", label="paper: 17 m per bird")
    ax2.axvline(out["split"], color="0.6", ls="--", lw=0.8)
    ax2.set_xscale("log")
    ax2.set_yscale("log")
    ax2.set_xlabel("flock size n")
    ax2.set_ylabel("D_p,min / n (m per bird)")
    ax2.set_title("(b) D_p,min / n: flat where D is proportional to n", fontsize=9)
    ax2.legend(fontsize=7)
    ax2.grid(alpha=0.3, which="both")
    from matplotlib.ticker import FixedLocator, NullFormatter, ScalarFormatter

    ticks = [t for t in (1, 2, 3, 5, 8, 10, 16, 24, 32, 48, 64, 100, 128, 256)
             if sizes.min() <= t <= sizes.max()]
    for a in (ax, ax2):
        a.xaxis.set_major_locator(FixedLocator(ticks))
        a.xaxis.set_major_formatter(ScalarFormatter())
        a.xaxis.set_minor_formatter(NullFormatter())
        a.yaxis.set_minor_formatter(NullFormatter())
        a.yaxis.set_major_formatter(ScalarFormatter())
    dn = d / n
    ax2.yaxis.set_major_locator(FixedLocator(
        [t for t in (1, 2, 3, 5, 10, 17, 20, 30, 50, 100, 200)
         if dn.min() / 1.2 <= t <= dn.max() * 1.2]))
    return common.save_figure(fig, path, title)



def split_arg(text: str):
    """``--split``: ``auto``, ``paper`` or a finite number (AnalysisError otherwise)."""
    if text in ("auto", "paper"):
        return text
    try:
        v = float(text)
    except ValueError:
        raise common.AnalysisError(f"--split: expected auto, paper or a number, got {text!r}") from None
    if not math.isfinite(v):
        raise common.AnalysisError(f"--split must be finite, got {text!r}")
    return v
