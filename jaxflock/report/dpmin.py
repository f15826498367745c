"""The D_p,min sections: the report's sweeps, the D_p,min(n) law with Remark 1
(``jaxflock.analysis.law``, ``.remark1``) and Theorem 2 (``jaxflock.analysis.theorem2``)."""
from __future__ import annotations

import os
from importlib import resources

from jaxflock import paper
from jaxflock.analysis import law, remark1, theorem2
from jaxflock.analysis.common import fmt, fmt_ci
from jaxflock.report.page import (TITLES, Missing, Section, log, md_table, shown, then,
                                  write_table, write_toml)
from jaxflock.sweep.engine import run_sweep
from jaxflock.sweep.spec import load_spec, tomllib

__all__ = ["quick_dpmin_spec", "section_dpmin", "section_theorem2"]


def _spec_data(name: str):
    """The full report's sweep spec ``name``: package data of ``jaxflock.report`` (a copy of the
    repository's ``sweeps/NAME``, kept equal to it by tests/test_report_data.py)."""
    return resources.files("jaxflock.report").joinpath("data", "sweeps", name)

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
    spec = _spec_data(name)
    if not spec.is_file():
        raise Missing(f"sweeps/{name} is missing from the installed package")
    return tomllib.loads(spec.read_text()), f"sweeps/{name}"


