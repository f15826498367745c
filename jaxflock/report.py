"""``jaxflock report``: one Markdown page (index.md with PNGs) that reproduces the paper.

Sections, each built on its own (a section whose piece is missing or fails is reported as such
on the page, with the reason; the others still run):

1. Table I (decoded, PAPER-NOTES.md) against ``FlockParams.paper()``.
2. Eqs. (11)-(13): the approach bounds against the paper's 5.34 m and 6.4 m.
3. Figs. 16-18: the three presets herded (``jaxflock.herding``), figures by
   ``jaxflock.plot.herding_figure``, herding distances beside the paper's 700 / 270 / 150 m and
   their ratios; each flock also flown without the pursuer.
3b. What sets those ratios: the presets on several neighbour graphs
   (``analysis/preset_ratios.py``), with rho_F of eq. (18) as the predictor.
4. D_p,min(n): a dpmin sweep (``jaxflock.sweep``), the law of ``analysis/dpmin_law.py`` with
   bootstrap intervals beside the paper's max(150 m, 17 n), and Remark 1
   (``analysis/remark1.py``).
5. Theorem 2: eq. (20) against the simulated D_p,min (``analysis/theorem2_check.py``).
6. Stability (Section III): the spectrum of G for a relaxed 16-bird flock (``jaxflock.stability``).
7. Identification (Section VII-A): the step-response fit (``jaxflock.identify``) on synthetic
   egret centroid tracks, with the paper's k_g 1.5, ||F_p|| 7.8, k_p 1755 and its k_g slip.

Every figure carries the command that made it. ``quick=True`` runs a tiny D_p,min sweep (4 sizes
x 2 seeds, 25 m tolerance, one compiled bucket) and takes Theorem 2's statistics from its rows;
the full run uses ``sweeps/dpmin_quick.toml`` and ``sweeps/theorem2.toml`` (or existing
results passed as ``dpmin_results`` / ``theorem2_results``, e.g. of ``sweeps/dpmin_vs_n.toml``). Sweeps are written under
DIR/sweeps/ and resume when the report is run again into the same DIR.
"""
from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
import traceback
from typing import Any, Callable

import numpy as np

from jaxflock.presets import PAPER_HERDING_M  # Section VIII's herding distances (m)

__all__ = ["Section", "SECTIONS", "build_report", "quick_dpmin_spec", "PAPER_HERDING_M"]

#: the paper's ratios of those herding distances
PAPER_R1617 = PAPER_HERDING_M["paper-fig16"] / PAPER_HERDING_M["paper-fig17"]
PAPER_R1718 = PAPER_HERDING_M["paper-fig17"] / PAPER_HERDING_M["paper-fig18"]
#: Table I as decoded in PAPER-NOTES.md (the only assignment that reproduces eqs. 11-12)
TABLE_I = dict(R_safe=5.0, R_com=15.0, R_fear=10.0, R_agg=5.0, k_s=0.02, k_a=0.4, k_g=0.2,
               k_p=10.0)
TABLE_I_UNITS = dict(R_safe="m", R_com="m", R_fear="m", R_agg="m", k_s="1/s^2", k_a="1/s",
                     k_g="1/s", k_p="m^3/s^2")
PAPER_BOUNDS = dict(r_min_dense=5.34, r_min_sparse=6.4)
#: the egret figures of Section VII-A
PAPER_EGRET = dict(k_g=1.5, F_p_norm=7.8, k_p=1755.0, k_p_over_k_g=1170.0)
#: a t_max that covers all three presets, so that one compiled program serves all of them
HERDING_T_MAX = 1575.0
HERDING_N_MAX = 16

SECTIONS = ("table1", "bounds", "herding", "ratios", "dpmin", "theorem2", "stability",
            "identification")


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
    """A piece the section needs is not there (reported as 'missing', not 'failed')."""


# ----------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------
def _repo_root() -> str:
    return os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _analysis(name: str):
    """analysis/<name>.py of the source tree (not installed with the package)."""
    from jaxflock.analysis_loader import load_analysis

    try:
        return load_analysis(name, os.path.join(_repo_root(), "analysis"))
    except FileNotFoundError:
        raise Missing(f"analysis/{name}.py not found (run from a source checkout)") from None


def _log(msg: str) -> None:
    print(f"jaxflock report: {msg}", file=sys.stderr, flush=True)


def _md_table(header: list[str], rows: list[list[Any]]) -> str:
    def cell(v):
        if isinstance(v, bool):
            return "yes" if v else "no"
        if isinstance(v, float):
            return "n/a" if not math.isfinite(v) else f"{v:.4g}"
        return str(v)

    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def _write_table(out: str, name: str, header: list[str], rows: list[list[Any]]) -> list[str]:
    """tables/NAME.csv and tables/NAME.md; returns both paths."""
    import pandas as pd

    d = os.path.join(out, "tables")
    os.makedirs(d, exist_ok=True)
    csv = os.path.join(d, f"{name}.csv")
    pd.DataFrame(rows, columns=header).to_csv(csv, index=False)
    md = os.path.join(d, f"{name}.md")
    with open(md, "w") as fh:
        fh.write(_md_table(header, rows) + "\n")
    return [csv, md]


def _shown(path: str, out: str) -> str:
    """A results path as the page shows it: relative to DIR when inside it."""
    a, o = os.path.abspath(path), os.path.abspath(out)
    return os.path.relpath(a, o) if a.startswith(o + os.sep) else path


