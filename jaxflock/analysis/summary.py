"""Any sweep's results at a glance: success rates with Wilson intervals, medians with bootstrap
intervals and counts, grouped by any columns.

``load`` reads a sweep's results as a pandas DataFrame (also ``jaxflock.load``).

Python::

    import jaxflock
    from jaxflock.analysis.summary import summarise, markdown, plot_summary

    df = jaxflock.load("out/smoke")              # results + the spec's settings as columns
    out = summarise(df, by=["n"], metrics=["herding_distance_m"])
    print(markdown(out))
    fig = plot_summary(out)                      # a matplotlib Figure

Command line (bad input: one line on stderr, exit 2)::

    jaxflock analyse summary out/smoke --by n,start_distance --metric herding_distance_m \
        [--format md|csv] [--json] [--out DIR]

Per group: ``runs`` (rows), ``successes`` and ``success_rate`` with its Wilson score interval
(``success_ci``; where the table has a ``success`` column), and per metric the median over the
group's finite values with a percentile-bootstrap interval (``METRIC_median``, ``METRIC_ci``)
and the number of finite values (``METRIC_runs``; a failed run's herding distance is NaN, so
this counts the runs the median is over).
"""
from __future__ import annotations

import json
import math
import os
from statistics import NormalDist
from typing import Any, Sequence

import numpy as np

from jaxflock.analysis.common import AnalysisError, bootstrap_ci, md_table, read_table
from jaxflock.stats import wilson

__all__ = ["load", "summarise", "wilson_ci", "markdown", "to_frame", "plot_summary",
           "write_outputs", "DEFAULT_METRICS"]

#: metrics summarised when none are named (those a table has)
DEFAULT_METRICS = ("herding_distance_m", "dpmin_m", "dpmin_theorem2_m")

#: columns that are bookkeeping, never a default grouping
_NOT_GROUPS = ("scenario_id", "seed")


def load(path: str | os.PathLike):
    """A sweep's results as a pandas DataFrame.

    Args:
      path: a sweep's output folder (``results.parquet`` + ``manifest.json``; a stopped sweep's
        finished ``parts/`` are read when there is no results.parquet yet), or a results file
        (.parquet or .csv).

    Returns:
      One row per scenario: ``scenario_id``, ``seed``, the swept keys (the spec's [grid], [zip]
      and [random] keys, under their own names), the run's results, and the spec's fixed
      settings ([base] and [config] values that are single numbers or strings) as constant
      columns where the results have no column of that name. ``df.attrs`` holds ``swept`` (the
      swept keys), ``mode`` and ``spec`` (the manifest's spec; empty for a bare file).
    """
    import glob

    import pandas as pd

    path = os.fspath(path)
    if not os.path.exists(path):
        raise FileNotFoundError(2, "no such file or folder", path)
    spec: dict[str, Any] = {}
    if os.path.isdir(path):
        res = os.path.join(path, "results.parquet")
        man = os.path.join(path, "manifest.json")
        if os.path.exists(res):
            df = read_table(res)
        else:
            parts = sorted(glob.glob(os.path.join(path, "parts", "*.parquet")))
            if not parts:
                raise AnalysisError(f"{path}: no results.parquet and no finished part (not a "
                                    "sweep folder, or the sweep has not finished a chunk)")
            df = pd.concat([read_table(p) for p in parts], ignore_index=True)
            if "scenario_id" in df.columns:
                df = df.sort_values("scenario_id", ignore_index=True)
        if os.path.exists(man):
            try:
                with open(man) as fh:
                    spec = dict(json.load(fh).get("spec") or {})
            except (ValueError, AttributeError) as exc:
                raise AnalysisError(f"cannot read {man}: {exc}") from None
    else:
        df = read_table(path)
    swept = [k for sec in ("grid", "zip") for k in (spec.get(sec) or {})]
    swept += [k for k in (spec.get("random") or {}) if k != "samples"]
    df = df.copy()
    for sec in ("base", "config"):
        for k, v in (spec.get(sec) or {}).items():
            if k not in df.columns and isinstance(v, (bool, int, float, str)):
                df[k] = v
    df.attrs.update(swept=[k for k in swept if k in df.columns], mode=spec.get("mode"),
                    spec=spec)
    return df


def wilson_ci(successes: int, runs: int, level: float = 0.95) -> list[float] | None:
    """Wilson score interval of a success rate ``successes / runs`` (None for no runs)."""
    if runs <= 0:
        return None
    return list(wilson(successes, runs, NormalDist().inv_cdf((1 + level) / 2)))


def _no_column(df, c: str, what: str) -> AnalysisError:
    import difflib

    close = difflib.get_close_matches(c, [str(x) for x in df.columns], n=1)
    hint = f"did you mean {close[0]!r}? " if close else ""
    return AnalysisError(f"no column {c!r} {what} ({hint}columns: "
                         f"{', '.join(map(str, df.columns))})")


