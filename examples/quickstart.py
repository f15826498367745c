# %% [markdown]
# # jaxflock quick start
#
# The notebook `quickstart.ipynb` and the script `quickstart.py` hold the same cells (the
# script is the source: `python examples/_pair.py` rewrites the notebook from it). Run the
# script with `python examples/quickstart.py`; the figure goes to `$JAXFLOCK_EXAMPLES_OUT`
# (default: a `jaxflock-examples` folder in the system's temporary folder).
#
# One herding run of the paper's Fig. 17 (16 birds, approach bound 5 m), its summary, its
# figure, and the same run over a few seeds in one compiled batch.

# %%
import os
import tempfile

import jax
import numpy as np

from jaxflock import plot, presets
from jaxflock.herding import herd, herd_jit, stack_scenarios

out = os.environ.get("JAXFLOCK_EXAMPLES_OUT",
                     os.path.join(tempfile.gettempdir(), "jaxflock-examples"))
os.makedirs(out, exist_ok=True)

# %% [markdown]
# A preset is a named set of keys (the CLI's `--preset`); the dict holds overrides (the CLI's
# `--set KEY=VALUE`). `build` returns the Scenario (arrays), the HerdConfig (static) and every
# setting resolved.

# %%
scenario, cfg, info = presets.build("paper-fig17", {})
print(f"{info['n']} birds, start {info['start_distance']:g} m, approach bound "
      f"{info['R_min']:g} m, {cfg.steps} steps of {cfg.dt} s")

# %% [markdown]
# One pure, compiled run. The summary is a dict of scalars (the fields of
# `jaxflock simulate --json`), the trajectory a dict of arrays sampled every `stride` steps.

# %%
summary, traj = herd_jit(jax.random.PRNGKey(0), scenario, cfg)
summary = {k: np.asarray(v).item() for k, v in summary.items()}
for k in ("success", "herding_distance_m", "min_pursuer_distance_m", "sim_time_s"):
    print(f"{k:24s} {summary[k]:.4g}")

# %% [markdown]
# The figure of `jaxflock simulate`: it takes the run's scenario and summary, writes the PNG and
# returns the matplotlib Figure, which a notebook shows inline (the last line of the cell).

# %%
fig_path = os.path.join(out, "quickstart.png")
fig = plot.herding_figure(traj, scenario, fig_path, summary=summary)
print("figure:", fig_path)
fig

# %% [markdown]
# The same run over four flock seeds: one Scenario per seed, stacked, and `jax.vmap` over
# (key, scenario). `stride = 0` records no trajectory.

# %%
seeds = np.arange(4)
built = [presets.build("paper-fig17", {"seed": int(s), "stride": 0}) for s in seeds]
batch = stack_scenarios([b[0] for b in built])
keys = jax.vmap(jax.random.PRNGKey)(seeds)
many, _ = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnums=2)(keys, batch, built[0][1])
print("herding distance (m):", np.round(np.asarray(many["herding_distance_m"]), 1))
