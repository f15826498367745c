"""Why Fig. 16 : Fig. 17 is not the paper's 2.6 with Table I, and what flock would give it.

The paper's Section VIII herding distances are about 700, 270 and 150 m (Figs. 16, 17, 18), i.e.
Fig. 16 : 17 ~ 2.6 and Fig. 17 : 18 ~ 1.8. Eq. (20) makes a herding distance roughly
R_div / theta (1 + tau_f / tau_e) with theta ~ ||F_p|| / (k_g ||v_d||), so a ratio of herding
distances is, to first order, the inverse ratio of the pushes the pursuer can exert. The best push
from the permissible set X_p (eq. 13) is rho_F of eq. (18) (``geometry.push_bound``), and
rho_F(R_min = 5 m) / rho_F(R_min = 8 m) depends on how many birds lie within R_fear of a point
8 m or 5 m from the flock, i.e. on the flock's spacing.

This study herds the three presets on several neighbour graphs of eq. (2) (J_i subset of N_i):

* ``undirected`` (J_i = N_i, the presets' default): with R_com = 15 m every bird of 16 sees almost
  every other, cohesion wins and the relaxed flock has a nearest-neighbour spacing of about 2.4 m;
* ``sknn:K`` (the K nearest made undirected, so f = 0 in eq. 14 still holds): a sparse flock whose
  adjacent birds sit near R_safe = 5 m, the paper's "steady-state distance between two adjacent
  members".

For each graph and seed it reports the herding distances, their ratios, the initial flock's
radius and nearest-neighbour spacing and rho_F(5) / rho_F(8) of the Fig. 16-17 flock. The start
distances are longer than the presets' (2500 / 1200 / 400 m) so that the slower sparse flocks
are herded before they reach the PZ; the herding distance hardly depends on the start distance
once the start is beyond D_p,min (docs/parameters.md).

Python::

    from jaxflock.analysis.ratios import study
    out = study(["undirected", "sknn:3"], seeds=[0, 1])

Command line (bad input: one line on stderr, exit 2)::

    jaxflock analyse ratios [--graphs undirected sknn:2 sknn:3 sknn:4 sknn:6]
        [--seeds 0 1 2] [--fig18-angle DEG] [--json] [--out F.json] [--plot F.png]
"""
from __future__ import annotations

import math
import time
from typing import Any, Sequence

import numpy as np

from jaxflock import paper
from jaxflock.analysis.common import AnalysisError, save_figure




__all__ = ["study", "plot_study", "markdown_table", "PAPER", "START", "GRAPHS"]

#: the paper's herding distances, m (Section VIII): the presets' calibration targets
PAPER = dict(paper.HERDING_DISTANCE_M)
#: start distances of this study, m
START = {"paper-fig16": 2500.0, "paper-fig17": 1200.0, "paper-fig18": 400.0}
GRAPHS = ("undirected", "sknn:2", "sknn:3", "sknn:4", "sknn:6")
NAMES = tuple(PAPER)


#: The study compares herding distances with the best push rho_F, so it runs the readings of
#: Alg. 1-2 that fly the best-rho waypoints (greedy selection; docs/interpretations.md): the
#: printed selection keeps weaker waypoints (Fig. 16 : 17 = 3.44 on seed 0 against rho_F's 4.52)
#: and the numbers of docs/parameters.md were measured this way.
READINGS = dict(selection="greedy", sampling="box", node_advance="latched")


