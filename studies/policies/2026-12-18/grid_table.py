"""The D_p,min(n) medians of every (policy, k, R_min) in policy_study.csv as one markdown table."""
import math
import pandas as pd
from jaxflock.analysis import policies
df = pd.read_csv("docs/records/policies/policy_study.csv")
summ = policies.summarise(df, B=0)
ns = sorted({s["n"] for s in summ})
rows = {}
for s in summ:
    key = (s["R_min"], s["policy"] + (" (strict)" if s["strict"] else ""), s["n_pursuers"])
    m = s["median_m"]
    tot = s["ok"] + s.get("above_hi", 0) + s.get("below_lo", 0)
    bad = m is None or (isinstance(m, float) and (math.isnan(m) or math.isinf(m)))
    cell = "> hi" if bad else f"{m:.0f}"
    if s.get("above_hi"):
        cell += f" ({s['above_hi']}/{tot} > hi)"
    rows.setdefault(key, {})[s["n"]] = cell
print("| R_min (m) | policy | k | " + " | ".join(f"n = {n}" for n in ns) + " |")
print("|---|---|---|" + "---|" * len(ns))
for key in sorted(rows):
    print(f"| {key[0]:g} | {key[1]} | {key[2]} | " + " | ".join(rows[key].get(n, "") for n in ns) + " |")
