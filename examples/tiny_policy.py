"""Train a tiny pursuer policy with the evolution strategy, then evaluate it against m-waypoint.

    python examples/tiny_policy.py [--out DIR]        # writes DIR/tiny_policy.png

The policy is ``param``: four numbers (where to hold station relative to the flock and how hard
to push). Training here is a toy (a population of 4 for a few generations on short runs of an
8-bird flock), so the trained numbers mean little; the shipped policies (``policies/``) trained
for 9-14 minutes. From the command line: ``jaxflock policy train SPEC.toml --out DIR`` and
``jaxflock policy eval DIR --preset paper-fig17`` (docs/policies.md).
"""
import json
import os

import jax
import matplotlib.pyplot as plt
import numpy as np

from jaxflock import presets
from jaxflock.herding import herd, stack_scenarios
from jaxflock.optimise.train import check_spec, train

from _common import out_dir, quick

out = out_dir(__doc__)

# 1. Train. The spec is a training TOML as a dict, merged over the defaults (checked).
spec = check_spec({
    "policy": {"name": "param", "init_seed": 0},
    "es": {"population": 4, "generations": 2 if quick() else 6, "sigma": 0.3, "lr": 0.1,
           "seed": 0},
    "scenarios": {"preset": "paper-fig17", "n": [8], "flock_seeds": [100],
                  "per_generation": 2 if quick() else 4, "start_distance": [80.0, 150.0],
                  "lateral_offset": [-10.0, 10.0], "t_max": 60.0},
})
policy_dir = os.path.join(out, "tiny_policy")
result = train(spec, policy_dir, progress=False)   # resumable: a rerun continues the checkpoint
theta = json.load(open(os.path.join(policy_dir, "policy.json")))["theta"]
print(f"trained {result['generations']} generations, best fitness {result['best_fitness']:.3f}, "
      f"theta = {np.round(theta, 3).tolist()}")

# 2. Evaluate: the trained policy and m-waypoint on the same 8-bird flocks from 150 m, on seeds
# the training never saw. The policy folder works wherever a --set policy=... goes.
seeds = range(1000, 1004 if quick() else 1016)
start = {"n": 8, "start_distance": 150.0, "stride": 0}
results = {}
for name, extra in (("trained param", {"policy": policy_dir}), ("m-waypoint", {})):
    built = [presets.build("paper-fig17", dict(start, seed=s, **extra)) for s in seeds]
    cfg = built[0][1]
    batch = stack_scenarios([b[0] for b in built])
    keys = jax.vmap(jax.random.PRNGKey)(np.asarray(list(seeds)))
    summary, _ = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnums=2)(keys, batch, cfg)
    ok = np.asarray(summary["success"]) & ~np.asarray(summary["pursuer_entered_pz"])
    results[name] = (ok.mean(), np.asarray(summary["final_lateral_m"]))
    print(f"{name:14s}: strict success {ok.mean():.2f} over {len(ok)} flocks")

log = np.genfromtxt(os.path.join(policy_dir, "log.csv"), delimiter=",", names=True)
fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4))
a1.plot(np.atleast_1d(log[log.dtype.names[0]]) + 1, np.atleast_1d(log[log.dtype.names[3]]), "o-")
a1.set_xlabel("generation")
a1.set_ylabel("fitness of the ES mean")
a1.set_title("training")
a2.bar(list(results), [r[0] for r in results.values()], color=["C0", "0.6"])
a2.set_ylim(0, 1.05)
a2.set_ylabel("strict success from 150 m")
a2.set_title("evaluation on held-out flock seeds")
fig.tight_layout()
path = os.path.join(out, "tiny_policy.png")
fig.savefig(path, dpi=110)
print("figure:", path)
