"""analysis/remark1.py: Remark 1 (D_p,min independent of n for small flocks, proportional for
large ones) is confirmed on a synthetic flat-then-proportional law, rejected on laws that break
it, and bad input exits 2."""
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaxflock.analysis import remark1 as r1

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "analysis", "remark1.py")

SIZES = np.array([2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 64], float)


def _data(law, seeds=8, noise=0.04, seed=0):
    rng = np.random.default_rng(seed)
    n = np.repeat(SIZES, seeds)
    return n, law(n) * np.exp(noise * rng.standard_normal(n.size))


def test_flat_then_proportional_law_satisfies_remark1():
    n, d = _data(lambda n: np.maximum(150.0, 17.0 * n))
    out = r1.remark1(n, d, "auto", B=300, seed=1)
    assert out["split"] == pytest.approx(150 / 17, abs=1.0)
    assert "hinge" in out["split_source"]
    S, L = out["small"], out["large"]
    assert S["sizes"] == [2, 3, 4, 5, 6, 8]
    assert out["small_independent"] and out["small_not_proportional"]
    assert abs(S["elasticity"]) < 0.05
    assert out["large_proportional"] and out["large_intercept_zero"]
    assert L["elasticity"] == pytest.approx(1.0, abs=0.05)
    assert L["slope_m_per_bird"] == pytest.approx(17.0, rel=0.05)
    assert L["slope_d_over_n_ci"][0] <= 0.0 <= L["slope_d_over_n_ci"][1]
    assert S["end_ratio_ci"][0] <= 1.0 <= S["end_ratio_ci"][1]


def test_laws_that_break_remark1_are_rejected():
    # linear with an offset everywhere: grows for small flocks, not proportional for large ones
    n, d = _data(lambda n: 100.0 + 4.0 * n, noise=0.01)
    out = r1.remark1(n, d, "paper", B=300)
    assert out["split_source"].startswith("paper")
    assert out["small_independent"] is False
    assert out["large_proportional"] is False and out["large_grows"]
    assert out["large_intercept_zero"] is False
    assert 0 < out["large"]["elasticity"] < 0.9
    # proportional everywhere: the small flocks are not independent of n
    n, d = _data(lambda n: 17.0 * n)
    out = r1.remark1(n, d, 9.0, B=300)
    assert out["small_independent"] is False
    assert out["small"]["elasticity"] == pytest.approx(1.0, abs=0.1)
    assert out["large_proportional"]


def test_split_falls_back_to_the_paper_when_the_hinge_sits_on_an_edge():
    n, d = _data(lambda n: 80.0 + 3.0 * n, noise=0.01)  # no plateau: hinge n* at the smallest n
    out = r1.remark1(n, d, "auto", B=0)
    assert out["split"] == pytest.approx(150 / 17)
    assert out["split_source"].startswith("paper") and "hinge fit's n* = 2" in out["split_source"]
    assert out["small"]["elasticity_ci"] is None and out["small_independent"] is None


def test_cli_reads_a_results_table_and_exits_2_on_bad_input(tmp_path):
    n, d = _data(lambda n: np.maximum(150.0, 17.0 * n), seeds=4, noise=0.01)
    df = pd.DataFrame(dict(n=n.astype(int), dpmin_m=d, dpmin_status="ok"))
    df.loc[0, "dpmin_status"] = "above_hi"
    df.loc[0, "dpmin_m"] = np.nan
    path = tmp_path / "results.parquet"
    df.to_parquet(path)
    png = tmp_path / "r1.png"
    r = subprocess.run([sys.executable, _PATH, str(path), "--bootstrap", "100", "--plot", str(png)],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "consistent with independence" in r.stdout and "proportional" in r.stdout
    assert "above_hi" in r.stderr and png.stat().st_size > 0
    r = subprocess.run([sys.executable, _PATH, str(path), "--split", "many"], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 2
    df[df["n"] < 4].to_parquet(tmp_path / "few.parquet")
    r = subprocess.run([sys.executable, _PATH, str(tmp_path / "few.parquet")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "distinct" in r.stderr and "Traceback" not in r.stderr


def test_mechanism_recovers_the_scaling_of_the_push_and_the_radius():
    # Remark 1's large-flock regime: a fixed number of engaged birds, ||F_p|| ~ tan(theta) ~ 1/n;
    # small flocks: every bird engaged, tan(theta) independent of n; radius ~ sqrt(n)
    n, d = _data(lambda n: np.maximum(150.0, 17.0 * n), seeds=4, noise=0.01)
    rng = np.random.default_rng(3)
    tan = np.where(n <= 150 / 17, 0.3, 0.3 * (150 / 17) / n) * np.exp(0.01 * rng.standard_normal(n.size))
    df = pd.DataFrame(dict(n=n, dpmin_m=d, theta_rad=np.arctan(tan),
                           initial_radius_m=2.0 * np.sqrt(n), dpmin_status="ok"))
    mech = r1.mechanism(df, 150 / 17, B=200)
    assert mech["large"]["tan_theta"]["elasticity"] == pytest.approx(-1.0, abs=0.02)
    assert abs(mech["small"]["tan_theta"]["elasticity"]) < 0.02
    assert mech["large"]["radius"]["elasticity"] == pytest.approx(0.5, abs=1e-9)
    assert mech["per_size"][-1]["n_tan_theta"] == pytest.approx(0.3 * 150 / 17, rel=0.02)
    assert r1.mechanism(df.drop(columns=["theta_rad"]), 9.0) is None