def _then(cmd: str, more: str) -> str:
    return f"{cmd}; {more}" if cmd else more


def _fmt(v, digits=1):
    if v is None:
        return "n/a"
    v = float(v)
    return "n/a" if not math.isfinite(v) else f"{v:.{digits}f}"


def _ci(v, ci, digits=1):
    s = _fmt(v, digits)
    if ci:
        s += f" [{_fmt(ci[0], digits)}, {_fmt(ci[1], digits)}]"
    return s


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, float):
        return repr(v)
    return str(v)


def write_toml(data: dict, path: str) -> str:
    """A sweep spec dict (tables of scalars and lists) as TOML."""
    lines = []
    for section, table in data.items():
        lines.append(f"[{section}]")
        for k, v in table.items():
            lines.append(f"{k} = {_toml_value(v)}")
        lines.append("")
    with open(path, "w") as fh:
        fh.write("\n".join(lines))
    return path


# ----------------------------------------------------------------------------------------------
# sweeps
# ----------------------------------------------------------------------------------------------
def quick_dpmin_spec() -> dict:
    """The --quick D_p,min(n) sweep: 4 sizes x 2 seeds, one bucket, coarse tolerance."""
    return {
        "sweep": dict(name="report_quick_dpmin", kind="herding", mode="dpmin", seed=0,
                      repeats=2, buckets=[16], chunk_size=8, lanes=4),
        "base": dict(preset="paper-fig17", shape="dense"),
        "grid": dict(n=[2, 5, 9, 16]),
        "dpmin": dict(lo=50.0, hi=450.0, candidates=4, tol=25.0),
    }


def _load_spec_file(name: str) -> tuple[dict, str]:
    from jaxflock.sweep.spec import tomllib

    path = os.path.join(_repo_root(), "sweeps", name)
    if not os.path.isfile(path):
        raise Missing(f"sweeps/{name} not found (run from a source checkout)")
    with open(path, "rb") as fh:
        return tomllib.load(fh), path


def _run_spec(data: dict, out: str, name: str, progress: bool,
              source: str | None = None) -> tuple[str, str]:
    """Write DIR/sweeps/NAME.toml, run (or resume) it into DIR/sweeps/NAME; returns
    (results path, the command line; ``source``, the repository's spec file it copies, is the
    one named in the command)."""
    try:
        from jaxflock.sweep.engine import run_sweep
        from jaxflock.sweep.spec import load_spec
    except ImportError as exc:
        raise Missing(f"the sweep engine is not available: {exc}") from exc
    sdir = os.path.join(out, "sweeps")
    os.makedirs(sdir, exist_ok=True)
    spec_path = write_toml(data, os.path.join(sdir, f"{name}.toml"))
    spec = load_spec(spec_path)
    res_dir = os.path.join(sdir, name)
    _log(f"sweep {name}: {spec_path} -> {res_dir}")
    res = run_sweep(spec, res_dir, progress=progress)
    rel_spec = source or os.path.relpath(spec_path, out)
    rel_dir = os.path.relpath(res_dir, out)
    return res["results"], f"jaxflock sweep {rel_spec} --out {rel_dir}"


# ----------------------------------------------------------------------------------------------
# sections
# ----------------------------------------------------------------------------------------------
def section_table1(ctx) -> Section:
    from jaxflock.params import FlockParams

    s = Section("table1", "Table I: the flocking parameters")
    p = FlockParams.paper()
    rows, ok = [], True
    for k, v in TABLE_I.items():
        ours = float(getattr(p, k))
        same = math.isclose(ours, v, rel_tol=1e-12)
        ok &= same
        rows.append([k, v, ours, TABLE_I_UNITS[k], same])
    v_d = np.asarray(p.v_d, float)
    rows.append(["v_d", "not given", str(v_d.tolist()), "m/s", "our choice (docs/parameters.md)"])
    header = ["symbol", "Table I (decoded)", "FlockParams.paper()", "unit", "equal"]
    s.tables += _write_table(ctx["out"], "table1", header, rows)
    s.body.append(_md_table(header, rows))
    s.body.append("Table I's left column was lost in the text extraction; PAPER-NOTES.md decodes "
                  "it as the only assignment that reproduces the paper's own eqs. (11)-(12) "
                  "numbers (next section). " + ("Every value matches." if ok else
                                                "**Some values differ.**"))
    s.data = dict(all_equal=bool(ok), v_d=v_d.tolist())
    if not ok:
        s.status = "failed"
        s.error = "FlockParams.paper() differs from Table I"
    return s


