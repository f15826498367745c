"""analysis/dpmin_law.py: the piecewise D_p,min(n) law recovers slope, constant and breakpoint
from synthetic data, its bootstrap intervals cover the truth, and bad input exits 2."""
import json
import os

import numpy as np
import pandas as pd
import pytest

from jaxflock.analysis import law
from jaxflock.cli import main as cli_main


def _law_cli(args):
    """``jaxflock analyse law ARGS`` in this process (the command analysis/dpmin_law.py runs)."""
    return cli_main(["analyse", "law", *args])

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "analysis", "dpmin_law.py")

SIZES = np.array([2, 3, 4, 5, 6, 8, 10, 12, 16, 20, 24, 32, 40, 48, 64], float)


def _synthetic(truth, model, seeds=8, noise=10.0, seed=0):
    rng = np.random.default_rng(seed)
    n = np.repeat(SIZES, seeds)
    d = law.predict(dict(model=model, **truth), n) + noise * rng.standard_normal(n.size)
    return n, d


def test_hinge_recovers_slope_breakpoint_and_constant():
    truth = dict(c0_m=150.0, slope_m_per_bird=17.0, n_star=9.0)
    n, d = _synthetic(truth, "hinge")
    fit = law.bootstrap_law(n, d, "hinge", B=200, seed=1)
    assert fit["slope_m_per_bird"] == pytest.approx(17.0, abs=0.5)
    assert fit["n_star"] == pytest.approx(9.0, abs=1.0)
    assert fit["c0_m"] == pytest.approx(150.0, abs=6.0)
    assert fit["rmse_m"] == pytest.approx(10.0, rel=0.2)  # the noise level
    assert not fit["n_star_at_edge"]
    for key, value in truth.items():
        lo, hi = fit["ci"][key]
        assert lo <= value <= hi, (key, lo, hi)
        assert lo < fit[key] < hi
    assert fit["ci"]["slope_m_per_bird"][1] - fit["ci"]["slope_m_per_bird"][0] < 2.0


def test_noise_free_hinge_is_exact_and_a_shifted_breakpoint_is_found():
    truth = dict(c0_m=80.0, slope_m_per_bird=6.0, n_star=21.5)
    n, d = _synthetic(truth, "hinge", seeds=1, noise=0.0)
    fit = law.fit_law(n, d, "hinge")
    assert fit["slope_m_per_bird"] == pytest.approx(6.0, rel=1e-6)
    assert fit["n_star"] == pytest.approx(21.5, abs=1e-3)
    assert fit["c0_m"] == pytest.approx(80.0, rel=1e-6)
    assert fit["rss"] < 1e-8


def test_paper_form_recovers_proportional_law():
    truth = dict(c0_m=150.0, slope_m_per_bird=17.0, n_star=150.0 / 17.0)
    n, d = _synthetic(truth, "paper")
    fit = law.bootstrap_law(n, d, "paper", B=200, seed=2)
    assert fit["slope_m_per_bird"] == pytest.approx(17.0, abs=0.3)
    assert fit["c0_m"] == pytest.approx(150.0, abs=6.0)
    assert fit["n_star"] == pytest.approx(fit["c0_m"] / fit["slope_m_per_bird"])
    for key, value in truth.items():
        lo, hi = fit["ci"][key]
        assert lo <= value <= hi, (key, lo, hi)


def test_pure_line_puts_the_breakpoint_on_the_edge():
    n = np.repeat(SIZES, 2)
    fit = law.fit_law(n, 50.0 + 4.0 * n, "hinge")
    assert fit["n_star_at_edge"] and fit["n_star"] == pytest.approx(SIZES[0])
    assert fit["slope_m_per_bird"] == pytest.approx(4.0)


def test_flat_data_gives_no_slope():
    rng = np.random.default_rng(4)
    n = np.repeat(SIZES, 4)
    d = 200.0 + 5.0 * rng.standard_normal(n.size)
    fit = law.bootstrap_law(n, d, "hinge", B=100, seed=0)
    lo, hi = fit["ci"]["slope_m_per_bird"]
    assert abs(fit["slope_m_per_bird"]) < 3.0
    assert lo <= 0.0 <= hi
    assert fit["c0_m"] == pytest.approx(200.0, abs=5.0)


