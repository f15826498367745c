"""``jaxflock report``: one Markdown page (index.md with PNGs) that reproduces the paper.

Sections, each built on its own (a section that fails, or whose sweep spec file is missing, is
reported as such on the page, with the reason; the others still run):

1. Table I (decoded as in docs/model.md) against ``FlockParams.paper()``.
2. Eqs. (11)-(13): the approach bounds against the paper's 5.34 m and 6.4 m.
3. Figs. 16-18: the three presets herded (``jaxflock.herding``), figures by
   ``jaxflock.plot.herding_figure``, herding distances beside the paper's 700 / 270 / 150 m and
   their ratios; each flock also flown without the pursuer.
3b. What sets those ratios: the presets on several neighbour graphs
   (``jaxflock.analysis.ratios``), with rho_F of eq. (18) as the predictor.
4. D_p,min(n): a dpmin sweep (``jaxflock.sweep``), the law of ``jaxflock.analysis.law`` with
   bootstrap intervals beside the paper's max(150 m, 17 n), and Remark 1
   (``jaxflock.analysis.remark1``).
5. Theorem 2: eq. (20) against the simulated D_p,min (``jaxflock.analysis.theorem2``).
6. Stability (Section III): the spectrum of G for a relaxed 16-bird flock (``jaxflock.stability``).
7. Identification (Section VII-A): the step-response fit (``jaxflock.identify``) on synthetic
   egret centroid tracks, with the paper's k_g 1.5, ||F_p|| 7.8, k_p 1755 and its k_g slip.
8. Pursuer policies and several pursuers: D_p,min per policy and k from the
   recorded study ``policy_study.csv`` (package data; ``jaxflock.analysis.policies``;
   read, not rerun: the study takes about an hour on 2 cores).

Every figure carries the command that made it. ``quick=True`` runs a tiny D_p,min sweep (4 sizes
x 2 seeds, 25 m tolerance, one compiled bucket) and takes Theorem 2's statistics from its rows;
the full run uses ``sweeps/dpmin_quick.toml`` and ``sweeps/theorem2.toml`` (package data, or existing
results passed as ``dpmin_results`` / ``theorem2_results``, e.g. of ``sweeps/dpmin_vs_n.toml``). Sweeps are written under
DIR/sweeps/ and resume when the report is run again into the same DIR.

Modules, one per topic: ``page`` (the Section record, titles, tables, formatting),
``paper_sections`` (1-2), ``herding`` (3, 3b), ``dpmin`` (4-5 and the report's sweeps),
``stability`` (6), ``identification`` (7), ``policies`` (8), ``build`` (the page and report.json).
"""
import importlib
from typing import Any

from jaxflock.report.page import SECTIONS, TITLES, Section

__all__ = ["Section", "SECTIONS", "TITLES", "BUILDERS", "build_report", "quick_dpmin_spec"]

#: loaded on first use: the builders run herding and sweeps (JAX); the page alone does not
_LAZY = {"BUILDERS": "jaxflock.report.build", "build_report": "jaxflock.report.build",
         "quick_dpmin_spec": "jaxflock.report.dpmin"}


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
