"""The identification section (Section VII-A): the step-response fit on synthetic egret tracks."""
from __future__ import annotations

import dataclasses
import math
import os

import numpy as np

from jaxflock import paper
from jaxflock.analysis.common import save_figure
from jaxflock.identify import synthetic
from jaxflock.identify.step_response import fit_step_response, paper_egret, position_model
from jaxflock.identify.tracks import load_point, point_to_frame
from jaxflock.report.page import TITLES, Section, md_table, write_table
from jaxflock.fsio import write_csv

__all__ = ["section_identification"]


def section_identification(ctx) -> Section:
    s = Section("identification", TITLES["identification"])
    out = ctx["out"]
    idir = os.path.join(out, "identification")
    os.makedirs(idir, exist_ok=True)
    noise = 0.05
    cases = [("k_g = ln 2 / 1 s (the paper's reading: 50 % in 1 s)", math.log(2.0), "ln2"),
             ("k_g = 1.5 1/s (the paper's reported value)", 1.5, "1.5")]
    rows, fits, tracks = [], {}, {}
    for label, kg, tag in cases:
        t, x = synthetic.egret_cg_track(k_g=kg, noise=noise, seed=0)
        path = os.path.join(idir, f"egret_cg_kg{tag}.csv")
        write_csv(path, point_to_frame(t, x))
        res = fit_step_response(load_point(path), pursuer_distance=15.0, engaged_fraction=1.0)
        fits[tag] = res
        tracks[tag] = (t, x, kg, label)
        rows.append([label, f"{kg:.3f}", f"{res.k_g:.3f} ± {res.stderr['k_g']:.3f}",
                     f"{res.t_50:.2f}", f"{res.F_p_norm:.2f}", f"{res.k_p:.0f}",
                     f"{res.k_p_over_k_g:.0f}", f"{res.t_engage:.2f}"])
    e = paper.EGRET
    rows.append(["paper (Sec. VII-A)", "", f"{e['k_g']:g}", "≈ 1 (read off Fig. 13)",
                 f"{e['F_p_norm']:g}", f"{e['k_p']:g}", f"{e['k_p_over_k_g']:g}",
                 ""])
    header = ["synthetic egret track", "true k_g (1/s)", "fitted k_g (1/s)", "t_50 (s)",
              "‖F_p‖ (m/s²)", "k_p (m³/s²)", "k_p / k_g", "t_engage (s)"]
    s.tables += write_table(out, "identification", header, rows)
    note = paper_egret(fits["ln2"])
    fig = _plot_step(tracks, fits, os.path.join(out, "fig", "identification.png"))
    s.figures.append(dict(
        path=fig, caption="step response of the centroid velocity (finite differences of the "
                          "synthetic track) and the fitted first-order model",
        command=f"jaxflock fit synthetic --kind egret --noise {noise:g} --out id; jaxflock fit "
                f"step-response id/cg.csv --pursuer-distance 15 --json  (and --k-g 1.5)"))
    s.body.append(md_table(header, rows))
    s.body.append(
        "The synthetic track is Section VII-A's egret case: v_d = [-9, 2.5, 0] m/s before the "
        "engagement at t = 2.5 s, v_d^par = [-7.5, 7.5, 0] m/s during it, a first-order step "
        f"(eq. 19), position noise {noise:g} m, sampled at 30 Hz; the pursuer 15 m away with all "
        "birds engaged. The fit (jaxflock.identify.step_response) fits the exponential to the "
        "positions and recovers the true k_g in both cases.")
    s.body.append("**The k_g slip.** " + note["note"])
    s.data = dict(cases={tag: dataclasses.asdict(r) for tag, r in fits.items()},
                  paper=dict(paper.EGRET), note=note["note"])
    ok = all(abs(fits[tag].k_g - kg) / kg < 0.05 for (_, kg, tag) in cases)
    if not ok:
        s.status, s.error = "failed", "the step-response fit missed the true k_g by > 5 %"
    return s


def _plot_step(tracks, fits, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(tracks), figsize=(11, 4.0), squeeze=False)
    for ax, (tag, (t, x, kg, label)) in zip(axes[0], tracks.items()):
        r = fits[tag]
        v = np.gradient(x, t, axis=0)
        tt = np.linspace(t[0], t[-1], 400)
        xm = position_model(tt, np.zeros(3), r.v_d, r.v_par, r.k_g, r.t_engage)
        vm = np.gradient(xm, tt, axis=0)
        for j, (c, name) in enumerate((("C0", "north"), ("C1", "east"))):
            ax.plot(t, v[:, j], ".", ms=2, color=c, alpha=0.4, label=f"v_{name} (track)")
            ax.plot(tt, vm[:, j], "-", color=c, lw=1.2, label=f"v_{name} (fit)")
        ax.axvline(r.t_engage, color="0.4", ls="--", lw=0.8, label="engagement")
        ax.axvline(r.t_engage + r.t_50, color="C3", ls=":", lw=0.8,
                   label=f"t_50 = {r.t_50:.2f} s")
        ax.set_xlabel("t (s)")
        ax.set_ylabel("centroid velocity (m/s)")
        ax.set_title(f"{label}\nfit k_g = {r.k_g:.3f} 1/s, ‖F_p‖ = {r.F_p_norm:.2f}", fontsize=8)
        ax.set_ylim(-12, 10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=6, loc="lower right")
    return save_figure(fig, path)


