"""Algorithm 2: samples lie in X_p (eq. 13), waypoints have rho > 0, descend, are delta_w apart."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, flocks
from jaxflock.herding import HerdParams, MWaypointParams, geometry, waypoints

P = FlockParams.paper()


def _flock(n=16, cg=(-300.0, 3.0, 0.0), seed=0):
    x, mask = flocks.dense(n, 3.0)
    x = flocks.perturb(jax.random.PRNGKey(seed), x, mask, 0.8)
    return jnp.asarray(np.asarray(x) + np.asarray(cg)[None]), jnp.asarray(mask)


@pytest.mark.parametrize("sample_3d", [False, True])
def test_samples_in_X_p(sample_3d):
    x, mask = _flock()
    R_min = 5.0
    s, ok, _ = waypoints.sample_X_p(jax.random.PRNGKey(1), x, mask, R_min, P.R_fear, 2000,
                                    z_half=P.R_fear, sample_3d=sample_3d)
    s, ok = np.asarray(s), np.asarray(ok)
    xb = np.asarray(x)[np.asarray(mask)]
    d = np.linalg.norm(s[:, None, :] - xb[None], axis=-1).min(1)  # independent recomputation
    np.testing.assert_array_equal(ok, (d >= R_min) & (d <= P.R_fear))
    assert ok.sum() > 100
    if not sample_3d:
        np.testing.assert_allclose(s[:, 2], xb[:, 2].mean())
    else:
        assert np.ptp(s[ok, 2]) > 10  # samples really spread in altitude


@pytest.mark.parametrize("side", [1.0, -1.0])
@pytest.mark.parametrize("delta_w", [2.0, 4.0, 8.0])
def test_waypoints_separation_and_order(side, delta_w):
    cg = np.array([-300.0, side * 3.0, 0.0])
    x, mask = _flock(cg=cg)
    hp = HerdParams.calibrated(R_min=5.0)
    wp = MWaypointParams.calibrated(delta_w=delta_w)
    x_cg = jnp.asarray(cg)
    sigma = geometry.sigma0(x_cg, side, hp.R_PZ + hp.s, P.v_d)
    W, valid, rho = waypoints.select_waypoints(jax.random.PRNGKey(3), x, mask, x_cg, side, sigma,
                                               P, hp, wp, 5, 400)
    W, valid, rho = np.asarray(W) + cg, np.asarray(valid), np.asarray(rho)
    k = int(valid.sum())
    assert k >= 2
    assert valid[:k].all() and not valid[k:].any()  # the valid ones come first
    assert (rho[:k] > 0).all() and np.all(np.diff(rho[:k]) <= 0)  # rho > 0, descending
    for i in range(k):
        for j in range(i):
            assert np.linalg.norm(W[i] - W[j]) > delta_w
    xb = np.asarray(x)[np.asarray(mask)]
    d = np.linalg.norm(W[:k, None] - xb[None], axis=-1).min(1)
    assert (d >= 5.0).all() and (d <= P.R_fear).all()
    # every waypoint pushes towards the chosen locus: it sits on the far side of the flock
    assert np.all(side * (W[:k, 1] - cg[1]) < 0)
    # independent rho at the waypoints
    r2 = sigma * geometry.rho(jnp.asarray(W[:k]), x, mask, x_cg, side, hp.R_PZ + hp.s, P.v_d,
                              P.k_g, P.k_p, P.R_fear)
    np.testing.assert_allclose(r2, rho[:k], rtol=1e-9)


def test_no_valid_waypoint_when_the_push_cannot_win():
    """Inside the cone of eq. (18) (flock almost at the PZ, far from the locus), no sample has
    rho > 0: Alg. 2 returns an empty, fully masked set."""
    cg = np.array([-40.0, 0.5, 0.0])
    x, mask = _flock(cg=cg)
    hp = HerdParams.calibrated(R_min=8.0)
    x_cg = jnp.asarray(cg)
    _, valid, _ = waypoints.select_waypoints(jax.random.PRNGKey(0), x, mask, x_cg, 1.0, 1.0, P,
                                             hp, MWaypointParams.calibrated(), 5, 400)
    assert not np.asarray(valid).any()


def test_n_eval_keeps_the_first_accepted_samples_in_order():
    """Alg. 2 with n_eval equals Alg. 2 run on exactly the first n_eval samples that lie in X_p."""
    import numpy as np
    import jax.numpy as jnp
    from jaxflock import FlockParams, flocks
    from jaxflock.herding import HerdParams, MWaypointParams, geometry
    from jaxflock.herding.waypoints import sample_X_p, select_waypoints

    p, hp, wp = FlockParams.paper(), HerdParams.calibrated(), MWaypointParams.calibrated()
    R_div = hp.R_PZ + hp.s
    rng = np.random.default_rng(11)
    checked = 0
    for _ in range(6):
        x, m = flocks.dense(int(rng.integers(5, 16)), 5.0, n_max=16)
        x = x + rng.normal(0, 1.0, x.shape) + np.array([-300.0, rng.uniform(-20, 20), 0.0])
        cg = x[m].mean(0)
        side = float(geometry.choose_side(jnp.asarray(cg), jnp.asarray(p.v_d)))
        sig = float(geometry.sigma0(jnp.asarray(cg), side, R_div, jnp.asarray(p.v_d)))
        u = rng.uniform(size=(200, 2))
        _, ok, _ = sample_X_p(None, x, m, hp.R_min, p.R_fear, 200, wp.z_half, False, u=u)
        first = np.flatnonzero(np.asarray(ok))[:20]
        if len(first) < 20:
            continue
        a = select_waypoints(None, x, m, cg, side, sig, p, hp, wp, 5, 200, False, u=u, n_eval=20)
        b = select_waypoints(None, x, m, cg, side, sig, p, hp, wp, 5, 20, False, u=u[first],
                             n_eval=None)
        for aa, bb in zip(a, b):
            np.testing.assert_array_equal(np.asarray(aa), np.asarray(bb))
        checked += int(np.sum(np.asarray(a[1])))
    assert checked >= 6  # real waypoints were compared, not empty sets
