"""The best noise margin per policy: D_p,min of each policy at 0.5 m of tracker noise with the
herder's bound widened by margin_per_sigma = 0, 1, 2, 4 (hex flocks, n = 16, 5 m bound, eq. 5,
3 flocks with the protocol's draws), and success from 1.1x each flock's own D_p,min.

    python studies/evaluation/margin/run.py OUT_DIR
"""
import dataclasses
import json
import sys

from jaxflock.optimise import protocol as P

POLICIES = ["mwaypoint", "policies/mwaypoint-tuned", "policies/param-fig16",
            "policies/param-fig17", "policies/robust-param"]
out = sys.argv[1]
rows = []
for m in (0.0, 1.0, 2.0, 4.0):
    pr = dataclasses.replace(P.get("heldout-v1"), name=f"margin-{m:g}", generators=("hex",),
                             sizes=(16,), sigmas=(0.5,), responses=("paper",), bounds=(5.0,),
                             flocks=3, margin_per_sigma=m)
    for pol in POLICIES:
        rec = P.evaluate(pol, pr, out=out, progress=False)[0]
        rows.append(dict(margin_per_sigma=m, policy=rec["policy"],
                         dpmin_per_flock_m=rec["dpmin_per_flock_m"],
                         dpmin_median_m=rec["dpmin_median_m"],
                         success_at_1p1=rec["success_at_1p1"], runs_at_1p1=rec["runs_at_1p1"],
                         min_pursuer_distance_m=rec["min_pursuer_distance_m"]))
        print(json.dumps(rows[-1]), flush=True)
json.dump(rows, open(f"{out}/margin.json", "w"), indent=1)
