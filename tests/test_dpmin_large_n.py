"""The D_p,min law at n = 128 and 256: Remark 1's "~17 n for large n" where the paper never
looked. Slow studies (``make test-slow``); the numbers are in docs/results.md result 7.

* Packed Table I flock (sweeps/dpmin_large_n.toml, 2 sizes x 4 seeds, bracket 25-4525 m, dt =
  0.025 s; 7 min on 2 idle cores): D_p,min grows from 239 m at 64 birds to 287-335 m at 128,
  and the 256-bird flocks start in several groups. (At the presets' dt = 0.05 s every search
  ended above 1025 m: an integration artefact, docs/limits.md.)
* Sparse sknn:3 flock (sweeps/dpmin_sparse_large_n.toml): proportional to n up to 64 birds
  (37 m/bird, docs/results.md result 6). Hours on a CPU (a 256-bird rollout from ~9.5 km is
  ~5 min): a GPU run. It asserts that the proportionality (and its slope) continue.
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
    """The study as recorded: float32 (the suite runs with x64 on; the sweep follows it)."""
    import jax

    spec = load_spec(os.path.join(ROOT, "sweeps", name))
    x64 = bool(jax.config.read("jax_enable_x64"))
    jax.config.update("jax_enable_x64", False)
    try:
        res = run_sweep(spec, str(out), progress=False)
    finally:
        jax.config.update("jax_enable_x64", x64)
    assert res["completed"] == res["scenarios"] == 8
    df = pd.read_parquet(res["results"])
    assert df["dpmin_status"].isin(["ok", "above_hi", "start_fragmented"]).all(), \
        df[["n", "seed", "dpmin_status"]]
    return df


def _dpmin(df: pd.DataFrame) -> pd.Series:
    """D_p,min per row, +inf where every candidate failed (above the bracket)."""
    return df["dpmin_m"].where(df["dpmin_status"] == "ok", np.inf)


def _elasticity(med: pd.Series, a: int, b: int) -> float:
    return math.log(med[b] / med[a]) / math.log(b / a)


@pytest.mark.slow
@pytest.mark.timeout(12 * 3600)
def test_packed_flock_dpmin_grows_slowly_to_128_and_256_starts_in_pieces(tmp_path):
    """docs/results.md result 7 (dt = 0.025 s): at 128 birds D_p,min is 287 and 335 m on the
    seeds whose relaxed flock is one group (239 m at 64 birds, result 5), far below Remark 1's
    17 n = 2176 m; seed 1's 128-bird flock and every 256-bird flock relax into several groups
    (start_fragmented: no D_p,min)."""
    df = _run("dpmin_large_n.toml", tmp_path / "dense")
    n128, n256 = df["n"] == 128, df["n"] == 256
    ok = df["dpmin_status"] == "ok"
    assert (ok & n128).sum() >= 3
    assert (df.loc[n128 & ~ok, "dpmin_status"] == "start_fragmented").all()
    assert (df.loc[n256, "dpmin_status"] == "start_fragmented").all()
    d = df.loc[ok & n128, "dpmin_m"]
    assert (d > 239.0).all() and (d < 0.5 * 17.0 * 128).all()  # grows, but nowhere near 17 n
    assert np.nanmedian(df.loc[ok, "dpmin_theorem2_m"] / df.loc[ok, "dpmin_m"]) > 1.0


@pytest.mark.slow
def test_large_flock_step_is_converged_at_the_study_dt():
    """docs/limits.md: at 128 birds the presets' dt = 0.05 s is stable but not converged (602 m
    against 383 m, float32); the study's 0.025 s agrees with 0.0125 s."""
    from jaxflock.cli import main
    import contextlib
    import io
    import json

    def run(dt):
        buf = io.StringIO()
        with contextlib.redirect_stdout(buf):
            rc = main(["simulate", "--preset", "paper-fig17", "--set", "n=128", "--set",
                       "shape=dense", "--set", "start_distance=4525", "--set", f"dt={dt}",
                       "--seed", "0", "--json", "--precision", "float32"])
        assert rc == 0
        return json.loads(buf.getvalue())

    spec = load_spec(os.path.join(ROOT, "sweeps", "dpmin_large_n.toml"))
    fine, study = run(spec.config["dt"] / 2), run(spec.config["dt"])
    assert study["success"] and fine["success"]
    assert abs(study["herding_distance_m"] / fine["herding_distance_m"] - 1) < 0.02
    coarse = run(0.05)
    assert abs(coarse["herding_distance_m"] / fine["herding_distance_m"] - 1) > 0.2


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
