"""A small sweep from Python: 8 herding runs (flock size x start distance x 2 seeds), then its
summary by column and a figure.

    python examples/sweep_summary.py [--out DIR]      # writes DIR/sweep_summary.png

The same sweep from the command line: ``jaxflock sweep sweeps/smoke.toml --out DIR``. A sweep is
resumable: rerun it with the same spec and folder and it carries on where it stopped.
"""
import os

import jaxflock
from jaxflock.analysis.summary import markdown, plot_summary, summarise
from jaxflock.sweep import parse_spec, run_sweep

from _common import out_dir, quick

out = out_dir(__doc__)

# The spec is the TOML file's content as a dict (docs/sweeps.md lists every section and key).
spec = parse_spec({
    "sweep": {"name": "example", "kind": "herding", "mode": "simulate", "seed": 0,
              "repeats": 1 if quick() else 2,   # initial-condition seeds 0..repeats-1
              "buckets": [8], "chunk_size": 4, "lanes": 4},
    "base": {"preset": "paper-fig17", "shape": "dense"},
    "grid": {"n": [3, 5], "start_distance": [150.0, 300.0]},
})
results_dir = os.path.join(out, "sweep_summary_runs")
res = run_sweep(spec, results_dir, progress=False)
print(f"{res['completed']} of {res['scenarios']} scenarios done: {res['results']}")

# One row per scenario: the swept values, then every summary field of the herding run.
df = jaxflock.load(results_dir)
print(df[["n", "start_distance", "seed", "success", "herding_distance_m"]].to_string(index=False))

# Success rates (Wilson intervals) and medians (bootstrap intervals) by the swept columns: the
# same as `jaxflock analyse summary DIR --by n,start_distance` on the command line.
out_summary = summarise(df, by=["n", "start_distance"], metrics=["herding_distance_m"], B=200)
print(markdown(out_summary))

fig = plot_summary(out_summary)
path = os.path.join(out, "sweep_summary.png")
fig.savefig(path, dpi=110)
print("figure:", path)
