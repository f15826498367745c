"""Herd the paper's Fig. 17 flock with m-waypoint (Algorithms 1-2) and plot the run.

    python examples/herd_preset.py [--out DIR]        # writes DIR/herd_preset.png

The same run as ``jaxflock simulate --preset paper-fig17 --out DIR``.
"""
import os

import jax
import numpy as np

from jaxflock import plot, presets
from jaxflock.herding import herd_jit

from _common import out_dir

out = out_dir(__doc__)

# A preset is a named set of keys; the dict holds --set overrides (here: none).
# build returns the Scenario (arrays: the initial flock, the gains, the pursuer's start), the
# HerdConfig (static: steps, dt, policy ...) and info (every setting, resolved).
scenario, cfg, info = presets.build("paper-fig17", {})

# One pure, compiled herding run. The key drives m-waypoint's waypoint sampling.
summary, traj = herd_jit(jax.random.PRNGKey(0), scenario, cfg)
summary = {k: np.asarray(v).item() for k, v in summary.items()}   # plain Python numbers
print(f"success: {summary['success']}, herding distance: {summary['herding_distance_m']:.1f} m, "
      f"least pursuer distance: {summary['min_pursuer_distance_m']:.2f} m")

# The figure of `jaxflock simulate`: top view with snapshots, the PZ and the chosen locus, and
# the flock radius against time. It takes the run's scenario and summary directly, writes the PNG
# and returns the matplotlib Figure (pass ax=... to draw on your own axes).
path = os.path.join(out, "herd_preset.png")
fig = plot.herding_figure(traj, scenario, path, summary=summary)
print("figure:", path)
