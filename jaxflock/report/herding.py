"""The herding sections: Figs. 16-18 (the three presets herded and drawn) and what sets their
herding-distance ratios (``jaxflock.analysis.ratios``)."""
from __future__ import annotations

import math
import os
import time

import jax
import numpy as np

from jaxflock import paper, plot, presets
from jaxflock.analysis import ratios
from jaxflock.herding import herd_jit
from jaxflock.report.page import TITLES, Section, log, md_table, write_table

__all__ = ["section_herding", "section_ratios", "HERDING_T_MAX", "HERDING_N_MAX"]

#: a t_max that covers all three presets, so that one compiled program serves all of them
HERDING_T_MAX = 1575.0
HERDING_N_MAX = 16


def section_herding(ctx) -> Section:
    s = Section("herding", TITLES["herding"])
    out = ctx["out"]
    fig_dir = os.path.join(out, "fig")
    os.makedirs(fig_dir, exist_ok=True)
    over = dict(n_max=HERDING_N_MAX, t_max=HERDING_T_MAX)
    sets = f"--set n_max={HERDING_N_MAX} --set t_max={HERDING_T_MAX:g}"
    rows, res = [], {}
    for name, fig in (("paper-fig16", "16"), ("paper-fig17", "17"), ("paper-fig18", "18")):
        scen, cfg, info = presets.build(name, over)
        t0 = time.monotonic()
        summ, traj = herd_jit(jax.random.PRNGKey(int(info["seed"])), scen, cfg)
        summ = {k: np.asarray(v) for k, v in summ.items()}
        traj = {k: np.asarray(v) for k, v in traj.items()}
        scen0, cfg0, _ = presets.build(name, dict(over, stride=0), pursuer_on=False)
        summ0, _ = herd_jit(jax.random.PRNGKey(int(info["seed"])), scen0, cfg0)
        summ0 = {k: np.asarray(v) for k, v in summ0.items()}
        log(f"{name}: herded in {time.monotonic() - t0:.1f} s (incl. compile), herding "
             f"distance {float(summ['herding_distance_m']):.1f} m")
        R_div = float(info["R_PZ"] + info["s"])
        hd = float(summ["herding_distance_m"])
        title = f"{name} (Fig. {fig}), n={info['n']}, herding distance {hd:.0f} m"
        path = os.path.join(fig_dir, f"fig{fig}.png")
        plot.herding_figure(traj, scen, path, summary=summ, R_PZ=float(info["R_PZ"]),
                            R_div=R_div, title=title)
        s.figures.append(dict(
            path=path, caption=f"Fig. {fig} reproduced: {name}, {info['n']} birds, approach "
                               f"bound {float(info['R_min']):g} m",
            command=f"jaxflock simulate --preset {name} {sets} --out {name}"))
        paper_m = paper.HERDING_DISTANCE_M[name]
        res[name] = dict(herding_distance_m=hd, success=bool(summ["success"]),
                         start_distance_m=float(summ["start_distance_m"]),
                         min_pursuer_distance_m=float(summ["min_pursuer_distance_m"]),
                         R_min_m=float(info["R_min"]),
                         radius_m=[float(summ["initial_radius_m"]), float(summ["max_radius_m"]),
                                   float(summ["final_radius_m"])],
                         theta_rad=float(summ["theta_rad"]), tau_e_s=float(summ["tau_e_s"]),
                         tau_f_s=float(summ["tau_f_s"]), paper_m=paper_m,
                         entered_pz_without_pursuer=bool(summ0["entered_pz"]))
        r = res[name]
        rows.append([name, int(info["n"]), r["R_min_m"], r["success"], f"{hd:.0f}", paper_m,
                     f"{hd / paper_m:.2f}", f"{r['min_pursuer_distance_m']:.2f}",
                     " / ".join(f"{v:.1f}" for v in r["radius_m"]),
                     r["entered_pz_without_pursuer"]])
    header = ["preset", "n", "approach bound (m)", "success", "herding distance (m)",
              "paper (m)", "ours / paper", "least pursuer distance (m)",
              "radius initial / max / final (m)", "without pursuer: enters PZ"]
    s.tables += write_table(out, "herding", header, rows)
    h = {k: v["herding_distance_m"] for k, v in res.items()}
    r1617 = h["paper-fig16"] / h["paper-fig17"]
    r1718 = h["paper-fig17"] / h["paper-fig18"]
    rat = [["Fig. 16 : Fig. 17", f"{r1617:.2f}", f"{paper.HERDING_RATIO_16_17:.2f}"],
           ["Fig. 17 : Fig. 18", f"{r1718:.2f}", f"{paper.HERDING_RATIO_17_18:.2f}"]]
    s.tables += write_table(out, "herding_ratios", ["ratio", "jaxflock", "paper"], rat)
    s.body.append(md_table(header, rows))
    s.body.append(md_table(["ratio", "jaxflock", "paper"], rat))
    s.body.append(
        "Float32, seed 0, the calibrated herder of docs/parameters.md. The three presets run "
        f"with `n_max = {HERDING_N_MAX}` and `t_max = {HERDING_T_MAX:g} s` so that one compiled "
        "program serves all of them (padding and a longer limit do not change a run: it ends "
        "when the flock reaches the line). " + " ".join(
            f"{lab}: {ours:.2f} against the paper's {theirs:.2f} "
            + ("(within 20 %)." if abs(ours / theirs - 1) <= 0.2 else
               f"(off by {100 * (ours / theirs - 1):+.0f} %).")
            for lab, ours, theirs in (("Fig. 16 : Fig. 17", r1617, paper.HERDING_RATIO_16_17),
                                     ("Fig. 17 : Fig. 18", r1718, paper.HERDING_RATIO_17_18)))
        + " Why Fig. 16 : Fig. 17 comes out larger than the paper's: at an 8 m bound the "
        "pursuer reaches only two or three birds of the packed relaxed flock inside R_fear, at "
        "5 m most of its front half (the next section measures it).")
    s.data = dict(presets=res, ratio_16_17=r1617, ratio_17_18=r1718,
                  paper_ratio_16_17=paper.HERDING_RATIO_16_17,
                  paper_ratio_17_18=paper.HERDING_RATIO_17_18)
    if not all(v["success"] for v in res.values()):
        s.status = "failed"
        s.error = "a preset did not herd successfully: " + ", ".join(
            k for k, v in res.items() if not v["success"])
    return s


