"""One herding run, vmapped over 64 seeds: the distribution of the herding distance.

    python examples/vmap_seeds.py [--out DIR]         # writes DIR/vmap_seeds.png

``herd`` is a pure function of (key, scenario, cfg), so ``jax.vmap`` turns it into a batch of runs
that compile once; ``jaxflock.herding.herd_batch`` is the same with the scenario batched too.
"""
import os

import jax
import matplotlib.pyplot as plt
import numpy as np

from jaxflock import presets
from jaxflock.herding import herd, stack_scenarios

from _common import out_dir, quick

out = out_dir(__doc__)
seeds = 8 if quick() else 64

# stride=0: no trajectory is recorded (only the summary), which keeps a batch of runs small.
cfg = presets.build("paper-fig17", {"stride": 0})[1]   # the static HerdConfig, shared by all seeds

# Seed s: the flock's initial jitter (the preset's `seed` key) and m-waypoint's waypoint sampling
# (the PRNG key). One Scenario per seed, stacked along a leading axis, and one key per seed.
scenarios = stack_scenarios([presets.build("paper-fig17", {"stride": 0, "seed": s})[0]
                             for s in range(seeds)])
keys = jax.vmap(jax.random.PRNGKey)(np.arange(seeds))
batched = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnums=2)  # cfg is static
summary, _ = batched(keys, scenarios, cfg)
d = np.asarray(summary["herding_distance_m"])
ok = np.asarray(summary["success"])
print(f"{seeds} seeds: success {ok.mean():.2f}, herding distance median {np.median(d):.1f} m "
      f"(range {d.min():.1f}-{d.max():.1f} m)")

fig, ax = plt.subplots(figsize=(6, 4))
ax.hist(d, bins=16, color="0.6", edgecolor="k")
ax.axvline(np.median(d), color="C3", label=f"median {np.median(d):.0f} m")
ax.set_xlabel("herding distance (m)")
ax.set_ylabel("runs")
ax.set_title(f"paper-fig17, {seeds} seeds (float32)")
ax.legend()
path = os.path.join(out, "vmap_seeds.png")
fig.savefig(path, dpi=110)
print("figure:", path)