def _check_by(df, by: Sequence[str]) -> None:
    for c in by:
        if c not in df.columns:
            raise _no_column(df, c, "to group by")
        if df[c].isna().all():
            raise AnalysisError(f"column {c!r} is empty (every value missing): cannot group by it")
    if len(by) > 3:
        raise AnalysisError(f"group by at most 3 columns, got {len(by)}")


def _check_metrics(df, metrics: Sequence[str]) -> None:
    for c in metrics:
        if c not in df.columns:
            raise _no_column(df, c, "to summarise")
        kind = df[c].dtype.kind
        if kind == "b" or kind not in "iuf":
            raise AnalysisError(f"column {c!r} is not numeric ({df[c].dtype}): a metric needs "
                                "numbers (group by it with --by instead)")


def default_by(df) -> list[str]:
    """The swept keys of a loaded sweep (``df.attrs['swept']``), at most 2; else none."""
    swept = [c for c in df.attrs.get("swept", []) if c in df.columns and c not in _NOT_GROUPS
             and df[c].nunique() > 1]
    return swept[:2]


def summarise(df, by: Sequence[str] | None = None, metrics: Sequence[str] | None = None,
              B: int = 1000, seed: int = 0, level: float = 0.95) -> dict[str, Any]:
    """Success rates (Wilson intervals), medians (bootstrap intervals) and counts per group.

    Args:
      df: a results table (``load``) or any DataFrame.
      by: columns to group by (None: the sweep's swept keys, ``default_by``; [] : one group).
      metrics: numeric columns to take medians of (None: those of ``DEFAULT_METRICS`` present).
      B: bootstrap resamples of each median's interval (0: no interval).
      seed: seed of the resampling; level: interval level in (0, 1).

    Returns:
      dict: ``by``, ``metrics``, ``level``, ``bootstrap``, ``runs`` (all rows), ``groups``
      (one dict per group: the group's values, ``runs``, ``successes``, ``success_rate``,
      ``success_ci``, and ``METRIC_median``, ``METRIC_ci``, ``METRIC_runs`` per metric).
    """
    if not 0 < level < 1:
        raise AnalysisError(f"level must be in (0, 1), got {level}")
    if B < 0:
        raise AnalysisError(f"bootstrap count must be >= 0, got {B}")
    if len(df) == 0:
        raise AnalysisError("the results are empty")
    by = default_by(df) if by is None else list(by)
    if metrics is None:
        metrics = [c for c in DEFAULT_METRICS if c in df.columns and df[c].dtype.kind in "iuf"]
    metrics = list(metrics)
    _check_by(df, by)
    _check_metrics(df, metrics)
    dup = set(by) & set(metrics)
    if dup:
        raise AnalysisError(f"column(s) {', '.join(sorted(dup))} both grouped by and summarised")
    has_success = "success" in df.columns
    groups = []
    parts = df.groupby(by, sort=True, dropna=False) if by else [((), df)]
    for i, (key, g) in enumerate(parts):
        key = key if isinstance(key, tuple) else (key,)
        row: dict[str, Any] = {c: (v.item() if hasattr(v, "item") else v) for c, v in zip(by, key)}
        row["runs"] = int(len(g))
        if has_success:
            s = int(g["success"].astype(bool).sum())
            row.update(successes=s, success_rate=s / len(g),
                       success_ci=wilson_ci(s, len(g), level))
        for m in metrics:
            x = g[m].to_numpy(float)
            x = x[np.isfinite(x)]
            row[f"{m}_runs"] = int(x.size)
            row[f"{m}_median"] = float(np.median(x)) if x.size else math.nan
            row[f"{m}_ci"] = (bootstrap_ci(lambda r: np.median(r, axis=1), x, B, seed + i, level)
                              if x.size > 1 else None)
        groups.append(row)
    return dict(by=by, metrics=metrics, level=level, bootstrap=int(B), runs=int(len(df)),
                success=has_success, groups=groups)


def _ci_text(ci) -> str:
    if not ci:
        return ""
    return f"[{ci[0]:.4g}, {ci[1]:.4g}]"


def _columns(out: dict[str, Any]) -> list[str]:
    cols = list(out["by"]) + ["runs"]
    if out["success"]:
        cols += ["successes", "success_rate", "success_ci"]
    for m in out["metrics"]:
        cols += [f"{m}_median", f"{m}_ci", f"{m}_runs"]
    return cols


def markdown(out: dict[str, Any]) -> str:
    """The summary as a Markdown table (numbers to 4 significant digits, intervals [lo, hi])."""
    cols = _columns(out)
    rows = [[_ci_text(r[c]) if c.endswith("_ci") else r[c] for c in cols] for r in out["groups"]]
    return md_table(cols, rows)


