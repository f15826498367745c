"""The headline's own condition: escape+stress birds and 0.5 m of tracker noise, every generator
(hex, sparse, line), n = 5/16/32, both bounds, 2 flocks per cell with the protocol's draws
(heldout-v1's factors restricted to those two levels; its own seeds), each policy at its best
noise margin (docs/results.md result 18's margin table: 1 sigma for m-waypoint and the tuned
m-waypoint, 2 sigma for param-fig17), and brackets twice the protocol's (1280 m at the 5 m bound,
3680 m at 8 m: heldout-v1 left most escape+stress searches at n >= 16 above 640 m).

    python studies/evaluation/target/run.py OUT_DIR
"""
import dataclasses
import json
import os
import sys

from jaxflock.optimise import protocol as P

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__)))))
out = sys.argv[1]
#: policy -> its best margin_per_sigma (result 18's margin table)
POLICIES = {"mwaypoint": 1.0, os.path.join(ROOT, "policies", "mwaypoint-tuned"): 1.0,
            os.path.join(ROOT, "policies", "param-fig17"): 2.0}
base = P.get("heldout-v1")
recs = {}
for pol, m in POLICIES.items():
    pr = dataclasses.replace(base, name=f"target-m{m:g}", responses=("escape+stress",),
                             sigmas=(0.5,), flocks=2, margin_per_sigma=m,
                             search=((5.0, (20.0, 1280.0, 6, 10.0)),
                                     (8.0, (40.0, 3680.0, 6, 25.0))))
    label = os.path.basename(pol)
    recs[label] = P.evaluate(pol, pr, out=out, progress=True)
rows = []
for k, r in recs.items():
    tot = P.policy_totals(r)
    row = dict(policy=k, margin_per_sigma=POLICIES[k if k == "mwaypoint" else
                                                    os.path.join(ROOT, "policies", k)],
               totals=tot, vs={b: P.summary_against(r, recs[b])
                               for b in ("mwaypoint", "mwaypoint-tuned") if b != k})
    rows.append(row)
    print(json.dumps(dict(policy=k, dpmin_median_m=tot["dpmin_median_m"],
                          above_hi=tot["above_hi"], flocks=tot["flocks"],
                          success=f"{tot['success_at_1p1']}/{tot['runs_at_1p1']}",
                          vs={b: (s["ratio_iqm"], s["ratio_iqm_ci"], s["flocks"])
                              for b, s in row["vs"].items()})), flush=True)
from jaxflock.fsio import write_json

write_json(os.path.join(out, "target.json"), dict(rows=rows, records=recs))