def study(graphs: Sequence[str] = GRAPHS, seeds: Sequence[int] = (0, 1, 2),
          fig18_angle_deg: float | None = None, progress=None) -> dict[str, Any]:
    """Herd the three presets on each graph for each seed (float64 if x64 is on).

    ``fig18_angle_deg`` turns Fig. 18's line (``linear_angle_deg``: 90 = in file along v_d, the
    preset; 0 = abreast); None keeps the preset's.

    Returns ``dict(rows=[...], graphs={graph: summary}, paper=...)``; a row is one (graph, seed)
    with the three herding distances (NaN for a failed run), the ratios, rho_F(5), rho_F(8) and
    their ratio, and the initial Fig. 16-17 flock's radius and nearest-neighbour spacing.
    """
    import jax  # here, not at the top: the command line reads this module's help without JAX

    from jaxflock import metrics, presets
    from jaxflock.herding import herd_batch, stack_scenarios
    from jaxflock.herding.geometry import push_bound
    from jaxflock.params import parse_graph

    graphs = [str(g) for g in graphs]
    seeds = [int(s) for s in seeds]
    if not graphs or not seeds:
        raise AnalysisError("need at least one graph and one seed")
    for g in graphs:
        parse_graph(g)
    rows: list[dict[str, Any]] = []
    steps = int(math.ceil((max(START.values()) + 50.0) * 1.5 / 0.05))
    for g in graphs:
        t0 = time.perf_counter()
        scs, lab = [], []
        for name in NAMES:
            for sd in seeds:
                over = dict(n_max=16, steps=steps, stride=0, graph=g, seed=sd,
                            start_distance=START[name], **READINGS)
                if name == "paper-fig18" and fig18_angle_deg is not None:
                    over["linear_angle_deg"] = float(fig18_angle_deg)
                sc, cfg, _ = presets.build(name, over, pursuer_on=True)
                scs.append(sc)
                lab.append((name, sd))
        keys = jax.numpy.stack([jax.random.PRNGKey(sd) for _, sd in lab])
        summ, _ = herd_batch(keys, stack_scenarios(scs), cfg)
        hd = np.asarray(summ["herding_distance_m"], float)
        ok = np.asarray(summ["success"], bool)
        frag = np.asarray(summ["fragmented"], bool)
        for sd in seeds:
            i16, i17, i18 = (lab.index((name, sd)) for name in NAMES)
            sc16 = scs[i16]
            m = np.asarray(sc16.mask, bool)
            x0 = np.asarray(sc16.x0, float)[m]
            fp = sc16.flock
            r5, _ = push_bound(x0, None, float(fp.k_p), float(fp.R_fear), 5.0)
            r8, _ = push_bound(x0, None, float(fp.k_p), float(fp.R_fear), 8.0)
            d = {name: float(hd[i]) for name, i in zip(NAMES, (i16, i17, i18))}
            rows.append(dict(
                graph=g, seed=sd,
                **{f"D_{name[6:]}_m": d[name] for name in NAMES},
                success=[bool(ok[i]) for i in (i16, i17, i18)],
                fragmented=[bool(frag[i]) for i in (i16, i17, i18)],
                ratio_16_17=d["paper-fig16"] / d["paper-fig17"],
                ratio_17_18=d["paper-fig17"] / d["paper-fig18"],
                rho_F_5=r5, rho_F_8=r8, rho_ratio=r5 / r8,
                radius_m=float(metrics.radius(x0)),
                spacing_m=float(metrics.mean_nearest_distance(x0))))
        if progress:
            progress(f"{g}: {len(seeds)} seeds in {time.perf_counter() - t0:.0f} s")
    summary = {}
    for g in graphs:
        rs = [r for r in rows if r["graph"] == g]
        mean = {name: float(np.nanmean([r[f"D_{name[6:]}_m"] for r in rs])) for name in NAMES}
        summary[g] = dict(
            mean_D_m=mean,
            ratio_16_17=mean["paper-fig16"] / mean["paper-fig17"],
            ratio_17_18=mean["paper-fig17"] / mean["paper-fig18"],
            rho_ratio=float(np.mean([r["rho_ratio"] for r in rs])),
            spacing_m=float(np.mean([r["spacing_m"] for r in rs])),
            radius_m=float(np.mean([r["radius_m"] for r in rs])),
            successes=int(sum(sum(r["success"]) for r in rs)), runs=3 * len(rs),
            fragmented=int(sum(sum(r["fragmented"]) for r in rs)))
    paper = dict(D_m=PAPER, ratio_16_17=PAPER["paper-fig16"] / PAPER["paper-fig17"],
                 ratio_17_18=PAPER["paper-fig17"] / PAPER["paper-fig18"])
    return dict(rows=rows, graphs=summary, paper=paper, start_distance_m=START,
                seeds=seeds, fig18_angle_deg=fig18_angle_deg)


def plot_study(out: dict, path: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(11, 4.6))
    for g, s in out["graphs"].items():
        a.plot(s["ratio_16_17"], s["ratio_17_18"], "o", ms=8, label=f"{g} (spacing "
               f"{s['spacing_m']:.1f} m)")
        rs = [r for r in out["rows"] if r["graph"] == g]
        b.plot([r["rho_ratio"] for r in rs], [r["ratio_16_17"] for r in rs], "o", label=g)
    p = out["paper"]
    a.plot(p["ratio_16_17"], p["ratio_17_18"], "k*", ms=16, label="paper")
    a.set_xlabel("herding distance Fig. 16 : Fig. 17")
    a.set_ylabel("herding distance Fig. 17 : Fig. 18")
    a.set_title("the two ratios, one point per graph (mean over seeds)")
    a.legend(fontsize=8)
    lim = [2.0, 5.0]
    b.plot(lim, lim, "k--", lw=1, label="y = x")
    b.axhline(p["ratio_16_17"], color="k", ls=":", lw=1)
    b.set_xlabel(r"$\rho_F$(5 m) / $\rho_F$(8 m) of the initial flock (eq. 18)")
    b.set_ylabel("measured Fig. 16 : Fig. 17")
    b.set_title("best-push ratio predicts the distance ratio")
    b.legend(fontsize=8)
    return save_figure(fig, path)


def markdown_table(out: dict) -> str:
    """The per-graph summary of ``study`` as a Markdown table."""
    lines = ["| graph | spacing m | radius m | Fig. 16 m | Fig. 17 m | Fig. 18 m | 16:17 | "
             "17:18 | rho_F(5)/rho_F(8) | success |", "|---" * 10 + "|"]
    for g, s in out["graphs"].items():
        d = s["mean_D_m"]
        lines.append(f"| {g} | {s['spacing_m']:.2f} | {s['radius_m']:.1f} | "
                     f"{d['paper-fig16']:.0f} | {d['paper-fig17']:.0f} | {d['paper-fig18']:.0f} | "
                     f"{s['ratio_16_17']:.2f} | {s['ratio_17_18']:.2f} | {s['rho_ratio']:.2f} | "
                     f"{s['successes']}/{s['runs']} |")
    p = out["paper"]
    lines.append(f"| paper | | | 700 | 270 | 150 | {p['ratio_16_17']:.2f} | "
                 f"{p['ratio_17_18']:.2f} | | |")
    return "\n".join(lines)
