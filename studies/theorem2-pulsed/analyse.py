"""Tables of the pulsed-pursuer study from the sweeps' results (README.md has the commands).

    python studies/theorem2-pulsed/analyse.py PRESETS.parquet KG.parquet,KG_HI.parquet BOUND8.parquet
    python studies/theorem2-pulsed/analyse.py remark2:studies/theorem2-pulsed/raw/remark2

An argument A,B concatenates the files, keeping of each (fly_path, k_g, seed) the row with
status ok (a wider bracket's rerun of a row above the narrower bracket's hi). Any argument may be
a missing file (that table is skipped). Per group: the median over seeds and
the range [min, max] (2-8 seeds: no bootstrap interval is claimed).
"""
import sys

import numpy as np
import pandas as pd

from jaxflock.analysis.theorem2 import lag_factor


def rng(v, fmt="{:.3g}"):
    v = np.asarray(v, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return "n/a"
    if len(v) == 1:
        return fmt.format(v[0])
    return (fmt + " [" + fmt + ", " + fmt + "]").format(np.median(v), v.min(), v.max())


def presets_table(df):
    cols = ["preset", "fly_path", "seeds", "success", "herding_distance_m", "fly_push_fraction",
            "theta_rad", "tau_e_s", "tau_f_s", "nodes_per_refresh_mean", "min_bird_spacing_m",
            "max_link_m", "min_pursuer_distance_m"]
    out = ["| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]
    for (p, f), g in df.groupby(["preset", "fly_path"], sort=True):
        row = [p, f, str(len(g)), f"{int(g['success'].sum())}/{len(g)}"]
        for c in cols[4:]:
            row.append(rng(g[c]))
        out.append("| " + " | ".join(row) + " |")
    return "\n".join(out)


def dpmin_table(df, label):
    df = df.copy()
    df["k_g"] = df["k_g"].astype(float) if "k_g" in df else 0.2
    df["eq20_sim"] = df["dpmin_theorem2_m"] / df["dpmin_m"]
    df["eq18_sim"] = df["dpmin_eq18_m"] / df["dpmin_m"]
    df["L"] = lag_factor(df["k_g"], df["tau_e_s"], df["tau_f_s"])
    df["eq20_L_sim"] = df["eq20_sim"] / df["L"]
    df["one_plus"] = 1.0 + df["tau_f_s"] / df["tau_e_s"]
    df["cot_sim"] = df["dpmin_theorem2_m"] / df["one_plus"] / df["dpmin_m"]
    cols = ["fly_path", "k_g", "seeds", "dpmin_m", "dpmin_theorem2_m", "dpmin_eq18_m",
            "eq20_sim", "eq18_sim", "L", "eq20_L_sim", "one_plus", "cot_sim", "theta_rad",
            "tau_e_s", "tau_f_s", "fly_push_fraction", "nodes_per_refresh_mean"]
    out = [f"{label}", "", "| " + " | ".join(cols) + " |", "|---" * len(cols) + "|"]
    for (f, k), g in df.groupby(["fly_path", "k_g"], sort=True):
        ok = g[g["dpmin_status"] == "ok"]
        row = [f, f"{k:g}", f"{len(ok)}/{len(g)}"]
        for c in cols[3:]:
            row.append(rng(ok[c]))
        out.append("| " + " | ".join(row) + " |")
    out.append("")
    out.append("per seed:")
    out.append("")
    pcols = ["fly_path", "k_g", "seed", "dpmin_status", "dpmin_m", "dpmin_theorem2_m",
             "dpmin_eq18_m", "eq20_sim", "eq18_sim", "L", "one_plus", "theta_rad", "tau_e_s",
             "tau_f_s", "fly_push_fraction"]
    out.append("| " + " | ".join(pcols) + " |")
    out.append("|---" * len(pcols) + "|")
    for _, r in df.sort_values(["fly_path", "k_g", "seed"]).iterrows():
        out.append("| " + " | ".join(
            (f"{r[c]:.4g}" if isinstance(r[c], (float, np.floating)) else str(r[c]))
            for c in pcols) + " |")
    return "\n".join(out)


def remark2_table(folder):
    """D_p,min and nodes per refresh against m: FOLDER/m{1..8}.parquet (or FOLDER/mK/results.parquet)."""
    import glob
    import os
    import re

    rows = []
    for f in sorted(glob.glob(os.path.join(folder, "m*.parquet"))
                    + glob.glob(os.path.join(folder, "m*", "results.parquet"))):
        m = int(re.search(r"m(\d+)", os.path.relpath(f, folder)).group(1))
        rows.append(pd.read_parquet(f).assign(m=m))
    if not rows:
        return f"({folder}: no m*.parquet)"
    df = pd.concat(rows, ignore_index=True)
    out = [f"### Remark 2: {folder}", "",
           "| preset | FLY | m | searches ok | D_p,min (m) | nodes per refresh | eq.20 / sim |",
           "|---|---|---|---|---|---|---|"]
    for (p, f, m), g in df.groupby(["preset", "fly_path", "m"], sort=True):
        ok = g[g["dpmin_status"] == "ok"]
        out.append(f"| {p} | {f} | {m} | {len(ok)}/{len(g)} | {rng(ok['dpmin_m'])} | "
                   f"{rng(ok['nodes_per_refresh_mean'])} | "
                   f"{rng(ok['dpmin_theorem2_m'] / ok['dpmin_m'])} |")
    return "\n".join(out)


def main(argv):
    paths = argv[1:]
    for i, p in enumerate(paths):
        if p.startswith("remark2:"):
            print(remark2_table(p[len("remark2:"):]))
            print()
            continue
        try:
            df = pd.concat([pd.read_parquet(q) for q in p.split(",")], ignore_index=True)
        except (FileNotFoundError, OSError):
            print(f"({p}: not there)\n")
            continue
        if "dpmin_m" in df and "," in p:
            keys = [c for c in ("fly_path", "k_g", "seed") if c in df]
            df["_ok"] = df["dpmin_status"] == "ok"
            df = df.sort_values("_ok").groupby(keys, as_index=False).last()
        if "dpmin_m" in df:
            print(dpmin_table(df, f"### {p}"))
        else:
            print(f"### {p}\n")
            print(presets_table(df))
        print()


if __name__ == "__main__":
    main(sys.argv)