def to_frame(out: dict[str, Any]):
    """The summary as a DataFrame (each interval as two columns, ``..._lo`` and ``..._hi``)."""
    import pandas as pd

    recs = []
    for r in out["groups"]:
        rec = {}
        for c in _columns(out):
            if c.endswith("_ci"):
                ci = r[c] or [math.nan, math.nan]
                rec[c[:-3] + "_lo"], rec[c[:-3] + "_hi"] = ci
            else:
                rec[c] = r[c]
        recs.append(rec)
    return pd.DataFrame.from_records(recs)


def _label(row: dict[str, Any], cols: Sequence[str]) -> str:
    return ", ".join(f"{c}={row[c]:.4g}" if isinstance(row[c], float) else f"{c}={row[c]}"
                     for c in cols) or "all"


def plot_summary(out: dict[str, Any], ax=None):
    """Success rate (Wilson intervals) and each metric's median (bootstrap intervals) against
    the first grouping column, one line per value of the others. Returns the Figure.

    ``ax``: one Axes or a sequence of them (one per panel: success first, then the metrics);
    None makes a new figure."""
    import matplotlib.pyplot as plt

    panels = (["success_rate"] if out["success"] else []) + [f"{m}_median" for m in out["metrics"]]
    if not panels:
        raise AnalysisError("nothing to plot: no success column and no metric")
    if ax is None:
        fig, axes = plt.subplots(1, len(panels), figsize=(4.6 * len(panels), 3.8), squeeze=False)
        axes = list(axes[0])
    else:
        axes = list(ax) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
        if len(axes) < len(panels):
            raise AnalysisError(f"plot_summary needs {len(panels)} axes, got {len(axes)}")
        fig = axes[0].figure
    groups = out["groups"]
    by = out["by"]
    x_col, rest = (by[0], by[1:]) if by else (None, [])
    numeric_x = x_col is not None and all(isinstance(g[x_col], (int, float)) and
                                          not isinstance(g[x_col], bool) for g in groups)
    lines: dict[str, list] = {}
    for g in groups:
        lines.setdefault(_label(g, rest), []).append(g)
    ticks = sorted({str(g[x_col]) for g in groups}) if x_col and not numeric_x else None
    for a, col in zip(axes, panels):
        ci_col = "success_ci" if col == "success_rate" else col[:-len("_median")] + "_ci"
        for j, (lab, gs) in enumerate(lines.items()):
            if x_col is None:
                xs = np.array([0.0])
            elif numeric_x:
                xs = np.array([float(g[x_col]) for g in gs])
            else:
                xs = np.array([ticks.index(str(g[x_col])) for g in gs], float)
            ys = np.array([g[col] for g in gs], float)
            lo = np.array([(g[ci_col] or [np.nan, np.nan])[0] for g in gs], float)
            hi = np.array([(g[ci_col] or [np.nan, np.nan])[1] for g in gs], float)
            err = np.vstack([np.where(np.isfinite(lo), ys - lo, 0), np.where(np.isfinite(hi), hi - ys, 0)])
            a.errorbar(xs, ys, yerr=np.clip(err, 0, None), marker="o", ms=4, capsize=3,
                       label=lab if rest else None)
        if ticks is not None:
            a.set_xticks(range(len(ticks)), ticks)
        a.set_xlabel(x_col or "")
        if col == "success_rate":
            a.set_ylabel(f"success rate ({out['level']:.0%} Wilson interval)")
            a.set_ylim(-0.03, 1.03)
        else:
            a.set_ylabel(f"median {col[:-len('_median')]}")
        a.grid(alpha=0.3)
        if rest:
            a.legend(fontsize=7)
    fig.suptitle(f"{out['runs']} runs" + (f" by {', '.join(by)}" if by else ""), fontsize=10)
    fig.tight_layout()
    return fig


def write_outputs(out: dict[str, Any], folder: str) -> dict[str, str]:
    """summary.md, summary.csv, summary.json and summary.png in ``folder``; their paths."""
    import matplotlib.pyplot as plt

    from jaxflock.fsio import atomic_write_text, write_json

    os.makedirs(folder, exist_ok=True)
    files = dict(markdown=os.path.join(folder, "summary.md"),
                 csv=os.path.join(folder, "summary.csv"),
                 json=os.path.join(folder, "summary.json"),
                 figure=os.path.join(folder, "summary.png"))
    atomic_write_text(files["markdown"], markdown(out) + "\n")
    atomic_write_text(files["csv"], to_frame(out).to_csv(index=False))
    write_json(files["json"], out, indent=1)
    fig = plot_summary(out)
    fig.savefig(files["figure"], dpi=120)
    plt.close(fig)
    return files
