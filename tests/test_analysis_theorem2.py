"""analysis/theorem2_check.py: eq. (20) against simulated D_p,min. The statistics recover a known
ratio from a synthetic results table, the first-order lag factor matches a direct integration of
the pulse model and its limits, rows without a D_p,min are left out and counted, and bad input
exits 2."""
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaxflock.analysis import theorem2 as t2

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "analysis", "theorem2_check.py")


def _synthetic(ratio_of_row, rows=120, seed=0):
    """A dpmin-sweep-like table: eq. (20) = ratio_of_row(df) * simulated D_p,min."""
    rng = np.random.default_rng(seed)
    tau_e = rng.choice([2.0, 4.0, 8.0], rows)
    df = pd.DataFrame(dict(
        scenario_id=np.arange(rows), seed=np.arange(rows) % 4, tau_e=tau_e,
        k_p=rng.choice([5.0, 10.0, 20.0], rows),
        dpmin_m=rng.uniform(60.0, 600.0, rows), theta_rad=rng.uniform(0.05, 0.45, rows),
        tau_e_s=tau_e * rng.uniform(0.95, 1.0, rows), tau_f_s=rng.uniform(3.0, 6.0, rows),
        dpmin_status="ok"))
    df["dpmin_theorem2_m"] = ratio_of_row(df, rng) * df["dpmin_m"]
    return df


def _pulse_ratio(k, tau_e, tau_f, dt=1e-3, cycles=40):
    """Integrate e' = -k e + 1[engaged] (F = 1) to the periodic steady state; return the
    lateral displacement of a cycle over the part accrued while engaged (exact exponential
    steps, so only the quadrature is approximate)."""
    ne, nf = int(round(tau_e / dt)), int(round(tau_f / dt))
    e, tot, eng = 0.0, 0.0, 0.0
    decay = math.exp(-k * dt)
    for c in range(cycles):
        last = c == cycles - 1
        for _ in range(ne):
            e_new = 1.0 / k + (e - 1.0 / k) * decay
            if last:
                tot += 0.5 * (e + e_new) * dt
                eng += 0.5 * (e + e_new) * dt
            e = e_new
        for _ in range(nf):
            e_new = e * decay
            if last:
                tot += 0.5 * (e + e_new) * dt
            e = e_new
    return tot / eng


@pytest.mark.parametrize("k,tau_e,tau_f", [(0.2, 4.0, 4.0), (0.2, 2.0, 5.0), (0.2, 8.0, 3.0),
                                            (1.0, 1.0, 0.5)])
def test_lag_factor_matches_direct_integration_of_the_pulse_model(k, tau_e, tau_f):
    assert t2.lag_factor(k, tau_e, tau_f) == pytest.approx(_pulse_ratio(k, tau_e, tau_f),
                                                           rel=2e-3)


def test_lag_factor_limits_and_bounds():
    # instantaneous switching (k_g tau_e >> 1): eq. (20) exact
    # (L = a / (a - 1) + O(e^-a) for a = k_g tau_e >> 1: the rise time 1/k_g is lost once)
    assert t2.lag_factor(50.0, 4.0, 4.0) == pytest.approx(200.0 / 199.0, rel=1e-9)
    assert t2.lag_factor(1e4, 4.0, 4.0) == pytest.approx(1.0, abs=1e-4)
    # a cycle short against 1/k_g: the heading never changes, L = 1 + tau_f / tau_e
    assert t2.lag_factor(1e-4, 4.0, 2.0) == pytest.approx(1.5, rel=1e-3)
    k = np.linspace(0.01, 5.0, 50)
    L = t2.lag_factor(k, 3.0, 6.0)
    assert np.all(L >= 1.0 - 1e-12) and np.all(L <= 3.0 + 1e-12)
    assert np.all(np.diff(L) < 0)  # faster relaxation: closer to instantaneous switching
    assert np.isnan(t2.lag_factor(0.2, 0.0, 3.0))
    assert np.isnan(t2.lag_factor(0.2, np.nan, 3.0))


