"""Step response (Section VII-A): the exponential fit recovers k_g; the paper's k_g slip."""
import math

import numpy as np
import pytest

from jaxflock.identify.step_response import fit_step_response, is_egret_case, paper_egret
from jaxflock.identify.synthetic import EGRET, egret_cg_track
from jaxflock.identify.tracks import PointTrack


def _fit(k_g=math.log(2.0), noise=0.0, t_engage=None, **kw):
    t, x = egret_cg_track(k_g=k_g, noise=noise, **kw)
    return fit_step_response(PointTrack(t, x), pursuer_distance=15.0, t_engage=t_engage)


def test_egret_noise_free_recovers_the_exponential_and_detects_t0():
    r = _fit()
    assert r.k_g == pytest.approx(math.log(2.0), rel=1e-6)
    assert r.t_engage == pytest.approx(EGRET["t_engage"], abs=1e-6) and r.t_engage_detected
    np.testing.assert_allclose(r.v_d, EGRET["v_d"], atol=1e-6)
    np.testing.assert_allclose(r.v_par, EGRET["v_par"], atol=1e-6)
    np.testing.assert_allclose(r.F_p_over_k_g, [1.5, 5.0, 0.0], atol=1e-6)  # eq. (21)
    # 50 % of the step (2.5 -> 5 m/s in v_y) in 1 s: the paper's reading of Fig. 13
    assert r.t_50 == pytest.approx(1.0, rel=1e-6)
    assert r.F_p_norm == pytest.approx(math.log(2.0) * math.hypot(1.5, 5.0), rel=1e-6)
    assert r.k_p == pytest.approx(r.F_p_norm * 15.0**2, rel=1e-9)  # eq. (14), all engaged


def test_paper_slip_k_g_differs_but_k_p_over_k_g_agrees():
    r = _fit()
    assert is_egret_case(r)
    paper = paper_egret(r)
    # the paper's 1.5 is 1 / (ln 2 * 1 s), not ln 2 / 1 s
    assert paper["k_g"] == pytest.approx(1.0 / math.log(2.0), rel=0.05)
    assert abs(r.k_g - paper["k_g"]) > 0.5
    assert paper["F_p_norm"] == pytest.approx(1.5 * math.hypot(1.5, 5.0), abs=0.05)
    assert paper["k_p"] == pytest.approx(paper["F_p_norm"] * 225.0)
    # k_p / k_g = ||F_p/k_g|| D^2 / f is independent of k_g: fit and paper agree to 0.5 %
    assert r.k_p_over_k_g == pytest.approx(EGRET["k_p_over_k_g_paper"], rel=5e-3)


def test_step_response_with_the_papers_k_g_and_noise():
    r = _fit(k_g=1.5, noise=0.05, seed=3)
    assert r.k_g == pytest.approx(1.5, rel=0.05)
    assert r.t_50 == pytest.approx(math.log(2.0) / 1.5, rel=0.05)  # 0.46 s, not 1 s
    assert abs(r.t_engage - 2.5) < 0.1
    r2 = _fit(noise=0.05, seed=4, t_engage=2.5)
    assert r2.k_g == pytest.approx(math.log(2.0), rel=0.05)
    assert r2.stderr["k_g"] < 0.05


def test_non_egret_track_is_not_flagged_and_engaged_fraction_scales_k_p():
    t, x = egret_cg_track(v_d=(1.0, 0.0, 0.0), v_par=(1.0, 1.0, 0.0), k_g=0.3, duration=20)
    r = fit_step_response(PointTrack(t, x), pursuer_distance=10.0, engaged_fraction=0.25)
    assert not is_egret_case(r)
    assert r.k_g == pytest.approx(0.3, rel=1e-5)
    assert r.k_p == pytest.approx(0.3 * 1.0 * 100.0 / 0.25, rel=1e-5)
