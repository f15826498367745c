"""Interval estimates shared by the analyses and the policy evaluations: the percentile
bootstrap (plain or stratified), its median and median-ratio forms, and Wilson's interval of a
proportion."""
from __future__ import annotations

import math
from typing import Callable

import numpy as np

from jaxflock.errors import ParameterError

__all__ = ["bootstrap_ci", "bootstrap_median", "wilson", "iqm", "performance_profile"]


def bootstrap_ci(stat: Callable[[np.ndarray], np.ndarray], x: np.ndarray, B: int = 2000,
                 seed: int = 0, level: float = 0.95, strata: np.ndarray | None = None):
    """Percentile bootstrap interval of ``stat`` over the rows of ``x``.

    Args:
      stat: maps a (B, N, ...) array of resamples to (B,) statistics (vectorised), or, when
        ``strata`` is given, is called once per resample on an (N, ...) array.
      x: (N, ...) data.
      B: resamples (0: no interval, returns None).
      seed: seed of the resampling (numpy default_rng).
      level: interval level in (0, 1).
      strata: (N,) labels; resample within each label (a stratified bootstrap: every stratum
        keeps its size), e.g. the flock size of a designed sweep.

    Returns:
      [lo, hi] or None when B == 0.
    """
    if not 0 < level < 1:
        raise ParameterError(f"level must be in (0, 1), got {level}")
    if B < 0:
        raise ParameterError(f"bootstrap count must be >= 0, got {B}")
    if B == 0:
        return None
    x = np.asarray(x)
    rng = np.random.default_rng(seed)
    if strata is None:
        idx = rng.integers(0, len(x), (int(B), len(x)))
        vals = np.asarray(stat(x[idx]), float)
    else:
        strata = np.asarray(strata)
        groups = [np.flatnonzero(strata == s) for s in np.unique(strata)]
        vals = np.empty(int(B))
        for b in range(int(B)):
            idx = np.concatenate([g[rng.integers(0, g.size, g.size)] for g in groups])
            vals[b] = float(stat(x[idx]))
    vals = vals[np.isfinite(vals)]
    if vals.size == 0:
        return None
    q = [(1 - level) / 2 * 100, (1 + level) / 2 * 100]
    return [float(v) for v in np.percentile(vals, q)]


def wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k / n (95 % by default)."""
    if n <= 0:
        return float("nan"), float("nan")
    p = k / n
    den = 1 + z * z / n
    c = (p + z * z / (2 * n)) / den
    h = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return max(0.0, c - h), min(1.0, c + h)


def bootstrap_median(a, b=None, reps: int = 2000, seed: int = 0, level: float = 0.95):
    """Percentile bootstrap (resampling seeds; ``analysis.common.bootstrap_ci``) of median(a),
    or of median(a) / median(b) with a, b paired by seed. NaNs are ignored in the medians.
    Returns (lo, hi), (nan, nan) when no resample gives a finite statistic."""
    import warnings

    a = np.asarray(a, float)
    x = a if b is None else np.stack([a, np.asarray(b, float)], axis=1)

    def stat(r):  # r: (reps, N) or (reps, N, 2) resamples
        with np.errstate(all="ignore"), warnings.catch_warnings():
            warnings.simplefilter("ignore")  # an all-NaN resample: nan, dropped
            if b is None:
                return np.nanmedian(r, axis=1)
            return np.nanmedian(r[..., 0], axis=1) / np.nanmedian(r[..., 1], axis=1)

    ci = bootstrap_ci(stat, x, B=reps, seed=seed, level=level)
    return (float("nan"), float("nan")) if ci is None else (ci[0], ci[1])


def iqm(x, axis: int = -1):
    """Interquartile mean (the mean of the middle 50 %, rliable's recommended aggregate: Agarwal
    et al. 2021, "Deep RL at the edge of the statistical precipice"): robust to a quarter of the
    values at either end being outliers or +inf. ``x`` (..., N) along ``axis``; NaNs are not
    allowed (a value the caller cannot rank must be +inf or dropped)."""
    x = np.sort(np.asarray(x, float), axis=axis)
    n = x.shape[axis]
    if n == 0:
        return float("nan")
    g = int(math.floor(0.25 * n))  # scipy.stats.trim_mean(x, 0.25): cut floor(n / 4) each end
    keep = np.take(x, np.arange(g, n - g), axis=axis)
    with np.errstate(invalid="ignore"):
        return np.mean(keep, axis=axis)


def performance_profile(x, taus) -> np.ndarray:
    """The share of the values of ``x`` at or below each threshold tau (a performance profile,
    rliable's ``create_performance_profile`` for a lower-is-better score): (len(taus),)."""
    x = np.asarray(x, float).ravel()
    taus = np.asarray(taus, float)
    if x.size == 0:
        return np.full(taus.shape, np.nan)
    return (x[None, :] <= taus[:, None]).mean(axis=1)
