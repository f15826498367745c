"""Does the trained policy win by standing closer? param-fig17 with only its standoff b' moved
(theta[1]: b' = 12 tanh(b) - 3 m; trained b' = -1.44 m, i.e. a station inside the approach bound
that the safety filter holds at R_min), against m-waypoint as printed, on protocol flocks it never
saw: hex, sparse and line generators, n = 5 and 16, eq. 5 and escape+stress, the 5 m bound, no
tracker noise (noise would add the margin question), 3 flocks per cell with the protocol's draws
(random heading, lateral offset). D_p,min per flock, paired ratios against m-waypoint (IQM, 95 %
stratified bootstrap), success from 1.1x each flock's own D_p,min, and the measured standoff.

    python studies/evaluation/standoff/run.py OUT_DIR
"""
import dataclasses
import json
import math
import os
import shutil
import sys

from jaxflock.optimise import protocol as P

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(
    __file__)))))
out = sys.argv[1]
pr = dataclasses.replace(P.get("heldout-v1"), name="standoff-5m", sizes=(5, 16),
                         sigmas=(0.0,), bounds=(5.0,), flocks=3)
src = os.path.join(ROOT, "policies", "param-fig17")
theta = json.load(open(os.path.join(src, "policy.json")))["theta"]
variants = {"param-fig17": None}
for b_prime in (0.0, 1.0, 2.0):  # metres beyond the bound (b' = 0: the station on the bound)
    name = f"param-fig17-b{b_prime:+g}"
    d = os.path.join(out, "policies", name)
    os.makedirs(d, exist_ok=True)
    rec = json.load(open(os.path.join(src, "policy.json")))
    rec["theta"] = list(theta)
    rec["theta"][1] = math.atanh((b_prime + 3.0) / 12.0)
    json.dump(rec, open(os.path.join(d, "policy.json"), "w"), indent=1)
    variants[name] = d
pols = {"mwaypoint": "mwaypoint", **{k: (v or src) for k, v in variants.items()}}
recs = {k: P.evaluate(v, pr, out=out, progress=True) for k, v in pols.items()}
rows = []
for k, r in recs.items():
    s = P.summary_against(r, recs["mwaypoint"]) if k != "mwaypoint" else {}
    tot = P.policy_totals(r)
    rows.append(dict(policy=k, vs_mwaypoint=s, totals=tot))
    print(json.dumps(dict(policy=k, ratio_iqm=s.get("ratio_iqm"), ci=s.get("ratio_iqm_ci"),
                          flocks=s.get("flocks"), success=tot["success_at_1p1"],
                          runs=tot["runs_at_1p1"], above_hi=tot["above_hi"],
                          behaviour=tot["behaviour"]), default=str), flush=True)
from jaxflock.fsio import write_json

write_json(os.path.join(out, "standoff.json"), dict(protocol=dataclasses.asdict(pr), rows=rows))
