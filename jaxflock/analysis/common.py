"""What the analyses share: the one error type, table loading (bootstrap intervals:
``jaxflock.stats``), number formatting (also the report's) and the figure-save tail."""
from __future__ import annotations

import math
import os
from typing import Any, Sequence

import numpy as np

from jaxflock.errors import ParameterError
from jaxflock.fsio import save_figure as _save_atomically
from jaxflock.stats import bootstrap_ci

__all__ = ["AnalysisError", "read_table", "require_columns", "numeric_column", "column_label",
           "bootstrap_ci", "quantiles", "fmt", "fmt_ci", "save_figure", "md_table"]

#: axis labels of the columns that have a name in the paper; any other column is labelled by
#: its own name, with the unit its suffix says (``_m``: m, ``_s``: s, ``_rad``: rad)
LABELS = {"n": "flock size n (birds)", "dpmin_m": "D_p,min (m)",
          "dpmin_theorem2_m": "eq. (20) D_p,min (m)", "herding_distance_m": "herding distance (m)",
          "start_distance": "start distance (m)", "k_p": "k_p", "R_agg": "R_agg (m)"}
_UNITS = {"_m": "m", "_s": "s", "_rad": "rad", "_deg": "deg"}


def column_label(col: str) -> str:
    """The axis label of a results column: ``herding_distance_m`` -> ``herding distance (m)``."""
    if col in LABELS:
        return LABELS[col]
    for suffix, unit in _UNITS.items():
        if col.endswith(suffix) and len(col) > len(suffix):
            return f"{col[:-len(suffix)].replace('_', ' ')} ({unit})"
    return col


class AnalysisError(ParameterError):
    """Bad input to an analysis (the CLI prints it as one line and exits 2)."""


def read_table(path: str):
    """A results table (.parquet or .csv) as a DataFrame.

    Raises FileNotFoundError for a missing file, AnalysisError for an unreadable one."""
    import pandas as pd

    if not os.path.exists(path):
        raise FileNotFoundError(2, "no such file", path)
    try:
        if str(path).endswith(".csv"):
            return pd.read_csv(path)
        return pd.read_parquet(path)
    except Exception as exc:  # corrupt or not a table
        raise AnalysisError(f"cannot read {path} as a results table: {exc}") from exc


def require_columns(df, cols: Sequence[str], path: str = "table") -> None:
    """AnalysisError naming the first missing column."""
    for c in cols:
        if c not in df.columns:
            raise AnalysisError(f"{path} has no column {c!r} (columns: "
                                f"{', '.join(map(str, df.columns))})")


def numeric_column(df, col: str, what: str = "column", path: str = "results"):
    """``df[col]`` as float, or AnalysisError (one line) when the column is missing or is not
    numbers (strings, bools)."""
    import pandas as pd

    require_columns(df, (col,), path)
    s = df[col]
    if s.dtype.kind == "b" or s.dtype.kind not in "iuf":
        raise AnalysisError(f"{what} {col!r} is not a numeric column ({s.dtype})")
    return pd.to_numeric(s).to_numpy(float)


def quantiles(x: np.ndarray) -> dict[str, float]:
    """Median, quartiles, IQR, min and max of a 1-D sample."""
    x = np.asarray(x, float)
    q25, med, q75 = np.percentile(x, [25, 50, 75])
    return dict(median=float(med), q25=float(q25), q75=float(q75), iqr=float(q75 - q25),
                min=float(x.min()), max=float(x.max()))


def save_figure(fig, path: str, title: str | None = None) -> str:
    """The end of every study figure: ``title`` as the suptitle (if given), tight layout, the
    folder made, saved at 120 dpi, the figure closed. Returns ``path``."""
    import matplotlib.pyplot as plt

    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    _save_atomically(fig, path, dpi=120)
    plt.close(fig)
    return path


def fmt(value: Any, digits: int = 2) -> str:
    """``value`` with ``digits`` decimals; ``n/a`` for None, NaN and +-inf."""
    if value is None:
        return "n/a"
    value = float(value)
    return f"{value:.{digits}f}" if math.isfinite(value) else "n/a"


def fmt_ci(value: Any, ci: Any, digits: int = 2) -> str:
    """``1.96 [1.90, 2.01]`` (or just the value without an interval); a missing or non-finite
    number, the value or a bound, reads ``n/a``."""
    s = fmt(value, digits)
    if ci:
        s += f" [{fmt(ci[0], digits)}, {fmt(ci[1], digits)}]"
    return s


def md_table(header: list[str], rows: list[list[Any]]) -> str:
    """A Markdown table: bools as yes/no, floats to 4 significant digits (NaN, inf: n/a)."""

    def cell(v):
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return "n/a" if not math.isfinite(v) else f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)
