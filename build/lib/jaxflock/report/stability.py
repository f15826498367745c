"""The stability section (Section III): the spectrum of G for a relaxed 16-bird flock."""
from __future__ import annotations

import os

from jaxflock import paper, plot, stability
from jaxflock.params import FlockParams
from jaxflock.report.page import TITLES, Section, md_table, write_table

__all__ = ["section_stability"]


def section_stability(ctx) -> Section:
    s = Section("stability", TITLES["stability"])
    out = ctx["out"]
    rep = stability.certify(16, FlockParams.paper(), "undirected", "3d", seed=0, t_relax=1000.0)
    fig = plot.plot_spectrum(rep, os.path.join(out, "fig", "spectrum.png"))
    s.figures.append(dict(path=fig, caption="eigenvalues of G (eq. 9) at the relaxed 3-D "
                                            "16-bird equilibrium (symlog real axis)",
                          command="jaxflock stability --preset paper --n 16 --out DIR "
                                  "(writes spectrum.png)"))
    d = rep.as_dict()
    rows = [[f"zero eigenvalues (Lemma 1: {paper.ZERO_EIGENVALUES})", d["zero_eigenvalues"]],
            ["max Re λ over non-zero (1/s)", f"{d['max_real_nonzero']:.3g}"],
            ["slowest internal rate (1/s)", f"{d['slowest_rate']:.3g}"],
            ["slowest rate / k_g", f"{d['timescale_ratio']:.3g}"],
            ["internal modes slower than k_g", d["modes_slower_than_k_g"]],
            ["Assumption 1", d["assumption1"]], ["Assumption 2", d["assumption2"]],
            ["CG modes at -k_g", d["cg_modes"]],
            ["spacing min / max (m)", f"{d['min_spacing']:.2f} / {d['max_spacing']:.2f}"],
            ["equilibrium residual", f"{d.get('residual', float('nan')):.2g}"]]
    s.tables += write_table(out, "stability", ["quantity", "value"], rows)
    s.body.append(md_table(["quantity", "value"], rows))
    s.body.append(
        "Theorem 1 applies when exactly six eigenvalues are zero (rigid translation and "
        "rotation) and the rest have negative real part. With Table I the shape modes are "
        "overdamped and much slower than the CG (no time-scale separation; docs/theory.md), and "
        "planar equilibria buckle out of plane; the 3-D flock here is the certified case.")
    for m in d.get("messages") or []:
        s.body.append(f"Note: {m}")
    s.data = {k: v for k, v in d.items() if k not in ("in_plane", "out_of_plane",
                                                       "steady_motion")}
    if not (d["assumption1"] and d["assumption2"] and d["zero_eigenvalues"] == paper.ZERO_EIGENVALUES):
        s.status, s.error = "failed", "the relaxed 16-bird flock was not certified stable"
    return s