def _run_spec(data: dict, out: str, name: str, progress: bool,
              source: str | None = None) -> tuple[str, str]:
    """Write DIR/sweeps/NAME.toml, run (or resume) it into DIR/sweeps/NAME; returns
    (results path, the command line; ``source``, the repository's spec file it copies, is the
    one named in the command)."""
    sdir = os.path.join(out, "sweeps")
    os.makedirs(sdir, exist_ok=True)
    spec_path = write_toml(data, os.path.join(sdir, f"{name}.toml"))
    spec = load_spec(spec_path)
    res_dir = os.path.join(sdir, name)
    log(f"sweep {name}: {spec_path} -> {res_dir}")
    res = run_sweep(spec, res_dir, progress=progress)
    rel_spec = source or os.path.relpath(spec_path, out)
    rel_dir = os.path.relpath(res_dir, out)
    return res["results"], f"jaxflock sweep {rel_spec} --out {rel_dir}"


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
    s = Section("dpmin", TITLES["dpmin"])
    path, cmd = _dpmin_results(ctx)
    out = ctx["out"]
    B = ctx["bootstrap"]
    res = law.law_from_table(path, "both", B=B, seed=0)
    n, d, notes = law.load_rows(path)
    fig = law.plot_law(n, d, res["fits"], os.path.join(out, "fig", "dpmin_law.png"),
                       title="D_p,min against flock size: fitted laws and the paper's")
    rel = shown(path, out)
    s.figures.append(dict(path=fig, caption="D_p,min(n): per-seed searches, medians, the fitted "
                                            "hinge and max(c0, k n) laws, the paper's max(150 m, 17 n)",
                          command=then(cmd, f"jaxflock analyse law {rel} --model both "
                                             f"--bootstrap {B} --plot fig/dpmin_law.png")))
    rows = []
    for name, f in res["fits"].items():
        ci = f.get("ci") or {}
        rows.append([name, fmt_ci(f["c0_m"], ci.get("c0_m"), 1),
                     fmt_ci(f["slope_m_per_bird"], ci.get("slope_m_per_bird"), 2),
                     fmt_ci(f["n_star"], ci.get("n_star"), 1), fmt(f["rmse_m"], 1),
                     "yes" if f["n_star_at_edge"] else "no"])
    rows.append(["paper (Sec. VIII)", f"{paper.DPMIN_SMALL_M:g}", f"{paper.DPMIN_SLOPE_M_PER_BIRD:g}",
                 f"{paper.DPMIN_N_STAR:.1f}", "", ""])
    header = ["law", "c0 (m) [95 % CI]", "slope (m/bird) [95 % CI]", "n* [95 % CI]", "rmse (m)",
              "n* on the edge"]
    s.tables += write_table(out, "dpmin_law", header, rows)
    med = [[int(a), c, f"{b:.0f}", f"{float(paper.dpmin_law(a)):.0f}"]
           for a, b, c in zip(res["sizes"], res["median_dpmin_m"], res["rows_per_size"])]
    s.tables += write_table(out, "dpmin_by_n", ["n", "seeds", "median D_p,min (m)",
                                                 "paper max(150, 17 n) (m)"], med)
    s.body.append(f"Results: `{rel}` ({res['rows']} searches, sizes "
                  f"{', '.join(str(int(v)) for v in res['sizes'])}).")
    s.body.append(md_table(header, rows))
    s.body.append(md_table(["n", "seeds", "median D_p,min (m)", "paper max(150, 17 n) (m)"],
                            med))
    for note in notes + res.get("notes", []):
        s.body.append(f"Note: {note}.")
    # Remark 1
    rem = remark1.remark1_table(path, "auto", B=B, seed=0)
    rfig = remark1.plot_remark1(rem, os.path.join(out, "fig", "remark1.png"),
                           title="Remark 1: independent of n (small), proportional to n (large)")
    s.figures.append(dict(path=rfig, caption="Remark 1 on log-log axes and D_p,min / n",
                          command=f"jaxflock analyse remark1 {rel} --bootstrap {B} "
                                  f"--plot fig/remark1.png"))
    s.body.append("**Remark 1** (stratified bootstrap, 95 %):\n\n" +
                  "\n".join(f"- {line}" for line in rem["findings"]))
    rrows = []
    for key in ("small", "large"):
        R = rem.get(key)
        if R:
            rrows.append([key, ", ".join(f"{v:g}" for v in R["sizes"]),
                          fmt_ci(R["elasticity"], R["elasticity_ci"], 2),
                          fmt_ci(R["slope_m_per_bird"], R["slope_m_per_bird_ci"], 1),
                          fmt_ci(R["intercept_m"], R["intercept_m_ci"], 0),
                          fmt_ci(R["end_ratio"], R["end_ratio_ci"], 2)])
    rh = ["range", "sizes", "elasticity d log D / d log n", "slope (m/bird)", "intercept (m)",
          "D(n_max) / D(n_min)"]
    s.tables += write_table(out, "remark1", rh, rrows)
    s.body.append(md_table(rh, rrows))
    mech = rem.get("mechanism")
    if mech and mech.get("per_size"):
        mh = ["n", "median tan θ (∝ ‖F_p‖)", "n tan θ (∝ engaged Σ|H|)", "relaxed radius R_F (m)"]
        mrows = [[f"{m['n']:g}", f"{m['tan_theta']:.3f}", f"{m['n_tan_theta']:.2f}",
                  fmt(m["radius_m"], 2)] for m in mech["per_size"]]
        s.tables += write_table(out, "remark1_mechanism", mh, mrows)
        s.body.append("Remark 1's mechanism, measured (θ: mean heading during ENGAGE in the run "
                      "at D_p,min; tan θ = ‖F_p‖ / (k_g ‖v_d‖) below eq. 19):\n\n"
                      + md_table(mh, mrows))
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


def _kg_rows(out: str):
    """(header, rows) of the recorded k_g study (package data), or None when it is absent."""
    import pandas as pd

    rec = resources.files("jaxflock.report").joinpath("data", "theorem2_kg.parquet")
    if not rec.is_file():
        return None
    with resources.as_file(rec) as f:
        rows = theorem2.kg_table(pd.read_parquet(f))
    header = ["FLY", "k_g (1/s)", "searches", "sim D_p,min (m)", "eq.20 / sim", "lag L",
              "eq.20 / L / sim", "1 + τ_f/τ_e", "eq.18 / sim", "fly_push_fraction"]
    return header, [[r["fly_path"], f"{r['k_g']:g}", r["searches"], f"{r['dpmin_m']:.0f}",
                     f"{r['eq20_sim']:.2f}", f"{r['L']:.2f}", f"{r['eq20_L_sim']:.2f}",
                     f"{r['one_plus']:.2f}", f"{r['eq18_sim']:.2f}",
                     f"{r['fly_push_fraction']:.2f}"] for r in rows]