def section_bounds(ctx) -> Section:
    s = Section("bounds", "Eqs. (11)-(13): least approach distances")
    try:
        from jaxflock import theory
    except ImportError as exc:
        raise Missing(f"jaxflock.theory is not available: {exc}") from exc
    from jaxflock.params import FlockParams

    p = FlockParams.paper()
    b = theory.approach_bounds(p, 0.5)
    dense, sparse = float(b.r_min_dense), float(b.r_min_sparse)
    Rd, Rs = float(b.R_min_dense), float(b.R_min_sparse)
    rows = [["eq. (11), dense flock, c = 0.5", f"{dense:.3f}", PAPER_BOUNDS["r_min_dense"],
             f"{dense - PAPER_BOUNDS['r_min_dense']:+.3f}", f"{Rd:.3f}"],
            ["eq. (12), sparse flock", f"{sparse:.3f}", PAPER_BOUNDS["r_min_sparse"],
             f"{sparse - PAPER_BOUNDS['r_min_sparse']:+.3f}", f"{Rs:.3f}"]]
    header = ["bound", "jaxflock (m)", "paper (m)", "difference (m)", "eq. (13): max(R_agg, .) (m)"]
    s.tables += _write_table(ctx["out"], "approach_bounds", header, rows)
    s.body.append(_md_table(header, rows))
    s.body.append(
        f"Command: `jaxflock theory --preset paper --json`. Eq. (11) = {dense:.3f} m (the paper "
        f"prints 5.34: truncated), eq. (12) = {sparse:.3f} m (the paper's 6.4: rounded); both "
        f"exceed R_agg = {float(p.R_agg):g} m, so eq. (13) keeps them. Section VIII's "
        f"conservative bound of 8 m (Fig. 16) lies above both; Figs. 17-18 use R_agg = 5 m.")
    s.data = dict(r_min_dense=dense, r_min_sparse=sparse, R_min_dense=Rd, R_min_sparse=Rs,
                  paper=dict(PAPER_BOUNDS))
    ok = abs(dense - 5.34) < 0.01 and abs(sparse - 6.4) < 0.05
    if not ok:
        s.status, s.error = "failed", "eqs. (11)-(12) do not reproduce the paper's numbers"
    return s


def section_herding(ctx) -> Section:
    s = Section("herding", "Figs. 16-18: herding the paper's three flocks")
    try:
        import jax

        from jaxflock import plot, presets
        from jaxflock.herding import herd_jit
    except ImportError as exc:
        raise Missing(f"the herding code is not available: {exc}") from exc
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
        _log(f"{name}: herded in {time.monotonic() - t0:.1f} s (incl. compile), herding "
             f"distance {float(summ['herding_distance_m']):.1f} m")
        R_div = float(info["R_PZ"] + info["s"])
        hd = float(summ["herding_distance_m"])
        title = f"{name} (Fig. {fig}), n={info['n']}, herding distance {hd:.0f} m"
        path = plot.herding_figure(traj, np.asarray(scen.mask, bool),
                                   os.path.join(fig_dir, f"fig{fig}.png"), R_PZ=float(info["R_PZ"]),
                                   R_div=R_div, side=float(summ["side"]),
                                   v_d=np.asarray(scen.flock.v_d, float), title=title)
        s.figures.append(dict(
            path=path, caption=f"Fig. {fig} reproduced: {name}, {info['n']} birds, approach "
                               f"bound {float(info['R_min']):g} m",
            command=f"jaxflock simulate --preset {name} {sets} --out {name}"))
        paper = PAPER_HERDING_M[name]
        res[name] = dict(herding_distance_m=hd, success=bool(summ["success"]),
                         start_distance_m=float(summ["start_distance_m"]),
                         min_pursuer_distance_m=float(summ["min_pursuer_distance_m"]),
                         R_min_m=float(info["R_min"]),
                         radius_m=[float(summ["initial_radius_m"]), float(summ["max_radius_m"]),
                                   float(summ["final_radius_m"])],
                         theta_rad=float(summ["theta_rad"]), tau_e_s=float(summ["tau_e_s"]),
                         tau_f_s=float(summ["tau_f_s"]), paper_m=paper,
                         entered_pz_without_pursuer=bool(summ0["entered_pz"]))
        r = res[name]
        rows.append([name, int(info["n"]), r["R_min_m"], r["success"], f"{hd:.0f}", paper,
                     f"{hd / paper:.2f}", f"{r['min_pursuer_distance_m']:.2f}",
                     " / ".join(f"{v:.1f}" for v in r["radius_m"]),
                     r["entered_pz_without_pursuer"]])
    header = ["preset", "n", "approach bound (m)", "success", "herding distance (m)",
              "paper (m)", "ours / paper", "least pursuer distance (m)",
              "radius initial / max / final (m)", "without pursuer: enters PZ"]
    s.tables += _write_table(out, "herding", header, rows)
    h = {k: v["herding_distance_m"] for k, v in res.items()}
    r1617 = h["paper-fig16"] / h["paper-fig17"]
    r1718 = h["paper-fig17"] / h["paper-fig18"]
    rat = [["Fig. 16 : Fig. 17", f"{r1617:.2f}", f"{PAPER_R1617:.2f}"],
           ["Fig. 17 : Fig. 18", f"{r1718:.2f}", f"{PAPER_R1718:.2f}"]]
    s.tables += _write_table(out, "herding_ratios", ["ratio", "jaxflock", "paper"], rat)
    s.body.append(_md_table(header, rows))
    s.body.append(_md_table(["ratio", "jaxflock", "paper"], rat))
    s.body.append(
        "Float32, seed 0, the calibrated herder of docs/parameters.md. The three presets run "
        f"with `n_max = {HERDING_N_MAX}` and `t_max = {HERDING_T_MAX:g} s` so that one compiled "
        "program serves all of them (padding and a longer limit do not change a run: it ends "
        "when the flock reaches the line). " + " ".join(
            f"{lab}: {ours:.2f} against the paper's {paper:.2f} "
            + ("(within 20 %)." if abs(ours / paper - 1) <= 0.2 else
               f"(off by {100 * (ours / paper - 1):+.0f} %).")
            for lab, ours, paper in (("Fig. 16 : Fig. 17", r1617, PAPER_R1617),
                                     ("Fig. 17 : Fig. 18", r1718, PAPER_R1718)))
        + " Why Fig. 16 : Fig. 17 comes out larger than the paper's: at an 8 m bound the "
        "pursuer reaches only two or three birds of the packed relaxed flock inside R_fear, at "
        "5 m most of its front half (the next section measures it).")
    s.data = dict(presets=res, ratio_16_17=r1617, ratio_17_18=r1718,
                  paper_ratio_16_17=PAPER_R1617, paper_ratio_17_18=PAPER_R1718)
    if not all(v["success"] for v in res.values()):
        s.status = "failed"
        s.error = "a preset did not herd successfully: " + ", ".join(
            k for k, v in res.items() if not v["success"])
    return s


