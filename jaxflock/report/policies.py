"""The pursuer-policy section: D_p,min per policy and pursuer count k, from the
recorded study (``policy_study.csv``, package data of ``jaxflock.report``: the stacked rows of
the ``sweeps/policies/`` runs, ``jaxflock analyse policies``). The study takes about an hour on 2
cores, so the report reads its recorded rows (quick and full mode alike) rather than rerunning
it; the commands that made them are on the page. The recorded behaviour runs
(``jaxflock analyse behaviour --out``: behaviour.json, .md, .png) are package data too."""
from __future__ import annotations

import json
import os
import shutil
from importlib import resources

from jaxflock.analysis import behaviour, policies
from jaxflock.analysis.common import fmt_ci, read_table
from jaxflock.report.page import TITLES, Missing, Section, md_table, write_table

__all__ = ["section_policies", "RECORD"]

#: the recorded study rows: package data of ``jaxflock.report`` (the name the page shows)
RECORD = "policy_study.csv"
#: recorded ``jaxflock analyse behaviour --out`` folders (behaviour.json, .md, .png), package data
BEHAVIOUR = "behaviour"


def data_path(*parts: str):
    """A file or folder of the report's package data (``jaxflock/report/data/``)."""
    return resources.files("jaxflock.report").joinpath("data", *parts)


def section_policies(ctx) -> Section:
    s = Section("policies", TITLES["policies"])
    out = ctx["out"]
    path = ctx.get("policies_results")
    if path is None:
        rec = data_path(RECORD)
        if not rec.is_file():
            raise Missing(f"the recorded study {RECORD} is missing from the installed package")
        with resources.as_file(rec) as f:
            df = read_table(str(f))
        path = f"jaxflock/report/data/{RECORD}"
    else:
        df = read_table(path)
    B = ctx["bootstrap"]
    res = policies.analyse(table=df, B=B, seed=0)
    fig = policies.plot(res["summary"], os.path.join(out, "fig", "policies.png"),
                        "D_p,min per pursuer policy and count")
    rel = path
    s.figures.append(dict(path=fig, caption="D_p,min (median over seeds, 95 % bootstrap "
                                            "interval) against the number of pursuers k at "
                                            "n = 16 (left) and against n (right)",
                          command=f"jaxflock analyse policies {rel} --bootstrap {B} --out DIR"))
    s.body.append(
        f"Recorded study: {rel} ({res['rows']} searches; the sweeps of sweeps/policies/, "
        "commands in docs/results.md, results 12-13). Each row is one D_p,min search: 8 start "
        "distances per round in [lo, hi], refined twice, so D_p,min lies in (dpmin_lo_m, "
        "dpmin_m], the widest such bracket is in the table. 'strict': the success also needs the "
        "pursuer never inside the PZ (the criterion the trained policies are scored by; "
        "m-waypoint, hold and drive are scored by the paper's success, and the pursuer-in-PZ column counts "
        "the runs at D_p,min where theirs entered it).")
    s.body.append(policies.summary_markdown(res["summary"]))
    if res["pursuer_value"]:
        s.body.append("What the extra drones are worth (D(k) / D(1) per seed, paired):")
        s.body.append(policies.value_markdown(res["pursuer_value"]))
    if res["versus_mwaypoint"]:
        rows = [[policies._label(v["policy"], v["strict"]), f"{v['R_min']:g}", v["n"],
                 f"{v['dpmin_median_m']:.0f}", f"{v['reference_median_m']:.0f}",
                 fmt_ci(v["ratio"], v["ratio_ci"], 3), f"{v['worse_on']}/{v['seeds']}"]
                for v in res["versus_mwaypoint"]]
        header = ["policy (k = 1)", "R_min (m)", "n", "D_p,min median (m)",
                  "m-waypoint median (m)", "ratio [95 % CI]", "worse than m-waypoint on"]
        s.tables += write_table(out, "policies_versus_mwaypoint", header, rows)
        s.body.append(md_table(header, rows))
    if res["theorem2_by_k"]:
        rows = [[t["policy"], t["n_pursuers"], f"{t['R_min']:g}", t["rows"],
                 fmt_ci(t["ratio_median"], t["ratio_ci"], 2), f"{t['lag_median']:.2f}",
                 fmt_ci(t["lag_corrected_median"], t["lag_corrected_ci"], 2),
                 f"{t['tau_f_over_tau_e']:.2f}"] for t in res["theorem2_by_k"]]
        header = ["policy", "k", "R_min (m)", "rows", "eq. (20) / simulated [95 % CI]",
                  "lag factor L", "eq. (20) / L / simulated", "tau_f / tau_e"]
        s.tables += write_table(out, "policies_theorem2", header, rows)
        s.body.append("Theorem 2 with the pushes summed over the pursuers (the measured θ is the "
                      "CG heading while any pursuer engages):")
        s.body.append(md_table(header, rows))
    s.data = {k: v for k, v in res.items() if k != "figure"}
    s.data["results"] = path
    s.data["behaviour"] = _behaviour(s, out)
    s.data["evaluation"] = _evaluation(s, out)
    s.data["evaluation_target"] = _evaluation_target(s, out)
    return s


#: the recorded ``jaxflock policy compare ... --protocol heldout-v1-half --json`` (package data)
EVALUATION = "evaluation.json"


