"""The D_p,min law at n = 128 and 256 (issue 16): Remark 1's "~17 n for large n" where the paper
never looked. Slow studies (``make test-slow``); the numbers are in docs/results.md 3c.

* Packed Table I flock (sweeps/dpmin_large_n.toml, 2 sizes x 4 seeds, 19 min CPU / 35 min wall
  on this shared CPU): D_p,min jumps between 64 and 128 birds (the flock stops contracting, the
  engaged push stops growing), stays below 17 n at 128 and is above the 1025 m bracket at 256.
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
    assert df["dpmin_status"].isin(["ok", "above_hi"]).all(), df[["n", "seed", "dpmin_status"]]
    return df


def _dpmin(df: pd.DataFrame) -> pd.Series:
    """D_p,min per row, +inf where every candidate failed (above the bracket)."""
    return df["dpmin_m"].where(df["dpmin_status"] == "ok", np.inf)


def _elasticity(med: pd.Series, a: int, b: int) -> float:
    return math.log(med[b] / med[a]) / math.log(b / a)


@pytest.mark.slow
@pytest.mark.timeout(4 * 3600)
def test_packed_flock_dpmin_jumps_between_64_and_128_and_stays_below_17n_at_128(tmp_path):
    """docs/results.md 3c: 239 m at n = 64 (section 3, issue 10's defaults; 229 m before); at
    128 517-977 m (one seed above the 1025 m bracket), below 17 n = 2176 m; at 256 above 1025 m
    in every seed (the 128 / 256 numbers were measured before issue 10 and not rerun)."""
    df = _run("dpmin_large_n.toml", tmp_path / "dense")
    d = _dpmin(df)
    n128, n256 = df["n"] == 128, df["n"] == 256
    assert d[n128].median() > 2 * 239.0  # the jump: more than twice D_p,min(64)
    assert (df.loc[n128, "dpmin_status"] == "ok").sum() >= 3
    assert (d[n128 & (df["dpmin_status"] == "ok")] < 17.0 * 128).all()  # not yet 17 n
    assert (d[n256] > 1025.0).all()  # still growing: above the bracket at 256 birds
    ok = df["dpmin_status"] == "ok"
    assert (df.loc[ok, "initial_radius_m"] > 15.0).all()  # the flock no longer contracts
    n_tan = df.loc[ok, "n"] * np.tan(df.loc[ok, "theta_rad"])
    assert 6.0 < n_tan.median() < 10.0  # the engaged push stops growing (8.5 at n = 64)
    assert np.nanmedian(df.loc[ok, "dpmin_theorem2_m"] / df.loc[ok, "dpmin_m"]) > 1.0


@pytest.mark.slow
@pytest.mark.timeout(24 * 3600)
def test_sparse_flock_dpmin_stays_proportional_to_n_at_128_and_256(tmp_path):
    """Remark 1's proportionality, which held for this flock up to n = 64 (37 m/bird), tested
    at 128 and 256 birds (hours on a CPU: not yet run to the end, docs/results.md 3c)."""
    df = _run("dpmin_sparse_large_n.toml", tmp_path / "sparse")
    assert (df["dpmin_status"] == "ok").all()
    med = df.groupby("n")["dpmin_m"].median()
    assert 0.8 < _elasticity(med, 128, 256) < 1.25  # Remark 1: proportional to n
    slope = med / med.index.to_numpy()
    assert ((slope > 25.0) & (slope < 50.0)).all(), slope  # 37 m/bird up to n = 64