def test_known_ratio_is_recovered_with_its_interval():
    df = _synthetic(lambda d, rng: 1.7 * np.exp(0.05 * rng.standard_normal(len(d))))
    out = t2.check(df, B=1000, seed=1)
    o = out["overall"]
    assert out["rows"] == len(df)
    assert o["median"] == pytest.approx(1.7, rel=0.03)
    assert o["median_ci"][0] <= 1.7 <= o["median_ci"][1]
    assert o["median_ci"][1] - o["median_ci"][0] < 0.1
    assert o["frac_conservative"] == 1.0 and out["failures"]["non_conservative"] == 0
    # IQR of a lognormal with sigma 0.05: 1.7 * (e^{0.0337} - e^{-0.0337})
    assert o["iqr"] == pytest.approx(1.7 * 2 * math.sinh(0.05 * 0.6745), rel=0.3)
    # breakdown by every varied input
    assert {g["input"] for g in out["groups"]} >= {"tau_e", "k_p", "seed"} - {"seed"}


def test_a_ratio_made_of_the_lag_factor_is_explained_by_it():
    # eq. (20) = L(k_g tau_e, k_g tau_f) x simulated: the lag-corrected ratio is 1 and the
    # tau_e groups follow L (long engagements are closer to eq. 20)
    df = _synthetic(lambda d, rng: t2.lag_factor(0.2, d["tau_e_s"], d["tau_f_s"])
                    * np.exp(0.01 * rng.standard_normal(len(d))))
    out = t2.check(df, B=500)
    assert out["lag_corrected"]["median"] == pytest.approx(1.0, abs=0.01)
    assert out["overall"]["median"] > 1.5
    assert out["spearman_ratio_vs_lag"]["rho"] > 0.95
    by = {g["value"]: g["ratio_median"] for g in out["groups"] if g["input"] == "tau_e"}
    assert by[2.0] > by[4.0] > by[8.0]
    # a ratio of 1 everywhere is NOT explained by the lag: the corrected ratio drops below 1
    flat = t2.check(_synthetic(lambda d, rng: np.ones(len(d))), B=0)
    assert flat["lag_corrected"]["median"] < 0.8
    assert flat["overall"]["median_ci"] is None


def test_rows_without_dpmin_are_left_out_and_counted():
    df = _synthetic(lambda d, rng: np.full(len(d), 2.0), rows=40)
    df.loc[:4, "dpmin_status"] = "above_hi"
    df.loc[:4, "dpmin_m"] = np.nan
    df.loc[5:6, "dpmin_theorem2_m"] = np.nan
    df.loc[7, "dpmin_theorem2_m"] = 0.5 * df.loc[7, "dpmin_m"]  # one non-conservative row
    out = t2.check(df, B=0)
    assert out["rows"] == 40 - 5 - 2
    assert any("above_hi" in n for n in out["notes"])
    assert any("without a finite eq. (20)" in n for n in out["notes"])
    assert out["failures"]["non_conservative"] == 1
    assert out["overall"]["median"] == pytest.approx(2.0)


def test_cli_writes_figure_and_tables_and_exits_2_on_bad_input(tmp_path):
    df = _synthetic(lambda d, rng: np.full(len(d), 1.9), rows=30)
    path = tmp_path / "results.parquet"
    df.to_parquet(path)
    out = tmp_path / "t2"
    r = subprocess.run([sys.executable, _PATH, str(path), "--out", str(out), "--bootstrap", "200",
                        "--json"], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    body = json.loads(r.stdout)
    assert body["overall"]["median"] == pytest.approx(1.9)
    for name in ("theorem2.png", "theorem2.json", "theorem2_groups.csv", "theorem2_groups.md"):
        assert (out / name).stat().st_size > 0
    bad = tmp_path / "bad.parquet"
    df.drop(columns=["tau_f_s"]).to_parquet(bad)
    r = subprocess.run([sys.executable, _PATH, str(bad)], capture_output=True, text=True,
                       timeout=60)
    assert r.returncode == 2 and "tau_f_s" in r.stderr and "Traceback" not in r.stderr
    r = subprocess.run([sys.executable, _PATH, str(tmp_path / "nope.parquet")],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "not found" in r.stderr
