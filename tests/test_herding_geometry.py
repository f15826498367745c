"""Section II-C objective geometry and eq. (14)-(17): loci, side, sign convention of rho."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, flocks
from jaxflock.dynamics import acceleration
from jaxflock.herding import geometry

P = FlockParams.paper()  # v_d = 1 m/s north
R_DIV = 30.0


def _flock(cg, n=16):
    x, mask = flocks.dense(n, 3.0)
    x = np.asarray(x) + np.asarray(cg)[None, :]
    return jnp.asarray(x), jnp.asarray(mask)


def test_axes_and_side():
    vh, vp = geometry.unit_axes(P.v_d)
    np.testing.assert_allclose(vh, [1, 0, 0])
    np.testing.assert_allclose(vp, [0, 1, 0])  # k x north = east
    assert float(geometry.choose_side(jnp.array([-300.0, 2.0, 0.0]), P.v_d)) == 1.0
    assert float(geometry.choose_side(jnp.array([-300.0, -2.0, 0.0]), P.v_d)) == -1.0
    # x_div at the flock's altitude: r_dc horizontal
    r = geometry.r_dc(jnp.array([-300.0, 2.0, 55.0]), 1.0, R_DIV, P.v_d)
    np.testing.assert_allclose(r, [300.0, 28.0, 0.0])


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_sigma_equals_side_between_the_loci(side):
    cg = jnp.array([-400.0, side * 5.0, 0.0])
    assert float(geometry.sigma0(cg, side, R_DIV, P.v_d)) == side


@pytest.mark.parametrize("side", [1.0, -1.0])
def test_rho_sign_on_both_sides(side):
    """A pursuer on the far side of the flock from the chosen locus pushes the flock towards it:
    sigma * rho > 0; the mirror position pushes it away: sigma * rho < 0 (Fig. 6a / 6b)."""
    cg = np.array([-300.0, side * 2.0, 0.0])
    x, mask = _flock(cg)
    sigma = geometry.sigma0(jnp.asarray(cg), side, R_DIV, P.v_d)
    R_F = float(np.max(np.linalg.norm(np.asarray(x)[np.asarray(mask)] - cg, axis=1)))
    behind = jnp.asarray(cg + np.array([0.0, -side * (R_F + 5.0), 0.0]))  # pushes towards locus
    ahead = jnp.asarray(cg + np.array([0.0, side * (R_F + 5.0), 0.0]))
    rho = lambda xp: float(sigma * geometry.rho(xp, x, mask, jnp.asarray(cg), side, R_DIV, P.v_d,
                                                 P.k_g, P.k_p, P.R_fear))
    assert rho(behind) > 0
    assert rho(ahead) < 0
    # no pursuer influence (far away): rho = k_g k.(r_dc x v_d) < 0 deviates away (q_k -> -a)
    far = jnp.asarray(cg + np.array([0.0, 0.0, 500.0]))
    a = side * R_DIV - cg[1]
    np.testing.assert_allclose(sigma * geometry.rho(far, x, mask, jnp.asarray(cg), side, R_DIV,
                                                    P.v_d, P.k_g, P.k_p, P.R_fear),
                               -P.k_g * abs(a), rtol=1e-12)


def test_eq16_from_the_flock_model():
    """q_k' + k_g q_k = rho (eq. 16, f = 0 for the undirected graph), with q_k' computed from
    eq. (4)-(5) through ``acceleration`` (all engaged birds closing on the pursuer)."""
    cg = np.array([-250.0, 4.0, 0.0])
    x, mask = _flock(cg)
    side = 1.0
    x_p = jnp.asarray(cg + np.array([0.0, -10.0, 0.0]))
    v = jnp.broadcast_to(jnp.asarray(P.v_d), x.shape)
    v_p = jnp.asarray(P.v_d) + jnp.array([0.0, 2.0, 0.0])  # moving east, into the flock
    a = acceleration(x, v, x_p, v_p, P, mask=mask)
    m = np.asarray(mask)
    v_cg = jnp.asarray(np.asarray(v)[m].mean(0))
    a_cg = jnp.asarray(np.asarray(a)[m].mean(0))
    x_cg = jnp.asarray(np.asarray(x)[m].mean(0))
    r = geometry.r_dc(x_cg, side, R_DIV, P.v_d)
    qk = jnp.cross(r, v_cg)[2]
    qk_dot = jnp.cross(-v_cg, v_cg)[2] + jnp.cross(r, a_cg)[2]
    rho = geometry.rho(x_p, x, mask, x_cg, side, R_DIV, P.v_d, P.k_g, P.k_p, P.R_fear)
    np.testing.assert_allclose(qk_dot + P.k_g * qk, rho, rtol=1e-9, atol=1e-12)
    assert float(rho) > 0  # and this pursuer does deviate towards the locus


def test_lateral_to_line():
    assert float(geometry.lateral_to_line(jnp.array([-100.0, 10.0, 0.0]), 1.0, R_DIV, P.v_d)) == 20
    assert float(geometry.lateral_to_line(jnp.array([-100.0, 31.0, 0.0]), 1.0, R_DIV, P.v_d)) == -1
    assert float(geometry.lateral_to_line(jnp.array([-100.0, -10.0, 0.0]), -1.0, R_DIV,
                                          P.v_d)) == 20


def test_horizontal_speed_is_the_ground_speed_of_v_d():
    """drive and mlp steer with |v_d| (horizontal); they used sqrt(|v_d|), equal only at 1 m/s."""
    rng = np.random.default_rng(3)
    for v_d in [(0.0, 2.0, 0.0), (3.0, -4.0, 0.7), *rng.normal(0, 3, (8, 3))]:
        got = float(geometry.horizontal_speed(jnp.asarray(v_d)))
        assert got == pytest.approx(np.hypot(v_d[0], v_d[1]), rel=1e-6)