def section_theorem2(ctx) -> Section:
    s = Section("theorem2", TITLES["theorem2"])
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
    res = theorem2.check_table(path, B=B, seed=0)
    fig = theorem2.plot_check(res, os.path.join(out, "fig", "theorem2.png"),
                        title="Theorem 2 (eq. 20) against the simulated D_p,min")
    files = theorem2.write_outputs(res, os.path.join(out, "tables", "theorem2"), figure=False)
    s.tables += [files["json"], files["groups_csv"], files["groups_md"], files["rows_csv"]]
    rel = shown(path, out)
    s.figures.append(dict(path=fig, caption="(a) eq. (20) vs simulated D_p,min, with the "
                                            "lag-corrected prediction; (b) the ratio against "
                                            "the first-order CG-lag factor L (the lag model "
                                            "holds only where the pursuer does not push while "
                                            "it flies: fly_push_fraction, docs/theorem2.md)",
                          command=then(cmd, f"jaxflock analyse theorem2 {rel} "
                                             f"--bootstrap {B} --out tables/theorem2")))
    s.body.append(f"Data: {source}; {res['rows']} of {res['rows_total']} rows usable.")
    s.body.append("\n".join(f"- {line}" for line in res["findings"]))
    o, c, L = res["overall"], res["lag_corrected"], res["lag"]
    rows = [["eq. (20) / simulated", fmt_ci(o["median"], o["median_ci"], 2),
             f"{o['q25']:.2f}-{o['q75']:.2f}", f"{o['min']:.2f}-{o['max']:.2f}",
             f"{100 * o['frac_conservative']:.0f} %"],
            ["lag factor L (model)", fmt_ci(L["median"], L["median_ci"], 2),
             f"{L['q25']:.2f}-{L['q75']:.2f}", f"{L['min']:.2f}-{L['max']:.2f}", ""],
            ["eq. (20) / L / simulated", fmt_ci(c["median"], c["median_ci"], 2),
             f"{c['q25']:.2f}-{c['q75']:.2f}", f"{c['min']:.2f}-{c['max']:.2f}",
             f"{100 * c['frac_conservative']:.0f} %"]]
    header = ["quantity", "median [95 % CI]", "IQR", "range", "share >= 1"]
    s.tables += write_table(out, "theorem2_summary", header, rows)
    s.body.append(md_table(header, rows))
    if res["groups"]:
        s.body.append(theorem2.groups_markdown(res))
    s.body.append(
        "What the ratio measures depends on what the pursuer does between waypoints. Eq. (19) "
        "assumes no stimulus while it flies; the default FLY (`fly_path = inside`) keeps pushing "
        "(`fly_push_fraction` above), so the simulated D_p,min is close to R_div cot θ (eq. 20 "
        "with τ_f = 0) and eq. (20)'s 1 + τ_f/τ_e over-counts a stimulus-free flight. At "
        "Table I's k_g = 0.2 /s that factor equals the CG's first-order lag factor L, so the "
        "two cannot be told apart here; varying k_g does (recorded below).")
    kg = _kg_rows(out)
    if kg:
        header, rows = kg
        s.tables += write_table(out, "theorem2_kg", header, rows)
        s.body.append(
            "**Theorem 2 on the k_g axis** (recorded: `jaxflock sweep "
            "sweeps/theorem2_pulsed_kg.toml` and `..._kg_hi.toml`, paper-fig17, 5 m bound, "
            "seeds 0-2, float64; medians over seeds). With the pulsed pursuer (`outside`: no "
            "bird under eq. 5 while it flies) the lag model explains eq. (20)'s over-prediction "
            "at every k_g (eq.20 / L / sim near 1); with the default (`inside`) eq.20 / sim "
            "follows 1 + τ_f/τ_e, not L. Eq. (18) with ρ_F is far too short under both.")
        s.body.append(md_table(header, rows))
    s.data = {k: v for k, v in res.items() if k != "table"}
    return s


