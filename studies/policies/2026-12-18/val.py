"""Validation (not held-out) success of several thetas: flock seeds 200-207, lateral offset 0,
start distances given; prints success counts per theta and distance."""
import sys, json
import numpy as np
from jaxflock.optimise.train import check_spec, _Problem
preset, n, tmax = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
dists = [float(d) for d in sys.argv[4].split(",")]
name = sys.argv[5]
thetas = {}
for a in sys.argv[6:]:
    lab, path = a.split("=")
    if path.endswith(".npz"):
        thetas[lab] = np.load(path)["mean"]
    elif path == "zero":
        from jaxflock.herding.policies.learned import init_theta
        thetas[lab] = init_theta(name)
    else:
        thetas[lab] = np.asarray(json.load(open(path))["theta"])
seeds = list(range(200, 208))
spec = check_spec({"policy": {"name": name},
                   "scenarios": {"preset": preset, "n": [n], "flock_seeds": seeds,
                                 "per_generation": len(seeds), "start_distance": [100.0, 100.0],
                                 "lateral_offset": [0.0, 0.0], "t_max": tmax}})
prob = _Problem(spec)
import jax, jax.numpy as jnp
th = np.stack(list(thetas.values()))
for d in dists:
    spec["scenarios"]["start_distance"] = [d, d]
    # every base once: the scenarios() draw picks bases at random, so build them directly
    keys, batch, lat0 = prob.scenarios(7, 0, len(seeds), spec["scenarios"])
    scs = []
    import math
    for sc in prob.bases:
        v_d = np.asarray(sc.flock.v_d, dtype=np.float64)
        vh = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
        shift = (100.0 - d) * vh
        mask = np.asarray(sc.mask, bool)
        x0 = np.where(mask[:, None], sc.x0 + shift[None, :], 0.0)
        scs.append(sc.replace(x0=x0, x_p0=sc.x_p0 + shift))
    batch = jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(x) for x in a]), *scs)
    f, s = prob.fitness(keys, batch, np.full(len(scs), 30.0), th)
    print(f"d={d:6.0f} " + "  ".join(f"{lab}={si * len(scs):.0f}/{len(scs)}" for lab, si in zip(thetas, s)), flush=True)