def section_ratios(ctx) -> Section:
    s = Section("ratios", TITLES["ratios"])
    pr = _analysis("preset_ratios")
    out = ctx["out"]
    if ctx["quick"]:
        graphs, seeds = ["undirected", "sknn:3"], [0]
    else:
        graphs, seeds = list(pr.GRAPHS), [0, 1, 2]
    res = pr.study(graphs, seeds, progress=_log)
    path = pr.plot_study(res, os.path.join(out, "fig", "preset_ratios.png"))
    cmd = (f"python analysis/preset_ratios.py --graphs {' '.join(graphs)} --seeds "
           f"{' '.join(map(str, seeds))} --plot fig/preset_ratios.png")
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
    rows.append(["paper", "", "", *(f"{v:.0f}" for v in PAPER_HERDING_M.values()),
                 f"{PAPER_R1617:.2f}", f"{PAPER_R1718:.2f}", "", ""])
    s.tables += _write_table(out, "preset_ratios", header, rows)
    s.body.append(_md_table(header, rows))
    import jax

    G = res["graphs"]
    err = [abs(r["ratio_16_17"] / r["rho_ratio"] - 1) for r in res["rows"]
           if math.isfinite(r["ratio_16_17"])]
    best = min(G, key=lambda g: abs(G[g]["ratio_16_17"] - PAPER_R1617))
    both = [g for g, v in G.items() if abs(v["ratio_16_17"] / PAPER_R1617 - 1) <= 0.2
            and abs(v["ratio_17_18"] / PAPER_R1718 - 1) <= 0.2]
    s.body.append(
        "The three presets herded on neighbour graphs of eq. (2) (J_i a subset of N_i), seeds "
        f"{', '.join(map(str, seeds))}, start distances 2500 / 1200 / 400 m, the mean herding "
        f"distance over seeds, {'float64' if jax.config.read('jax_enable_x64') else 'float32'}. "
        "`undirected` is the presets' own graph: with R_com = 15 m cohesion packs the 16 birds "
        f"at {G['undirected']['spacing_m']:.1f} m. `sknn:K` (the K nearest, made undirected) "
        "keeps adjacent birds near R_safe = 5 m, the spacing the paper gives its flocks. The ratio of the best pushes from X_p, "
        "rho_F(5 m) / rho_F(8 m) of eq. (18), predicts Fig. 16 : Fig. 17 to within "
        f"{100 * max(err):.0f} % per run (median {100 * float(np.median(err)):.0f} %). "
        f"Closest to the paper's {PAPER_R1617:.1f}: {best}, with {G[best]['ratio_16_17']:.2f}, "
        f"and there Fig. 17 : Fig. 18 is {G[best]['ratio_17_18']:.2f} against the paper's "
        f"{PAPER_R1718:.1f}. "
        + (f"Both ratios within 20 % of the paper's: {', '.join(both)}." if both else
           "No graph gives both ratios within 20 % of the paper's (docs/parameters.md)."))
    s.data = dict(graphs=res["graphs"], rows=res["rows"], paper=res["paper"])
    return s


def _dpmin_results(ctx) -> tuple[str, str]:
    """(results path, command) of the D_p,min(n) sweep, run once and shared."""
    if "dpmin" in ctx["cache"]:
        return ctx["cache"]["dpmin"]
    if ctx.get("dpmin_results"):
        path = ctx["dpmin_results"]
        if not os.path.isfile(path):
            raise FileNotFoundError(2, "no such file", path)
        val = (os.path.abspath(path), "")
    elif ctx["quick"]:
        val = _run_spec(quick_dpmin_spec(), ctx["out"], "report_quick_dpmin", ctx["progress"])
    else:
        data, _ = _load_spec_file("dpmin_quick.toml")
        val = _run_spec(data, ctx["out"], "dpmin_quick", ctx["progress"],
                        source="sweeps/dpmin_quick.toml")
    ctx["cache"]["dpmin"] = val
    return val


