"""Fig. 16 : Fig. 17 and Fig. 17 : Fig. 18 (issue 3): rho_F of eq. (18) (``push_bound``) against
an independent reference, and analysis/preset_ratios.py: the ratio of the best pushes predicts
the ratio of the herding distances, the compact Table I flock gives 16:17 ~ 4.3 with 17:18 ~ 1.7,
a flock spaced at R_safe (sknn:3) gives 16:17 ~ 2.8 with 17:18 ~ 4.2."""
import os
import subprocess
import sys

import numpy as np
import pytest

from jaxflock.herding.geometry import push_bound

from jaxflock.analysis import ratios as pr

_PATH = os.path.join(os.path.dirname(__file__), os.pardir, "analysis", "preset_ratios.py")

K_P, R_FEAR = 10.0, 10.0


def _reference_push(x, R_min, n_pts=400_000, seed=0):
    """Eq. (14) by hand at uniform random points of the plane, kept if in X_p (eq. 13)."""
    rng = np.random.default_rng(seed)
    lo = x[:, :2].min(0) - R_FEAR
    hi = x[:, :2].max(0) + R_FEAR
    p = np.column_stack([rng.uniform(lo[0], hi[0], n_pts), rng.uniform(lo[1], hi[1], n_pts),
                         np.full(n_pts, x[:, 2].mean())])
    best = 0.0
    for s in range(0, n_pts, 50_000):
        q = p[s:s + 50_000]
        r = x[None, :, :] - q[:, None, :]
        d = np.sqrt((r ** 2).sum(-1))
        keep = (d.min(1) >= R_min) & (d.min(1) <= R_FEAR)
        w = np.where(d < R_FEAR, 1.0 / np.maximum(d, 1e-9) ** 3, 0.0)
        F = K_P / len(x) * (w[..., None] * r).sum(1)
        f = np.linalg.norm(F, axis=1)[keep]
        if f.size:
            best = max(best, float(f.max()))
    return best


def test_push_bound_single_bird_is_kp_over_rmin_squared():
    x = np.array([[0.013, 0.027, 2.0]])
    for R_min in (5.0, 8.0):
        rho, at = push_bound(x, None, K_P, R_FEAR, R_min)
        assert rho == pytest.approx(K_P / R_min**2, rel=0.02)
        assert rho <= K_P / R_min**2 * (1 + 1e-12)  # X_p excludes anything closer
        assert np.linalg.norm(at - x[0]) >= R_min
        assert at[2] == pytest.approx(2.0)


def test_push_bound_matches_reference_on_random_flocks():
    rng = np.random.default_rng(3)
    for n in (3, 7, 12):
        x = np.column_stack([rng.uniform(-6, 6, (n, 2)), np.zeros(n)])
        pad = np.vstack([x, np.full((2, 3), 99.0)])  # junk rows behind a mask
        mask = np.r_[np.ones(n, bool), np.zeros(2, bool)]
        for R_min in (5.0, 8.0):
            rho, at = push_bound(pad, mask, K_P, R_FEAR, R_min)
            ref = _reference_push(x, R_min)
            # the 5 cm grid is never worse than 400 000 random points by more than its error
            assert rho >= 0.99 * ref
            assert rho == pytest.approx(ref, rel=0.015)
            d = np.linalg.norm(x - at, axis=1)
            assert R_min <= d.min() <= R_FEAR


def test_push_bound_errors():
    with pytest.raises(ValueError, match="R_min"):
        push_bound(np.zeros((2, 3)), None, K_P, R_FEAR, 12.0)
    with pytest.raises(ValueError, match="at least one bird"):
        push_bound(np.zeros((2, 3)), np.zeros(2, bool), K_P, R_FEAR, 5.0)


@pytest.fixture(scope="module")
def study():
    return pr.study(["undirected", "sknn:3"], seeds=[0])


def test_compact_flock_ratios(study):
    s = study["graphs"]["undirected"]
    assert s["successes"] == s["runs"] == 3 and s["fragmented"] == 0
    assert s["spacing_m"] < 3.0  # cohesion wins over R_safe with R_com = 15 m
    assert s["ratio_16_17"] > 3.7  # paper: 2.6
    assert 1.3 < s["ratio_17_18"] < 2.2  # paper: 1.8


def test_flock_spaced_at_r_safe_gives_the_papers_16_17(study):
    s = study["graphs"]["sknn:3"]
    assert s["successes"] == s["runs"] == 3 and s["fragmented"] == 0
    # the Fig. 16-17 flock is relaxed on its own graph: adjacent birds near R_safe = 5 m
    assert 4.5 < s["spacing_m"] < 5.3
    assert 2.3 < s["ratio_16_17"] < 3.2  # paper: 2.6
    assert s["ratio_17_18"] > 3.2  # ... and then Fig. 17 : 18 is far from the paper's 1.8


def test_best_push_ratio_predicts_distance_ratio(study):
    for r in study["rows"]:
        assert r["ratio_16_17"] == pytest.approx(r["rho_ratio"], rel=0.2), r
    u, s = study["graphs"]["undirected"], study["graphs"]["sknn:3"]
    assert u["rho_ratio"] > 1.3 * s["rho_ratio"]


def test_cli_bad_graph_exits_2():
    proc = subprocess.run([sys.executable, _PATH, "--graphs", "knn:x", "--seeds", "1"],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    lines = [ln for ln in proc.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and "graph must be" in lines[0], proc.stderr
