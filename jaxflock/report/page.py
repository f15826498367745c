"""The report's page pieces: the Section record, section titles (one table), Markdown and CSV
tables, the TOML writer of the report's sweep specs."""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
from typing import Any

from jaxflock.analysis.common import md_table  # noqa: F401 - the report's tables
from jaxflock.fsio import atomic_text_file, write_csv

__all__ = ["SECTIONS", "TITLES", "Section", "Missing", "log", "md_table", "write_table", "shown",
           "then", "write_toml"]

#: the sections of the page, in order, and their titles
TITLES = dict(table1="Table I: the flocking parameters",
              bounds="Eqs. (11)-(13): least approach distances",
              herding="Figs. 16-18: herding the paper's three flocks",
              ratios="Figs. 16-18: what sets the herding-distance ratios",
              dpmin="D_p,min(n): the fitted law and Remark 1",
              theorem2="Theorem 2: eq. (20) against the simulated D_p,min",
              stability="Section III: stability of a relaxed 16-bird flock",
              identification="Section VII-A: identifying k_g and k_p from a step response",
              policies="Pursuer policies and several pursuers: D_p,min per policy and k",
              robustness="Robustness: the policies against model error, noise and wind")
SECTIONS = tuple(TITLES)


@dataclasses.dataclass
class Section:
    """One section of the page."""

    key: str
    title: str
    status: str = "ok"  # ok | missing | failed
    body: list = dataclasses.field(default_factory=list)  # Markdown blocks
    figures: list = dataclasses.field(default_factory=list)  # dicts: path, caption, command
    tables: list = dataclasses.field(default_factory=list)  # paths
    data: dict = dataclasses.field(default_factory=dict)
    error: str | None = None
    seconds: float = 0.0


class Missing(Exception):
    """A file the section needs is not there, e.g. a sweep spec of the source checkout
    (reported as 'missing', not 'failed')."""



def log(msg: str) -> None:
    print(f"jaxflock report: {msg}", file=sys.stderr, flush=True)


def write_table(out: str, name: str, header: list[str], rows: list[list[Any]]) -> list[str]:
    """tables/NAME.csv and tables/NAME.md; returns both paths."""
    import pandas as pd

    d = os.path.join(out, "tables")
    os.makedirs(d, exist_ok=True)
    csv = os.path.join(d, f"{name}.csv")
    write_csv(csv, pd.DataFrame(rows, columns=header))
    md = os.path.join(d, f"{name}.md")
    with atomic_text_file(md) as fh:
        fh.write(md_table(header, rows) + "\n")
    return [csv, md]


def shown(path: str, out: str) -> str:
    """A results path as the page shows it: relative to DIR when inside it."""
    a, o = os.path.abspath(path), os.path.abspath(out)
    return os.path.relpath(a, o) if a.startswith(o + os.sep) else path


def then(cmd: str, more: str) -> str:
    return f"{cmd}; {more}" if cmd else more


def toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_toml(data: dict, path: str) -> str:
    """A sweep spec dict (tables of scalars and lists) as TOML."""
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        for k, v in table.items():
            lines.append(f"{k} = {toml_value(v)}")
        lines.append("")
    with atomic_text_file(path) as fh:
        fh.write("\n".join(lines))
    return path