def section_dpmin(ctx) -> Section:
    s = Section("dpmin", "D_p,min(n): the fitted law and Remark 1")
    law = _analysis("dpmin_law")
    r1 = _analysis("remark1")
    path, cmd = _dpmin_results(ctx)
    out = ctx["out"]
    B = ctx["bootstrap"]
    res = law.law_from_table(path, "both", B=B, seed=0)
    n, d, notes = law.load_rows(path)
    fig = law.plot_law(n, d, res["fits"], os.path.join(out, "fig", "dpmin_law.png"),
                       title="D_p,min against flock size: fitted laws and the paper's")
    rel = _shown(path, out)
    s.figures.append(dict(path=fig, caption="D_p,min(n): per-seed searches, medians, the fitted "
                                            "hinge and max(c0, k n) laws, the paper's max(150 m, 17 n)",
                          command=_then(cmd, f"python analysis/dpmin_law.py {rel} --model both "
                                             f"--bootstrap {B} --plot fig/dpmin_law.png")))
    rows = []
    for name, f in res["fits"].items():
        ci = f.get("ci") or {}
        rows.append([name, _ci(f["c0_m"], ci.get("c0_m"), 1),
                     _ci(f["slope_m_per_bird"], ci.get("slope_m_per_bird"), 2),
                     _ci(f["n_star"], ci.get("n_star"), 1), _fmt(f["rmse_m"], 1),
                     "yes" if f["n_star_at_edge"] else "no"])
    rows.append(["paper (Sec. VIII)", "150", "17", f"{150 / 17:.1f}", "", ""])
    header = ["law", "c0 (m) [95 % CI]", "slope (m/bird) [95 % CI]", "n* [95 % CI]", "rmse (m)",
              "n* on the edge"]
    s.tables += _write_table(out, "dpmin_law", header, rows)
    med = [[int(a), c, f"{b:.0f}", f"{max(150.0, 17.0 * a):.0f}"]
           for a, b, c in zip(res["sizes"], res["median_dpmin_m"], res["rows_per_size"])]
    s.tables += _write_table(out, "dpmin_by_n", ["n", "seeds", "median D_p,min (m)",
                                                 "paper max(150, 17 n) (m)"], med)
    s.body.append(f"Results: `{rel}` ({res['rows']} searches, sizes "
                  f"{', '.join(str(int(v)) for v in res['sizes'])}).")
    s.body.append(_md_table(header, rows))
    s.body.append(_md_table(["n", "seeds", "median D_p,min (m)", "paper max(150, 17 n) (m)"],
                            med))
    for note in notes + res.get("notes", []):
        s.body.append(f"Note: {note}.")
    # Remark 1
    rem = r1.remark1_table(path, "auto", B=B, seed=0)
    rfig = r1.plot_remark1(rem, os.path.join(out, "fig", "remark1.png"),
                           title="Remark 1: independent of n (small), proportional to n (large)")
    s.figures.append(dict(path=rfig, caption="Remark 1 on log-log axes and D_p,min / n",
                          command=f"python analysis/remark1.py {rel} --bootstrap {B} "
                                  f"--plot fig/remark1.png"))
    s.body.append("**Remark 1** (stratified bootstrap, 95 %):\n\n" +
                  "\n".join(f"- {line}" for line in rem["findings"]))
    rrows = []
    for key in ("small", "large"):
        R = rem.get(key)
        if R:
            rrows.append([key, ", ".join(f"{v:g}" for v in R["sizes"]),
                          _ci(R["elasticity"], R["elasticity_ci"], 2),
                          _ci(R["slope_m_per_bird"], R["slope_m_per_bird_ci"], 1),
                          _ci(R["intercept_m"], R["intercept_m_ci"], 0),
                          _ci(R["end_ratio"], R["end_ratio_ci"], 2)])
    rh = ["range", "sizes", "elasticity d log D / d log n", "slope (m/bird)", "intercept (m)",
          "D(n_max) / D(n_min)"]
    s.tables += _write_table(out, "remark1", rh, rrows)
    s.body.append(_md_table(rh, rrows))
    mech = rem.get("mechanism")
    if mech and mech.get("per_size"):
        mh = ["n", "median tan θ (∝ ‖F_p‖)", "n tan θ (∝ engaged Σ|H|)", "relaxed radius R_F (m)"]
        mrows = [[f"{m['n']:g}", f"{m['tan_theta']:.3f}", f"{m['n_tan_theta']:.2f}",
                  _fmt(m["radius_m"], 2)] for m in mech["per_size"]]
        s.tables += _write_table(out, "remark1_mechanism", mh, mrows)
        s.body.append("Remark 1's mechanism, measured (θ: mean heading during ENGAGE in the run "
                      "at D_p,min; tan θ = ‖F_p‖ / (k_g ‖v_d‖) below eq. 19):\n\n"
                      + _md_table(mh, mrows))
    s.body.append(
        "Remark 1 predicts elasticity 0 below the threshold and 1 above it; the paper reads "
        "max(150 m, 17 n) with n* near 9 off its simulations. Our herder is calibrated on "
        "Figs. 16-18 (docs/parameters.md) with parameters the paper does not give (‖v_d‖ = 1 "
        "m/s, R_PZ = 20 m, s = 10 m, τ_e = 4 s, pursuer 3 m/s), so the absolute numbers are "
        "ours; what differs is discussed in docs/results.md.")
    fits = {k: {kk: vv for kk, vv in v.items()} for k, v in res["fits"].items()}
    s.data = dict(results=path, law=dict(fits=fits, sizes=res["sizes"],
                                         median_dpmin_m=res["median_dpmin_m"]),
                  remark1={k: v for k, v in rem.items() if k not in ("data", "hinge")})
    return s


