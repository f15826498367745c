"""The D_p,min law at n = 128 and 256 (issue 16): Remark 1's "~17 n for large n" where the paper
never looked. Slow studies (``make test-slow``); the numbers are in docs/results.md 3c.

* Packed Table I flock (sweeps/dpmin_large_n.toml, 2 sizes x 4 seeds, ~25 min on this CPU):
  D_p,min keeps growing slowly (elasticity well below 1 from 128 to 256 birds) and stays far
  below 17 n.
* Sparse sknn:3 flock (sweeps/dpmin_sparse_large_n.toml): proportional to n up to 64 birds
  (37 m/bird, docs/results.md 3b). Hours on a CPU (a 256-bird rollout from ~9.5 km is ~5 min):
  a GPU run. It asserts that the proportionality (and its slope) continue.
"""
import math
import os

import numpy as np
import pandas as pd
import pytest

from jaxflock.sweep.engine import run_sweep
from jaxflock.sweep.spec import load_spec

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(name: str, out) -> pd.DataFrame:
    spec = load_spec(os.path.join(ROOT, "sweeps", name))
    res = run_sweep(spec, str(out), progress=False)
    assert res["completed"] == res["scenarios"] == 8
    df = pd.read_parquet(res["results"])
    assert (df["dpmin_status"] == "ok").all(), df[["n", "seed", "dpmin_status"]]
    return df


def _elasticity(med: pd.Series, a: int, b: int) -> float:
    return math.log(med[b] / med[a]) / math.log(b / a)


@pytest.mark.slow
@pytest.mark.timeout(4 * 3600)
def test_packed_flock_dpmin_stays_far_below_17n_at_128_and_256(tmp_path):
    df = _run("dpmin_large_n.toml", tmp_path / "dense")
    med = df.groupby("n")["dpmin_m"].median()
    assert med[256] > med[128]  # still growing with n...
    assert _elasticity(med, 128, 256) < 0.6  # ...but much more slowly than proportional
    assert (med / (17.0 * med.index.to_numpy())).max() < 0.25  # Remark 1: 17 n, 4x off or more
    # eq. (20) from the run's own theta, tau_e, tau_f stays conservative (> simulated)
    assert np.nanmedian(df["dpmin_theorem2_m"] / df["dpmin_m"]) > 1.0


@pytest.mark.slow
@pytest.mark.timeout(24 * 3600)
def test_sparse_flock_dpmin_stays_proportional_to_n_at_128_and_256(tmp_path):
    df = _run("dpmin_sparse_large_n.toml", tmp_path / "sparse")
    med = df.groupby("n")["dpmin_m"].median()
    assert 0.8 < _elasticity(med, 128, 256) < 1.25  # Remark 1: proportional to n
    slope = med / med.index.to_numpy()
    assert ((slope > 25.0) & (slope < 50.0)).all(), slope  # 37 m/bird up to n = 64