def section_ratios(ctx) -> Section:
    s = Section("ratios", TITLES["ratios"])
    out = ctx["out"]
    if ctx["quick"]:
        graphs, seeds = ["undirected", "sknn:3"], [0]
    else:
        graphs, seeds = list(ratios.GRAPHS), [0, 1, 2]
    res = ratios.study(graphs, seeds, progress=log)
    path = ratios.plot_study(res, os.path.join(out, "fig", "preset_ratios.png"))
    seeds_txt = " ".join(map(str, seeds)) if len(seeds) > 1 else f"{seeds[0]},"
    cmd = (f"jaxflock analyse ratios --graphs {' '.join(graphs)} --seeds {seeds_txt} "
           f"--plot fig/preset_ratios.png")
    s.figures.append(dict(path=path, command=cmd, caption=(
        "Left: the two herding-distance ratios, one point per neighbour graph, against the "
        "paper's. Right: rho_F(5 m) / rho_F(8 m) of eq. (18) for the initial Fig. 16-17 flock "
        "against the measured Fig. 16 : Fig. 17, one point per seed")))
    header = ["graph", "spacing (m)", "radius (m)", "Fig. 16 (m)", "Fig. 17 (m)", "Fig. 18 (m)",
              "16 : 17", "17 : 18", "rho_F(5) / rho_F(8)", "success"]
    rows = []
    for g, v in res["graphs"].items():
        d = v["mean_D_m"]
        rows.append([g, f"{v['spacing_m']:.2f}", f"{v['radius_m']:.1f}",
                     *(f"{d[k]:.0f}" for k in ("paper-fig16", "paper-fig17", "paper-fig18")),
                     f"{v['ratio_16_17']:.2f}", f"{v['ratio_17_18']:.2f}",
                     f"{v['rho_ratio']:.2f}", f"{v['successes']}/{v['runs']}"])
    rows.append(["paper", "", "", *(f"{v:.0f}" for v in paper.HERDING_DISTANCE_M.values()),
                 f"{paper.HERDING_RATIO_16_17:.2f}", f"{paper.HERDING_RATIO_17_18:.2f}", "", ""])
    s.tables += write_table(out, "preset_ratios", header, rows)
    s.body.append(md_table(header, rows))
    G = res["graphs"]
    err = [abs(r["ratio_16_17"] / r["rho_ratio"] - 1) for r in res["rows"]
           if math.isfinite(r["ratio_16_17"])]
    r1617, r1718 = paper.HERDING_RATIO_16_17, paper.HERDING_RATIO_17_18
    best = min(G, key=lambda g: abs(G[g]["ratio_16_17"] - r1617))
    both = [g for g, v in G.items() if abs(v["ratio_16_17"] / r1617 - 1) <= 0.2
            and abs(v["ratio_17_18"] / r1718 - 1) <= 0.2]
    s.body.append(
        "The three presets herded on neighbour graphs of eq. (2) (J_i a subset of N_i), seeds "
        f"{', '.join(map(str, seeds))}, start distances 2500 / 1200 / 400 m, the mean herding "
        f"distance over seeds, {'float64' if jax.config.read('jax_enable_x64') else 'float32'}. "
        "`undirected` is the presets' own graph: with R_com = 15 m cohesion packs the 16 birds "
        f"at {G['undirected']['spacing_m']:.1f} m. `sknn:K` (the K nearest, made undirected) "
        "keeps adjacent birds near R_safe = 5 m, the spacing the paper gives its flocks. The ratio of the best pushes from X_p, "
        "rho_F(5 m) / rho_F(8 m) of eq. (18), predicts Fig. 16 : Fig. 17 to within "
        f"{100 * max(err):.0f} % per run (median {100 * float(np.median(err)):.0f} %). "
        f"Closest to the paper's {r1617:.1f}: {best}, with {G[best]['ratio_16_17']:.2f}, "
        f"and there Fig. 17 : Fig. 18 is {G[best]['ratio_17_18']:.2f} against the paper's "
        f"{r1718:.1f}. "
        + (f"Both ratios within 20 % of the paper's: {', '.join(both)}." if both else
           "No graph gives both ratios within 20 % of the paper's (docs/parameters.md)."))
    s.data = dict(graphs=res["graphs"], rows=res["rows"], paper=res["paper"])
    return s