def section_theorem2(ctx) -> Section:
    s = Section("theorem2", "Theorem 2: eq. (20) against the simulated D_p,min")
    t2 = _analysis("theorem2_check")
    out = ctx["out"]
    if ctx.get("theorem2_results"):
        path = ctx["theorem2_results"]
        if not os.path.isfile(path):
            raise FileNotFoundError(2, "no such file", path)
        cmd = ""
        source = "the given Theorem 2 sweep"
    elif ctx["quick"]:
        path, cmd = _dpmin_results(ctx)
        source = "the rows of the D_p,min(n) sweep above (--quick: no separate Theorem 2 sweep)"
    else:
        data, _ = _load_spec_file("theorem2.toml")
        path, cmd = _run_spec(data, out, "theorem2", ctx["progress"],
                              source="sweeps/theorem2.toml")
        source = "sweeps/theorem2.toml (k_p x R_agg x tau_e, 4 seeds)"
    B = ctx["bootstrap"]
    res = t2.check_table(path, B=B, seed=0)
    fig = t2.plot_check(res, os.path.join(out, "fig", "theorem2.png"),
                        title="Theorem 2 (eq. 20) against the simulated D_p,min")
    files = t2.write_outputs(res, os.path.join(out, "tables", "theorem2"), figure=False)
    s.tables += [files["json"], files["groups_csv"], files["groups_md"], files["rows_csv"]]
    rel = _shown(path, out)
    s.figures.append(dict(path=fig, caption="(a) eq. (20) vs simulated D_p,min, with the "
                                            "lag-corrected prediction; (b) the ratio against "
                                            "the first-order CG-lag factor L",
                          command=_then(cmd, f"python analysis/theorem2_check.py {rel} "
                                             f"--bootstrap {B} --out tables/theorem2")))
    s.body.append(f"Data: {source}; {res['rows']} of {res['rows_total']} rows usable.")
    s.body.append("\n".join(f"- {line}" for line in res["findings"]))
    o, c, L = res["overall"], res["lag_corrected"], res["lag"]
    rows = [["eq. (20) / simulated", _ci(o["median"], o["median_ci"], 2),
             f"{o['q25']:.2f}-{o['q75']:.2f}", f"{o['min']:.2f}-{o['max']:.2f}",
             f"{100 * o['frac_conservative']:.0f} %"],
            ["lag factor L (model)", _ci(L["median"], L["median_ci"], 2),
             f"{L['q25']:.2f}-{L['q75']:.2f}", f"{L['min']:.2f}-{L['max']:.2f}", ""],
            ["eq. (20) / L / simulated", _ci(c["median"], c["median_ci"], 2),
             f"{c['q25']:.2f}-{c['q75']:.2f}", f"{c['min']:.2f}-{c['max']:.2f}",
             f"{100 * c['frac_conservative']:.0f} %"]]
    header = ["quantity", "median [95 % CI]", "IQR", "range", "share >= 1"]
    s.tables += _write_table(out, "theorem2_summary", header, rows)
    s.body.append(_md_table(header, rows))
    if res["groups"]:
        s.body.append(t2.groups_markdown(res))
    s.body.append(
        "Why eq. (20) is conservative: it assumes instantaneous switching (eq. 19), the flock on "
        "v_d^par during an engagement and back on v_d at once after it. The simulated centroid "
        "relaxes with time constant 1/k_g = 5 s, comparable with τ_e and τ_f, so it keeps "
        "turning between engagements and the heading θ measured during ENGAGE understates the "
        "cycle's lateral progress. The first-order pulse model e' = -k_g e + F_p 1[engaged] "
        "gives the over-prediction factor L(k_g τ_e, k_g τ_f) with no free parameter "
        "(analysis/theorem2_check.py); L -> 1 when k_g τ_e >> 1, L -> 1 + τ_f/τ_e when the "
        "cycle is short against 1/k_g. The simulation is not tuned towards eq. (20).")
    s.data = {k: v for k, v in res.items() if k != "table"}
    return s


def section_stability(ctx) -> Section:
    s = Section("stability", "Section III: stability of a relaxed 16-bird flock")
    try:
        from jaxflock import stability
    except ImportError as exc:
        raise Missing(f"jaxflock.stability is not available: {exc}") from exc
    from jaxflock.params import FlockParams

    out = ctx["out"]
    rep = stability.certify(16, FlockParams.paper(), "undirected", "3d", seed=0, t_relax=1000.0)
    fig = stability.plot_spectrum(rep, os.path.join(out, "fig", "spectrum.png"))
    s.figures.append(dict(path=fig, caption="eigenvalues of G (eq. 9) at the relaxed 3-D "
                                            "16-bird equilibrium (symlog real axis)",
                          command="jaxflock stability --preset paper --n 16 --out DIR "
                                  "(writes spectrum.png)"))
    d = rep.as_dict()
    rows = [["zero eigenvalues (Lemma 1: 6)", d["zero_eigenvalues"]],
            ["max Re λ over non-zero (1/s)", f"{d['max_real_nonzero']:.3g}"],
            ["slowest internal rate (1/s)", f"{d['slowest_rate']:.3g}"],
            ["slowest rate / k_g", f"{d['timescale_ratio']:.3g}"],
            ["internal modes slower than k_g", d["modes_slower_than_k_g"]],
            ["Assumption 1", d["assumption1"]], ["Assumption 2", d["assumption2"]],
            ["CG modes at -k_g", d["cg_modes"]],
            ["spacing min / max (m)", f"{d['min_spacing']:.2f} / {d['max_spacing']:.2f}"],
            ["equilibrium residual", f"{d.get('residual', float('nan')):.2g}"]]
    s.tables += _write_table(out, "stability", ["quantity", "value"], rows)
    s.body.append(_md_table(["quantity", "value"], rows))
    s.body.append(
        "Theorem 1 applies when exactly six eigenvalues are zero (rigid translation and "
        "rotation) and the rest have negative real part. With Table I the shape modes are "
        "overdamped and much slower than the CG (no time-scale separation; docs/theory.md), and "
        "planar equilibria buckle out of plane; the 3-D flock here is the certified case.")
    for m in d.get("messages") or []:
        s.body.append(f"Note: {m}")
    s.data = {k: v for k, v in d.items() if k not in ("in_plane", "out_of_plane",
                                                       "steady_motion")}
    if not (d["assumption1"] and d["assumption2"] and d["zero_eigenvalues"] == 6):
        s.status, s.error = "failed", "the relaxed 16-bird flock was not certified stable"
    return s