def _cli_names(pols, baselines) -> str:
    """The command line's policies and --baseline options for the recorded labels (a label
    other than a registered name is a shipped folder, policies/LABEL)."""
    def arg(p):
        return p if p in ("mwaypoint", "hold", "drive") else f"policies/{p}"

    return " ".join([arg(p) for p in pols if p not in baselines]
                    + [f"--baseline {arg(b)}" for b in baselines])


def _evaluation(s: Section, out: str) -> dict:
    """The recorded held-out protocol comparison: each policy's pooled D_p,min ratio against
    each baseline, its success at 1.1x its own D_p,min (docs/evaluation.md)."""
    f = data_path(EVALUATION)
    if not f.is_file():
        return {}
    res = json.loads(f.read_text())
    rows = []
    for pol, sm in res["summary"].items():
        for base, a in sm["against"].items():
            rows.append([pol, base, fmt_ci(a["ratio_iqm"], a["ratio_iqm_ci"], 3),
                         f"{a['flocks']}", f"{sm['success_at_1p1']}/{sm['runs_at_1p1']}",
                         f"{sm['fragmented_successes']}"])
    header = ["policy", "baseline", "D_p,min ratio, IQM [95 % CI]", "flocks paired",
              "success at 1.1x own D_p,min", "fragmented successes"]
    s.tables += write_table(out, "policies_protocol", header, rows)
    s.body.append(
        f"On held-out flocks (protocol {res['protocol']} v{res['version']}: {res['doc']}; made "
        f"by `jaxflock policy compare {_cli_names(res['policies'], res['baselines'])} --protocol "
        f"{res['protocol']}`, docs/evaluation.md): per-flock ratios paired by flock, "
        "pooled as an interquartile mean with stratified bootstrap intervals.")
    s.body.append(md_table(header, rows))
    return res


#: the recorded study of the hardest cells (studies/evaluation/target/run.py; package data)
EVALUATION_TARGET = "evaluation_target.json"


def _evaluation_target(s: Section, out: str) -> dict:
    """The recorded comparison on the cells with escape+stress birds and tracker noise together,
    each policy at its best margin: its searches above the bracket and its median ratio against
    printed m-waypoint, paired by flock."""
    f = data_path(EVALUATION_TARGET)
    if not f.is_file():
        return {}
    res = json.loads(f.read_text())

    def iqm(a):
        # +inf (written as 1e308 by encode.jsonable): over a quarter of the pairs only it failed
        if a["ratio_iqm"] >= 1e308:
            return "above 1 (only it failed on " + f"{a['policy_above_hi']} flocks)"
        return fmt_ci(a["ratio_iqm"], a["ratio_iqm_ci"], 3)

    rows = []
    for r in res["rows"]:
        a = r["vs"].get("mwaypoint")
        rows.append([r["policy"], f"{r['margin_per_sigma']:g}", f"{r['above_hi']}/{r['flocks']}",
                     "1" if a is None else f"{a['ratio_median']:.2f}",
                     "" if a is None else iqm(a),
                     "" if a is None else f"{100 * a['share_shorter']:.0f} %",
                     f"{r['success_at_1p1']}/{r['runs_at_1p1']}"])
    header = ["policy", "margin (sigma)", "searches above the bracket",
              "median ratio vs m-waypoint", "IQM [95 % CI]", "shorter on",
              "success at 1.1x own D_p,min"]
    s.tables += write_table(out, "policies_target", header, rows)
    s.body.append(f"Where the pooled figure does not hold: {res['what']} (made by "
                  f"`{res['command']}`; docs/results.md result 18).")
    s.body.append(md_table(header, rows))
    return res


def _behaviour(s: Section, out: str) -> dict:
    """The recorded behaviour runs (``BEHAVIOUR/*/``): their table, and their figure copied."""
    got = {}
    root = data_path(BEHAVIOUR)
    folders = sorted((d for d in root.iterdir() if d.joinpath("behaviour.json").is_file()),
                     key=lambda d: d.name) if root.is_dir() else []
    for d in folders:
        name = d.name
        body = json.loads(d.joinpath("behaviour.json").read_text())
        got[name] = body
        seeds = f"{body['seed0']}..{body['seed0'] + body['seeds'] - 1}"
        pols = " ".join(body["policies"])
        cmd = (f"jaxflock analyse behaviour {pols} --preset {body['preset']} --start "
               f"{body['start_distance_m']:g} --seeds {body['seeds']} --seed0 {body['seed0']}"
               f" --out DIR")
        s.body.append(f"What the policies do ({body['preset']}, start {body['start_distance_m']:g}"
                      f" m, seeds {seeds}; recorded run {name}; `{cmd}`):")
        s.body.append(behaviour.markdown(body["policies"]))
        png = d.joinpath("behaviour.png")
        if png.is_file():
            dst = os.path.join(out, "fig", f"behaviour_{name}.png")
            os.makedirs(os.path.dirname(dst), exist_ok=True)
            with resources.as_file(png) as src:
                shutil.copyfile(src, dst)
            s.figures.append(dict(path=dst, command=cmd, caption=(
                "Where each policy pushes from (top: the pursuer relative to the CG in the "
                "flight frame, coloured by the flock-mean lateral push of eq. 5) and its push "
                f"against time (bottom), seed {body['seed0']}")))
    return got
