"""Closed forms of Sections IV and VI (jaxflock.theory) against hand-computed values, the
paper's own numbers, the force balances they come from, and the geometry of Theorem 2."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, theory
from jaxflock.params import ParameterError


def test_eq11_eq12_table_I_match_paper():
    b = theory.approach_bounds(FlockParams.paper(), 0.5)
    # hand: sqrt(0.25 * 10 / (0.875 * 0.02 * 5)) = sqrt(28.5714...) ; (10 / (0.04 * 26/27))^(1/3)
    assert float(b.r_min_dense) == pytest.approx(math.sqrt(2.5 / 0.0875), rel=1e-12)
    assert float(b.r_min_sparse) == pytest.approx((270.0 / 1.04) ** (1 / 3), rel=1e-12)
    assert float(b.r_min_dense) == pytest.approx(5.345, abs=5e-4)
    assert float(b.r_min_sparse) == pytest.approx(6.379, abs=5e-4)
    # the paper prints 5.34 m (5.345 truncated) and 6.4 m (6.379 rounded), Section VIII
    assert math.floor(float(b.r_min_dense) * 100) / 100 == theory.PAPER_R_MIN_DENSE
    assert round(float(b.r_min_sparse), 1) == theory.PAPER_R_MIN_SPARSE
    # both exceed R_agg = 5 m, so eq. 13 keeps them
    assert float(b.R_min_dense) == float(b.r_min_dense)
    assert float(b.R_min_sparse) == float(b.r_min_sparse)


def test_eq13_takes_R_agg_when_larger():
    p = FlockParams.paper(R_agg=6.0)
    b = theory.approach_bounds(p, 0.5)
    assert float(b.R_min_dense) == 6.0  # 5.345 < 6
    assert float(b.R_min_sparse) == pytest.approx(6.3794, abs=1e-4)  # 6.379 > 6


def test_other_hand_values():
    # c = 0.2, k_p = k_s = R_safe = 1: sqrt(0.04 / 0.992)
    assert float(theory.r_min_dense(1.0, 1.0, 1.0, 0.2)) == pytest.approx(math.sqrt(0.04 / 0.992))
    # R_com = 2 R_safe: (k_p / (2 k_s * 7/8))^(1/3) = (8/14 * 7)^(1/3) = 4^(1/3) for k_p = 7, k_s = 1
    assert float(theory.r_min_sparse(7.0, 1.0, 1.0, 2.0)) == pytest.approx(4.0 ** (1 / 3))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bounds_solve_their_force_balances(seed):
    rng = np.random.default_rng(seed)
    k_p, k_s, R_safe = rng.uniform(1, 50), rng.uniform(0.005, 0.1), rng.uniform(2, 10)
    R_com, c = R_safe * rng.uniform(1.5, 4), rng.uniform(0.1, 0.9)
    r = float(theory.r_min_dense(k_p, k_s, R_safe, c))
    # Fig. 4(b): evasion k_p / r^2 equals the repulsion of the neighbour at c R_safe
    assert k_p / r**2 == pytest.approx(k_s * abs(c * R_safe * (1 - R_safe**3 / (c * R_safe) ** 3)))
    r = float(theory.r_min_sparse(k_p, k_s, R_safe, R_com))
    # Fig. 5(b): edge component of the evasion equals the cohesion of an edge stretched to R_com
    assert k_p / r**2 * R_com / (2 * r) == pytest.approx(k_s * (1 - R_safe**3 / R_com**3) * R_com)


def test_jax_transformations():
    # d/dk_p sqrt(a k_p) = r / (2 k_p); vmap over c; jit
    g = jax.grad(lambda kp: theory.r_min_dense(kp, 0.02, 5.0, 0.5))(10.0)
    assert float(g) == pytest.approx(float(theory.r_min_dense(10.0, 0.02, 5.0, 0.5)) / 20.0)
    cs = jnp.array([0.25, 0.5, 0.75])
    out = jax.vmap(lambda c: theory.r_min_dense(10.0, 0.02, 5.0, c))(cs)
    ref = [float(theory.r_min_dense(10.0, 0.02, 5.0, float(c))) for c in cs]
    np.testing.assert_allclose(np.asarray(out), ref, rtol=1e-12)
    p = FlockParams.paper()
    gp = jax.grad(lambda q: theory.approach_bounds(q, 0.5).r_min_sparse)(p)
    # r ~ k_p^(1/3): d r / d k_p = r / (3 k_p)
    assert float(gp.k_p) == pytest.approx(6.379355554244853 / 30.0, rel=1e-9)
    # a traced invalid c gives NaN instead of a silent number
    bad = jax.jit(lambda c: theory.r_min_dense(10.0, 0.02, 5.0, c))(1.5)
    assert np.isnan(float(bad))


@pytest.mark.parametrize("kwargs, match", [
    (dict(k_p=10.0, k_s=0.02, R_safe=5.0, c=0.0), "c must be in"),
    (dict(k_p=10.0, k_s=0.02, R_safe=5.0, c=1.0), "c must be in"),
    (dict(k_p=10.0, k_s=0.02, R_safe=5.0, c=float("nan")), "c must be finite"),
    (dict(k_p=10.0, k_s=0.0, R_safe=5.0, c=0.5), "k_s must be > 0"),
    (dict(k_p=-1.0, k_s=0.02, R_safe=5.0, c=0.5), "k_p must be >= 0"),
])
def test_invalid_inputs_raise(kwargs, match):
    with pytest.raises(ParameterError, match=match):
        theory.r_min_dense(**kwargs)


def test_invalid_sparse_and_herding_inputs_raise():
    with pytest.raises(ParameterError, match="R_com"):
        theory.r_min_sparse(10.0, 0.02, 5.0, 4.0)
    with pytest.raises(ParameterError, match="theta"):
        theory.dpmin_theorem2(30.0, 0.0, 4.0, 1.0)
    with pytest.raises(ParameterError, match="tau_e"):
        theory.dpmin_theorem2(30.0, 0.3, 0.0, 1.0)
    with pytest.raises(ParameterError, match="k_g"):
        theory.theta_max(0.1, -0.2, 1.0)


def test_eq18_hand_values_and_closed_cone():
    # rho_F / (k_g |v_d|) = 0.5: theta_max = pi/6, D = R_div * sqrt(3)
    assert float(theory.theta_max(0.1, 0.2, 1.0)) == pytest.approx(math.pi / 6)
    assert float(theory.dpmin_eq18(30.0, 0.1, 0.2, 1.0)) == pytest.approx(30.0 * math.sqrt(3))
    # the cone closes when the pursuer can cancel all of k_g v_d
    assert float(theory.dpmin_eq18(30.0, 0.3, 0.2, 1.0)) == pytest.approx(0.0, abs=1e-12)
    # larger force, shorter distance (monotone)
    d = [float(theory.dpmin_eq18(30.0, f, 0.2, 1.0)) for f in (0.02, 0.05, 0.1, 0.15)]
    assert all(a > b for a, b in zip(d, d[1:]))


def test_v_par_and_theta_below_eq19():
    # F_p / k_g = 0.5 m/s normal to v_d = 1 m/s
    assert float(theory.v_par_norm(1.0, 0.1, 0.2)) == pytest.approx(math.sqrt(1.25))
    th = float(theory.theta_from_force(1.0, 0.1, 0.2))
    assert th == pytest.approx(math.acos(1.0 / math.sqrt(1.25)))
    assert th == pytest.approx(math.atan(0.5))
    # Section VII-A egrets: v_d^par = [-7.5, 7.5, 0] has 45 deg to -x; the paper's |F_p| = 7.8
    # with k_g = 1.5 is |[1.5, 5, 0]| * 1.5 = 7.83
    assert 1.5 * math.hypot(1.5, 5.0) == pytest.approx(7.8, abs=0.05)


def test_theorem2_reduces_to_eq18_and_matches_pulsed_geometry():
    R_div, rho, k_g, v = 30.0, 0.1, 0.2, 1.0
    th_max = float(theory.theta_max(rho, k_g, v))
    # "we recover (18) if we set tau_f = 0 and theta = theta_max"
    assert float(theory.dpmin_theorem2(R_div, th_max, 4.0, 0.0)) == pytest.approx(
        float(theory.dpmin_eq18(R_div, rho, k_g, v)))
    # Fig. 10, walked pulse by pulse: engage tau_e at speed |v_par| and angle theta, then fly
    # tau_f along v_d, until the lateral shift reaches R_div (an integer number of pulses).
    F, tau_e, tau_f = 0.1, 4.0, 2.5
    th = float(theory.theta_from_force(v, F, k_g))
    vp = float(theory.v_par_norm(v, F, k_g))
    shift = vp * tau_e * math.sin(th)
    pulses = 7
    R_div = pulses * shift
    along = pulses * (vp * tau_e * math.cos(th) + v * tau_f)
    assert float(theory.dpmin_theorem2(R_div, th, tau_e, tau_f)) == pytest.approx(along)