def section_identification(ctx) -> Section:
    s = Section("identification", "Section VII-A: identifying k_g and k_p from a step response")
    try:
        from jaxflock.identify import synthetic
        from jaxflock.identify.step_response import fit_step_response, paper_egret
        from jaxflock.identify.tracks import load_point, point_to_frame
    except ImportError as exc:
        raise Missing(f"jaxflock.identify is not available: {exc}") from exc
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
        point_to_frame(t, x).to_csv(path, index=False)
        res = fit_step_response(load_point(path), pursuer_distance=15.0, engaged_fraction=1.0)
        fits[tag] = res
        tracks[tag] = (t, x, kg, label)
        rows.append([label, f"{kg:.3f}", f"{res.k_g:.3f} ± {res.stderr['k_g']:.3f}",
                     f"{res.t_50:.2f}", f"{res.F_p_norm:.2f}", f"{res.k_p:.0f}",
                     f"{res.k_p_over_k_g:.0f}", f"{res.t_engage:.2f}"])
    rows.append(["paper (Sec. VII-A)", "", "1.5", "≈ 1 (read off Fig. 13)", "7.8", "1755", "1170",
                 ""])
    header = ["synthetic egret track", "true k_g (1/s)", "fitted k_g (1/s)", "t_50 (s)",
              "‖F_p‖ (m/s²)", "k_p (m³/s²)", "k_p / k_g", "t_engage (s)"]
    s.tables += _write_table(out, "identification", header, rows)
    note = paper_egret(fits["ln2"])
    fig = _plot_step(tracks, fits, os.path.join(out, "fig", "identification.png"))
    s.figures.append(dict(
        path=fig, caption="step response of the centroid velocity (finite differences of the "
                          "synthetic track) and the fitted first-order model",
        command=f"jaxflock fit synthetic --kind egret --noise {noise:g} --out id; jaxflock fit "
                f"step-response id/cg.csv --pursuer-distance 15 --json  (and --k-g 1.5)"))
    s.body.append(_md_table(header, rows))
    s.body.append(
        "The synthetic track is Section VII-A's egret case: v_d = [-9, 2.5, 0] m/s before the "
        "engagement at t = 2.5 s, v_d^par = [-7.5, 7.5, 0] m/s during it, a first-order step "
        f"(eq. 19), position noise {noise:g} m, sampled at 30 Hz; the pursuer 15 m away with all "
        "birds engaged. The fit (jaxflock.identify.step_response) fits the exponential to the "
        "positions and recovers the true k_g in both cases.")
    s.body.append("**The k_g slip.** " + note["note"])
    s.data = dict(cases={tag: dataclasses.asdict(r) for tag, r in fits.items()},
                  paper=dict(PAPER_EGRET), note=note["note"])
    ok = all(abs(fits[tag].k_g - kg) / kg < 0.05 for (_, kg, tag) in cases)
    if not ok:
        s.status, s.error = "failed", "the step-response fit missed the true k_g by > 5 %"
    return s