def _write(tmp_path, n, d, **extra):
    path = tmp_path / "results.parquet"
    pd.DataFrame(dict(n=n.astype(int), dpmin_m=d, **extra)).to_parquet(path)
    return str(path)


def test_main_json_and_plot(tmp_path, capsys):
    truth = dict(c0_m=150.0, slope_m_per_bird=17.0, n_star=9.0)
    n, d = _synthetic(truth, "hinge", seeds=4)
    status = np.array(["ok"] * n.size, dtype=object)
    d = d.copy()
    d[0], status[0] = np.nan, "above_hi"  # censored rows are left out, not an error
    path = _write(tmp_path, n, d, dpmin_status=status)
    png = str(tmp_path / "law.png")
    rc = _law_cli([path, "--bootstrap", "50", "--json", "--plot", png])
    out, err = capsys.readouterr()
    assert rc == 0, err
    res = json.loads(out)
    assert res["rows"] == n.size - 1 and "above_hi" in err
    assert res["fits"]["hinge"]["slope_m_per_bird"] == pytest.approx(17.0, abs=1.0)
    assert set(res["fits"]) == {"hinge", "paper"}
    assert res["paper"]["slope_m_per_bird"] == 17.0
    assert os.path.getsize(png) > 1000


def test_main_bad_input_exits_2(tmp_path, capsys):
    n = np.repeat(SIZES, 2)
    d = np.full(n.size, 100.0)
    assert _law_cli([str(tmp_path / "missing.parquet")]) == 2
    assert "file not found" in capsys.readouterr().err
    path = str(tmp_path / "nocol.parquet")
    pd.DataFrame(dict(n=n)).to_parquet(path)
    assert _law_cli([path]) == 2
    assert "no column 'dpmin_m'" in capsys.readouterr().err
    d_nan = d.copy()
    d_nan[3] = np.nan
    path = _write(tmp_path, n, d_nan)
    assert _law_cli([path]) == 2
    err = capsys.readouterr().err
    assert "non-finite" in err and len(err.strip().splitlines()) == 1
    assert _law_cli([path, "--drop-nan", "--bootstrap", "0", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rows"] == n.size - 1
    few = _write(tmp_path, np.array([4.0, 4.0, 8.0]), np.array([1.0, 2.0, 3.0]))
    assert _law_cli([few]) == 2
    assert "3 distinct" in capsys.readouterr().err


def test_out_writes_the_law_and_the_per_size_table(tmp_path, capsys):
    truth = dict(c0_m=150.0, slope_m_per_bird=17.0, n_star=9.0)
    n, d = _synthetic(truth, "hinge", seeds=3)
    th = 1.3 * d  # eq. (20) columns of a dpmin sweep
    path = _write(tmp_path, n, d, dpmin_status=np.array(["ok"] * n.size, dtype=object),
                  dpmin_theorem2_m=th, theta_rad=np.full(n.size, 0.3),
                  tau_e_s=np.full(n.size, 4.0), tau_f_s=np.full(n.size, 2.0))
    out = tmp_path / "law"
    assert _law_cli([path, "--bootstrap", "20", "--json", "--out", str(out)]) == 0
    res = json.loads(capsys.readouterr().out)
    table = pd.read_csv(out / "dpmin_by_n.csv")
    assert table["n"].tolist() == sorted(set(n.tolist()))
    for row in table.itertuples():
        dn = d[n == row.n]
        assert row.dpmin_median_m == pytest.approx(np.median(dn))
        assert row.dpmin_theorem2_median_m == pytest.approx(1.3 * np.median(dn))
        assert row.paper_m == pytest.approx(max(150.0, 17.0 * row.n))
        assert row.tau_f_over_tau_e_median == pytest.approx(0.5)
    saved = json.loads((out / "law.json").read_text())
    assert saved["fits"]["hinge"]["c0_m"] == pytest.approx(res["fits"]["hinge"]["c0_m"])
    assert (out / "dpmin_law.png").stat().st_size > 1000
