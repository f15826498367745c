"""The robustness section: the study's success rates per policy and axis, read from
the sweep outputs of ``sweeps/robustness/*.toml`` (``jaxflock report --robustness-results
DIR``); the study itself (about 6,000 rollouts) is not run by the report."""
from __future__ import annotations

import os

from jaxflock.analysis import robustness
from jaxflock.report.page import TITLES, Missing, Section

__all__ = ["section_robustness"]

RUN = ("for f in sweeps/robustness/*.toml; do jaxflock sweep $f --out out/robustness/"
       "$(basename $f .toml); done")


def section_robustness(ctx) -> Section:
    folder = ctx.get("robustness_results")
    if not folder:
        raise Missing(f"no robustness results given: run the study (`{RUN}`, docs/results.md "
                      f"result 15), then `jaxflock report --robustness-results out/robustness`")
    s = Section("robustness", TITLES["robustness"])
    out = os.path.join(ctx["out"], "robustness")
    res = robustness.write(folder, out)
    s.body.append(f"{res['rollouts']} herding rollouts of the Fig. 17 flock (n = 16) from 200 m, "
                  f"one axis at a time around the nominal point (eq. 5, the true k_p, a perfect "
                  f"tracker, calm air); success rate with Wilson 95 % intervals. Results: "
                  f"`{folder}`; study: `{RUN}`; analysis: `jaxflock analyse robustness "
                  f"{folder}`.")
    s.body.append(robustness.markdown(res["rows"]))
    lines = ["| policy | nominal | worst per axis | grace | mean rate | breaks (Wilson upper "
             "< 0.5) |", "|---|---|---|---|---|---|"]
    for pol, g in res["grace"].items():
        worst = "; ".join(f"{a} {w['rate']:.2f} ({w['at']})" for a, w in g["worst"].items())
        lines.append(f"| {pol} | {g['nominal']:.2f} | {worst} | {g['grace']:.2f} | "
                     f"{g['robust']:.2f} | "
                     f"{'; '.join(g['breaks']) or 'none'} |")
    s.body.append("\n".join(lines))
    s.body.append(f"Largest grace (the mean over the axes of the mean rate over each axis' "
                  f"points, divided by the nominal rate): {res['most_graceful']} (among "
                  f"policies with a nominal rate >= 0.5); largest mean rate over the axes: "
                  f"{res['most_robust']}. Not a ranking of the policies: every policy starts "
                  f"from the same distance, a different multiple of its own D_p,min, and none "
                  f"widens its margin for the noise; the margin-fair comparison is the held-out "
                  f"protocol's (docs/evaluation.md, docs/results.md result 18).")
    for a, path in res["files"]["figures"].items():
        s.figures.append(dict(path=path, caption=f"success rate against the {a} axis",
                              command=f"jaxflock analyse robustness {folder} --out {out}"))
    s.tables += [res["files"]["csv"], res["files"]["md"]]
    s.data = {k: v for k, v in res.items() if k != "rows"}
    return s