def _plot_step(tracks, fits, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from jaxflock.identify.step_response import position_model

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
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


BUILDERS: dict[str, Callable] = dict(
    table1=section_table1, bounds=section_bounds, herding=section_herding,
    ratios=section_ratios, dpmin=section_dpmin,
    theorem2=section_theorem2, stability=section_stability,
    identification=section_identification)
TITLES = dict(table1="Table I: the flocking parameters",
              bounds="Eqs. (11)-(13): least approach distances",
              herding="Figs. 16-18: herding the paper's three flocks",
              ratios="Figs. 16-18: what sets the herding-distance ratios",
              dpmin="D_p,min(n): the fitted law and Remark 1",
              theorem2="Theorem 2: eq. (20) against the simulated D_p,min",
              stability="Section III: stability of a relaxed 16-bird flock",
              identification="Section VII-A: identifying k_g and k_p from a step response")


# ----------------------------------------------------------------------------------------------
# the page
# ----------------------------------------------------------------------------------------------
def _render(sections: list[Section], out: str, meta: dict) -> str:
    lines = ["# jaxflock reproduces Paranjape et al. 2018, \"Robotic Herding of a Flock of Birds "
             "Using an UAV\"", ""]
    lines.append(f"Generated by `{meta['command']}` on {meta['date']} "
                 f"({meta['mode']} mode, jax {meta['jax']}, {meta['device']}, "
                 f"{'float64' if meta['x64'] else 'float32'}), {meta['seconds']:.0f} s in all.")
    lines.append("")
    lines.append("| section | status | time (s) |")
    lines.append("|---|---|---|")
    for s in sections:
        mark = {"ok": "ok", "missing": "**missing**", "failed": "**FAILED**"}[s.status]
        lines.append(f"| [{s.title}](#{s.key}) | {mark} | {s.seconds:.0f} |")
    lines.append("")
    for i, s in enumerate(sections, 1):
        lines.append(f"<a id=\"{s.key}\"></a>")
        lines.append(f"## {i}. {s.title}")
        lines.append("")
        if s.status != "ok":
            lines.append(f"> **{s.status.upper()}**: {s.error}")
            lines.append("")
        for b in s.body:
            lines.append(b)
            lines.append("")
        for f in s.figures:
            rel = os.path.relpath(f["path"], out)
            lines.append(f"![{f['caption']}]({rel})")
            lines.append("")
            lines.append(f"*{f['caption']}.* Made by: `{f['command']}`")
            lines.append("")
        if s.tables:
            lines.append("Tables: " + ", ".join(f"[{os.path.relpath(t, out)}]"
                                                 f"({os.path.relpath(t, out)})" for t in s.tables))
            lines.append("")
    lines.append("---")
    lines.append("jaxflock is a research simulator. The m-waypoint method is also the subject of a "
                 "US patent held by its authors' institution (US 11,801,937 B2).")
    return "\n".join(lines) + "\n"


def build_report(out: str, quick: bool = False, dpmin_results: str | None = None,
                 theorem2_results: str | None = None, only: list[str] | None = None,
                 bootstrap: int | None = None, progress: bool = True,
                 command: str = "jaxflock report") -> dict[str, Any]:
    """Build the page into ``out``; returns {index, figures, tables, sections, ...}.

    Args:
      out: output folder (index.md, report.json, fig/, tables/, sweeps/, identification/).
      quick: tiny sweeps (see the module docstring).
      dpmin_results, theorem2_results: existing dpmin-sweep results to analyse instead of
        running the sweeps.
      only: section keys to build (default all, ``SECTIONS``); the others are listed as
        'missing (not requested)'.
      bootstrap: resamples of the intervals (default 400 quick, 2000 full).
      progress: sweep progress bars on stderr.
    """
    import jax

    only = list(SECTIONS) if not only else list(only)
    bad = [k for k in only if k not in SECTIONS]
    if bad:
        from jaxflock.params import ParameterError

        raise ParameterError(f"unknown section(s) {', '.join(bad)}; choose from "
                             f"{', '.join(SECTIONS)}")
    os.makedirs(os.path.join(out, "fig"), exist_ok=True)
    os.makedirs(os.path.join(out, "tables"), exist_ok=True)
    ctx = dict(out=out, quick=quick, dpmin_results=dpmin_results,
               theorem2_results=theorem2_results, cache={}, progress=progress,
               bootstrap=int(bootstrap if bootstrap is not None else (400 if quick else 2000)))
    t_all = time.monotonic()
    sections = []
    for key in SECTIONS:
        if key not in only:
            sections.append(Section(key, TITLES[key], status="missing",
                                    error="not requested (--only)"))
            continue
        _log(f"section {key} ...")
        t0 = time.monotonic()
        try:
            sec = BUILDERS[key](ctx)
        except Missing as exc:
            sec = Section(key, TITLES[key], status="missing", error=str(exc))
        except Exception as exc:  # a failed piece is reported on the page, never silently
            tb = traceback.format_exc(limit=3)
            _log(f"section {key} failed: {type(exc).__name__}: {exc}")
            sec = Section(key, TITLES[key], status="failed",
                          error=f"{type(exc).__name__}: {exc}")
            sec.body.append("```\n" + tb.strip() + "\n```")
        sec.seconds = time.monotonic() - t0
        _log(f"section {key}: {sec.status} in {sec.seconds:.0f} s")
        sections.append(sec)
    dev = jax.local_devices()[0]
    meta = dict(command=command, date=time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                mode="quick" if quick else "full", jax=jax.__version__,
                device=f"{dev.platform} ({os.cpu_count()} CPUs)" if dev.platform == "cpu"
                else f"{dev.platform} {getattr(dev, 'device_kind', '')}",
                x64=bool(jax.config.read("jax_enable_x64")), seconds=time.monotonic() - t_all)
    index = os.path.join(out, "index.md")
    tmp = index + ".tmp"
    with open(tmp, "w") as fh:
        fh.write(_render(sections, out, meta))
    os.replace(tmp, index)
    figures = [f["path"] for s in sections for f in s.figures]
    tables = [t for s in sections for t in s.tables]
    result = dict(index=os.path.abspath(index),
                  figures=[os.path.abspath(p) for p in figures],
                  tables=[os.path.abspath(p) for p in tables],
                  sections={s.key: s.status for s in sections},
                  errors={s.key: s.error for s in sections if s.status != "ok"},
                  seconds=meta["seconds"], mode=meta["mode"])
    from jaxflock.cli import _jsonable

    body = dict(result, meta=meta, data={s.key: s.data for s in sections},
                commands={s.key: [f["command"] for f in s.figures] for s in sections})
    rj = os.path.join(out, "report.json")
    with open(rj + ".tmp", "w") as fh:
        json.dump(_jsonable(body), fh, indent=1, default=str)
    os.replace(rj + ".tmp", rj)
    result["json"] = os.path.abspath(rj)
    return result
