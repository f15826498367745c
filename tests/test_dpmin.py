"""The D_p,min search (Section VI) against the pulsed-engagement model of eq. (19), where the
least successful start distance has a closed form and Theorem 2 (eq. 20) a known margin."""
import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock.sweep.dpmin import _update, dpmin_search, n_rounds, theorem2
from jaxflock.sweep.spec import DpminSettings


@dataclasses.dataclass(frozen=True)
class _Cfg:
    n_max: int = 1


class PulsedKind:
    """Eq. (19) with instantaneous switching: engaged for tau_e (CG at angle theta to v_d, speed
    ||v_d|| / cos(theta), so along-track speed ||v_d|| always), then tau_f flying (along v_d).
    Herding succeeds if the lateral shift reaches R_div before the CG comes abeam the PZ, i.e.
    within T = D / ||v_d||."""

    name = "pulsed-eq19"
    supports_dpmin = True

    def build(self, row, cfg):
        return {k: np.float64(row[k]) for k in ("start_distance", "theta", "tau_e", "tau_f",
                                                 "v", "R_div")}

    def run(self, key, x, cfg):
        T = x["start_distance"] / x["v"]
        P = x["tau_e"] + x["tau_f"]
        k = jnp.floor(T / P)
        engaged = k * x["tau_e"] + jnp.minimum(T - k * P, x["tau_e"])
        lateral = x["v"] * jnp.tan(x["theta"]) * engaged
        return dict(success=lateral >= x["R_div"], theta_rad=x["theta"], tau_e_s=x["tau_e"],
                    tau_f_s=x["tau_f"], lateral_m=lateral)

    def R_div(self, row):
        return row["R_div"]


def exact_dpmin(theta, tau_e, tau_f, v, R_div):
    """Least D with lateral shift >= R_div: q = R_div / (v tan(theta) tau_e) engagements,
    ceil(q) - 1 whole periods then the rest of one engagement."""
    q = R_div / (v * math.tan(theta) * tau_e)
    j = math.ceil(q) - 1
    return v * (j * (tau_e + tau_f) + (q - j) * tau_e)


ROWS = [dict(theta=th, tau_e=te, tau_f=tf, v=1.0, R_div=30.0)
        for th, te, tf in [(0.17, 4.0, 4.8), (0.3, 4.0, 1.0), (0.1, 2.0, 6.0), (0.25, 6.0, 0.0),
                           (0.17, 3.0, 3.0)]]


@pytest.mark.parametrize("candidates, tol", [(8, 5.0), (3, 1.0), (2, 0.5)])
def test_search_brackets_the_exact_dpmin_within_tol(candidates, tol):
    settings = DpminSettings(lo=20.0, hi=1500.0, candidates=candidates, tol=tol)
    kind = PulsedKind()
    out = dpmin_search(kind, _Cfg(), ROWS, list(range(len(ROWS))), 0, settings, chunk_size=8,
                       lanes=4)
    for i, r in enumerate(ROWS):
        d_star = exact_dpmin(r["theta"], r["tau_e"], r["tau_f"], r["v"], r["R_div"])
        assert out["dpmin_status"][i] == "ok"
        # D* lies in (dpmin_lo, dpmin]: the reported distance succeeds, the one below fails
        assert out["dpmin_lo_m"][i] < d_star <= out["dpmin_m"][i] + 1e-9
        assert out["dpmin_m"][i] - out["dpmin_lo_m"][i] <= tol + 1e-9
        assert bool(out["success"][i])
        # Theorem 2 from the measured theta, tau_e, tau_f of the run at dpmin: eq. (20) is an
        # upper bound on the pulsed model's D*, conservative by at most ||v_d|| tau_f
        th2 = out["dpmin_theorem2_m"][i]
        assert th2 == pytest.approx(r["R_div"] / math.tan(r["theta"])
                                    * (1 + r["tau_f"] / r["tau_e"]), rel=1e-12)
        assert 0.0 <= th2 - d_star <= r["v"] * r["tau_f"] + 1e-9
    # K-section: K points per round; rounds fixed by the settings
    assert np.all(out["dpmin_evaluations"] <= candidates * (1 + n_rounds(settings)))


def test_search_results_independent_of_neighbours_and_chunk():
    settings = DpminSettings(lo=20.0, hi=1500.0, candidates=4, tol=2.0)
    kind = PulsedKind()
    a = dpmin_search(kind, _Cfg(), ROWS, list(range(5)), 0, settings, chunk_size=4, lanes=2)
    b = dpmin_search(kind, _Cfg(), ROWS[2:3], [2], 0, settings, chunk_size=12, lanes=2)
    assert a["dpmin_m"][2] == b["dpmin_m"][0] and a["dpmin_lo_m"][2] == b["dpmin_lo_m"][0]


def test_out_of_bracket_is_flagged_not_guessed():
    kind = PulsedKind()
    rows = [dict(ROWS[0]), dict(ROWS[0])]
    d_star = exact_dpmin(0.17, 4.0, 4.8, 1.0, 30.0)
    lo_high = DpminSettings(lo=d_star + 10, hi=d_star + 100, candidates=3, tol=5.0)
    out = dpmin_search(kind, _Cfg(), rows, [0, 1], 0, lo_high, 4, lanes=2)
    assert list(out["dpmin_status"]) == ["below_lo", "below_lo"]
    assert out["dpmin_m"][0] == lo_high.lo
    hi_low = DpminSettings(lo=10.0, hi=d_star - 10, candidates=3, tol=5.0)
    out = dpmin_search(kind, _Cfg(), rows, [0, 1], 0, hi_low, 4, lanes=2)
    assert out["dpmin_status"][0] == "above_hi" and math.isnan(out["dpmin_m"][0])
    assert math.isnan(out["dpmin_theorem2_m"][0])


def test_bracket_update_takes_the_last_failure():
    """D_p,min means 'herding from beyond it succeeds': a lucky success below a failure does
    not count."""
    c = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    assert _update(c, np.array([False, True, False, True, True]), 0.0, 60.0) == (30.0, 40.0, 3)
    assert _update(c, np.array([True] * 5), 0.0, 60.0) == (0.0, 10.0, 0)
    assert _update(c, np.array([True, True, True, True, False]), 0.0, 60.0) == (50.0, 60.0, -1)


def test_theorem2_eq20_and_degenerate_measurements():
    assert theorem2(30.0, math.pi / 4, 4.0, 4.0) == pytest.approx(60.0)
    assert theorem2(30.0, math.pi / 2, 4.0, 0.0) == pytest.approx(0.0, abs=1e-12)
    for bad in [(30.0, float("nan"), 4.0, 4.0), (30.0, 0.0, 4.0, 1.0), (30.0, 0.2, 0.0, 1.0),
                (30.0, -0.1, 4.0, 1.0)]:
        assert math.isnan(theorem2(*bad))
