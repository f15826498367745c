"""The robustness section: the study's success rates per policy and axis, read from
the sweep outputs of ``sweeps/robustness/*.toml`` (``jaxflock report --robustness-results
DIR``); the study itself (about 6,000 rollouts) is not run by the report."""
from __future__ import annotations

import os

from jaxflock.analysis import robustness
from jaxflock.report.page import TITLES, Missing, Section

__all__ = ["section_robustness"]

#: the study: each policy's D_p,min first (the success specs start at 1.2x it), then the rates
RUN = ("for p in drive hold mwaypoint param; do jaxflock sweep sweeps/robustness_dpmin/$p.toml "
       "--out out/robustness_dpmin/$p; done; for f in sweeps/robustness/*.toml; do jaxflock "
       "sweep $f --out out/robustness/$(basename $f .toml); done")


def section_robustness(ctx) -> Section:
    folder = ctx.get("robustness_results")
    if not folder:
        raise Missing(f"no robustness results given: run the study (`{RUN}`, docs/results.md "
                      f"result 15), then `jaxflock report --robustness-results out/robustness "
                      f"--robustness-dpmin out/robustness_dpmin`")
    s = Section("robustness", TITLES["robustness"])
    out = os.path.join(ctx["out"], "robustness")
    dp = ctx.get("robustness_dpmin")
    res = robustness.write(folder, out, dp)
    starts = ", ".join(f"{p} {g['start_m']:.0f} m" for p, g in res["per_policy"].items())
    s.body.append(f"{res['rollouts']} herding rollouts of the Fig. 17 flock (n = 16), one axis at "
                  f"a time around the nominal point (eq. 5, the true k_p, a perfect tracker, "
                  f"calm air); starts: {starts}; "
                  f"success rate with Wilson 95 % intervals. Results: `{folder}`; study: "
                  f"`{RUN}`; analysis: `jaxflock analyse robustness {folder}"
                  f"{' --dpmin ' + dp if dp else ''}`.")
    s.body.append(robustness.markdown(res["rows"]))
    if dp:
        eq = res["equal_margins"]
        s.body.append(robustness.policies_markdown(res["per_policy"]))
        mults = ", ".join(f"{p} {g['start_multiple']:.2f}x" for p, g in res["per_policy"].items())
        s.body.append(f"Starts over each policy's own nominal D_p,min: {mults}; "
                      + ("equal within 5 %: the success rates compare the policies at the same "
                         "relative room." if eq else "not equal: read each policy's column on "
                         "its own."))
    s.body.append("No single ranking: a policy can lose on one axis what it keeps on another; "
                  "read each axis. The comparison on held-out flocks, each policy at its own "
                  "D_p,min: docs/evaluation.md, docs/results.md result 18.")
    for a, path in res["files"]["figures"].items():
        s.figures.append(dict(path=path, caption=f"success rate against the {a} axis",
                              command=f"jaxflock analyse robustness {folder} --out {out}"))
    s.tables += [res["files"]["csv"], res["files"]["md"]]
    s.data = {k: v for k, v in res.items() if k != "rows"}
    return s
