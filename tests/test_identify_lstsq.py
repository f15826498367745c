"""Least squares of eq. (4) on differenced synthetic tracks (known, non-default gains)."""
import numpy as np
import pytest

from jaxflock.identify import synthetic
from jaxflock.identify.lstsq import fit_lstsq_arrays
from jaxflock.identify.tracks import Smoothing
from jaxflock.params import PAPER_TABLE_I

TRUE = synthetic.TRUE_PARAMS
GAINS = ("k_s", "k_a", "k_g", "k_p")


@pytest.fixture(scope="module")
def flock():
    return synthetic.flock_tracks(seed=0, n=8, duration=30.0)


def _rel(res, names=GAINS):
    return {k: abs(getattr(res, k) - TRUE[k]) / TRUE[k] for k in names}


def test_true_gains_are_not_table_one():
    for k in GAINS:
        assert abs(TRUE[k] - PAPER_TABLE_I[k]) > 0.2 * PAPER_TABLE_I[k]


def test_noise_free_recovery_within_2_percent(flock):
    assert flock.engaged.sum() > 100  # the scripted pursuer really engages the flock
    res = fit_lstsq_arrays(flock.x, 0.1, x_p=flock.x_p)
    rel = _rel(res)
    assert max(rel.values()) < 0.02, rel
    np.testing.assert_allclose(res.v_d, TRUE["v_d"], atol=0.02 * np.linalg.norm(TRUE["v_d"]))
    assert res.k_p_identifiable and res.r_squared > 0.999
    assert res.dropped_rows > 0  # the switches of eq. (5) and R_com happen and are detected


def test_dropping_switch_straddling_samples_reduces_error(flock):
    sm = Smoothing(points=3)
    kept = fit_lstsq_arrays(flock.x, 0.1, x_p=flock.x_p, smoothing=sm, drop_switches=False)
    dropped = fit_lstsq_arrays(flock.x, 0.1, x_p=flock.x_p, smoothing=sm)
    assert max(_rel(dropped).values()) < max(_rel(kept).values())
    assert dropped.r_squared > kept.r_squared


def test_pursuer_never_engaged_k_p_not_identifiable():
    f = synthetic.flock_tracks(seed=1, n=8, duration=30.0, pursuer=False)
    assert f.engaged.sum() == 0
    res = fit_lstsq_arrays(f.x, 0.1, x_p=f.x_p)
    assert res.k_p is None and not res.k_p_identifiable and res.stderr["k_p"] is None
    assert any("k_p not identifiable" in m for m in res.messages)
    assert max(_rel(res, ("k_s", "k_a", "k_g")).values()) < 0.02
    res2 = fit_lstsq_arrays(f.x, 0.1, x_p=None)
    assert res2.k_p is None and "no pursuer track" in res2.messages[0]


@pytest.mark.parametrize("graph, wrong_graph", [("knn:3", "undirected"), ("sknn:2", "knn:2")])
def test_knn_graphs(graph, wrong_graph):
    f = synthetic.flock_tracks(seed=2, n=8, duration=30.0, graph=graph)
    res = fit_lstsq_arrays(f.x, 0.1, x_p=f.x_p, graph=graph)
    assert max(_rel(res).values()) < 0.02
    wrong = fit_lstsq_arrays(f.x, 0.1, x_p=f.x_p, graph=wrong_graph)
    assert wrong.r_squared < res.r_squared


@pytest.mark.slow
def test_noisy_tracks_defeat_equation_error_least_squares():
    """Honest limit (docs/identification.md): with 0.1 m noise at 10 Hz, least squares on
    differenced tracks attenuates the gains far beyond 15 %, whatever the smoothing; the
    gradient (output-error) fit is the method for noisy tracks."""
    f = synthetic.flock_tracks(seed=0, n=16, duration=60.0)
    x = synthetic.add_noise(f.x, 0.1, seed=1)
    xp = synthetic.add_noise(f.x_p, 0.1, seed=2)
    for w in (None, 11, 21):
        res = fit_lstsq_arrays(x, 0.1, x_p=xp, smoothing=Smoothing(w, 3) if w else None)
        assert max(_rel(res).values()) > 0.5
        assert res.r_squared < 0.1  # the acceleration noise swamps the model
    assert any("not a valid gain" in m for m in res.messages)  # SG 21 gives k_s, k_a < 0
