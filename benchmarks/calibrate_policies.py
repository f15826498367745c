"""Calibration grid of the hold and drive policies on the Fig. 17 flock from 500 m
(studies/HISTORY.md section 7): one herd_batch per policy over (seed 0-1) x parameter grid, float32.

    python benchmarks/calibrate_policies.py
"""
import jax
import jax.numpy as jnp
from jaxflock import presets
from jaxflock.herding import herd_batch, stack_scenarios
def run(policy, grid):
    scs=[]; labels=[]
    for seed in (0, 1):
        for over in grid:
            sc, cfg, _ = presets.build("paper-fig17", dict(policy=policy, seed=seed, stride=0, **{"policy."+k: v for k, v in over.items()}))
            scs.append(sc); labels.append((seed, over))
    keys = jnp.stack([jax.random.PRNGKey(l[0]) for l in labels])
    s = herd_batch(keys, stack_scenarios(scs), cfg)[0]
    for i, l in enumerate(labels):
        print(policy, l, bool(s["success"][i]), round(float(s["herding_distance_m"][i]), 1), round(float(s["min_pursuer_distance_m"][i]), 2), bool(s["entered_pz"][i]), flush=True)
if __name__ == "__main__":
    run("hold", [dict(angle_deg=a, radius=r) for a in (-120, -100, -80, -60, -40) for r in (10.0, 14.0)])
    run("drive", [dict(correct=c, standoff=so) for c in (0.0, 0.5, 1.0) for so in (0.5, 2.0, 4.0)])
