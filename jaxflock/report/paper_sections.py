"""The sections that check the paper's printed numbers: Table I and eqs. (11)-(13)."""
from __future__ import annotations

import math

import numpy as np

from jaxflock import paper, theory
from jaxflock.params import FlockParams
from jaxflock.report.page import TITLES, Section, md_table, write_table

__all__ = ["section_table1", "section_bounds"]


def section_table1(ctx) -> Section:
    s = Section("table1", TITLES["table1"])
    p = FlockParams.paper()
    rows, ok = [], True
    for k, v in paper.TABLE_I.items():
        ours = float(getattr(p, k))
        same = math.isclose(ours, v, rel_tol=1e-12)
        ok &= same
        rows.append([k, v, ours, paper.TABLE_I_UNITS[k], same])
    v_d = np.asarray(p.v_d, float)
    rows.append(["v_d", "not given", str(v_d.tolist()), "m/s", "our choice (docs/parameters.md)"])
    header = ["symbol", "Table I (decoded)", "FlockParams.paper()", "unit", "equal"]
    s.tables += write_table(ctx["out"], "table1", header, rows)
    s.body.append(md_table(header, rows))
    s.body.append("Table I's left column was lost in the text extraction; docs/model.md decodes "
                  "it as the only assignment that reproduces the paper's own eqs. (11)-(12) "
                  "numbers (next section). " + ("Every value matches." if ok else
                                                "**Some values differ.**"))
    s.data = dict(all_equal=bool(ok), v_d=v_d.tolist())
    if not ok:
        s.status = "failed"
        s.error = "FlockParams.paper() differs from Table I"
    return s


def section_bounds(ctx) -> Section:
    s = Section("bounds", TITLES["bounds"])
    p = FlockParams.paper()
    b = theory.approach_bounds(p, paper.EQ11_C)
    dense, sparse = float(b.r_min_dense), float(b.r_min_sparse)
    Rd, Rs = float(b.R_min_dense), float(b.R_min_sparse)
    rows = [["eq. (11), dense flock, c = 0.5", f"{dense:.3f}", paper.APPROACH_BOUNDS_M["r_min_dense"],
             f"{dense - paper.APPROACH_BOUNDS_M['r_min_dense']:+.3f}", f"{Rd:.3f}"],
            ["eq. (12), sparse flock", f"{sparse:.3f}", paper.APPROACH_BOUNDS_M["r_min_sparse"],
             f"{sparse - paper.APPROACH_BOUNDS_M['r_min_sparse']:+.3f}", f"{Rs:.3f}"]]
    header = ["bound", "jaxflock (m)", "paper (m)", "difference (m)", "eq. (13): max(R_agg, .) (m)"]
    s.tables += write_table(ctx["out"], "approach_bounds", header, rows)
    s.body.append(md_table(header, rows))
    s.body.append(
        f"Command: `jaxflock theory --preset paper --json`. Eq. (11) = {dense:.3f} m (the paper "
        f"prints 5.34: truncated), eq. (12) = {sparse:.3f} m (the paper's 6.4: rounded); both "
        f"exceed R_agg = {float(p.R_agg):g} m, so eq. (13) keeps them. Section VIII's "
        f"conservative bound of {paper.FIG16_R_MIN_M:g} m (Fig. 16) lies above both; "
        f"Figs. 17-18 use R_agg = {float(p.R_agg):g} m.")
    s.data = dict(r_min_dense=dense, r_min_sparse=sparse, R_min_dense=Rd, R_min_sparse=Rs,
                  paper=dict(paper.APPROACH_BOUNDS_M))
    ok = (abs(dense - paper.EQ11_R_MIN_DENSE_M) < 0.01
          and abs(sparse - paper.EQ12_R_MIN_SPARSE_M) < 0.05)
    if not ok:
        s.status, s.error = "failed", "eqs. (11)-(12) do not reproduce the paper's numbers"
    return s


