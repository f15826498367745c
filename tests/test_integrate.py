"""Integrators and rollouts: reference agreement, physics of eq. (4), recording, retrace guard."""
import numpy as np
import pytest
import jax
import jax.numpy as jnp

from jaxflock import FlockParams, SimConfig, flocks, metrics
from jaxflock.integrate import TRACE_COUNT, flock_rollout, rollout

import reference_numpy as ref

P = FlockParams.paper()


def pdict(p):
    return {f: np.asarray(getattr(p, f), float) for f in FlockParams.field_names()}


def test_euler_rollout_matches_reference_with_moving_pursuer():
    rng = np.random.default_rng(3)
    x = rng.uniform(-8, 8, (8, 3))
    v = rng.normal(size=(8, 3)) * 0.3 + np.array([1.0, 0, 0])
    x_p, v_p = np.array([-12.0, 0.0, 0.0]), np.array([2.0, 0.0, 0.0])  # drives into the flock
    got_x, got_v = flock_rollout(x, v, P, steps=60, dt=0.05, x_p=x_p, v_p=v_p)
    want_x, want_v = ref.euler_rollout(x, v, pdict(P), 60, 0.05, x_p, v_p)
    np.testing.assert_allclose(got_x, want_x, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(got_v, want_v, rtol=1e-10, atol=1e-10)
    # the pursuer did act: the run differs from one without it
    free_x, _ = ref.euler_rollout(x, v, pdict(P), 60, 0.05)
    assert np.max(np.abs(free_x - want_x)) > 1e-2


@pytest.mark.parametrize("integrator", ["rk4", "euler"])
def test_k_g_alone_relaxes_to_v_d_at_rate_k_g(integrator):
    p = P.replace(k_s=0.0, k_a=0.0, k_p=0.0, v_d=np.array([1.0, -0.5, 0.0]))
    v0 = np.array([[3.0, 2.0, -1.0], [0.0, 0.0, 0.0]])
    x0 = np.array([[0.0, 0.0, 0.0], [100.0, 0.0, 0.0]])
    dt, steps = 0.05, 200
    _, v = flock_rollout(x0, v0, p, steps=steps, dt=dt, integrator=integrator)
    exact = p.v_d + (v0 - p.v_d) * np.exp(-p.k_g * dt * steps)
    if integrator == "rk4":
        np.testing.assert_allclose(v, exact, rtol=1e-9, atol=1e-9)
    else:  # Euler's exact discrete solution, and first-order close to the exponential
        discrete = p.v_d + (v0 - p.v_d) * (1 - p.k_g * dt) ** steps
        np.testing.assert_allclose(v, discrete, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(v, exact, atol=0.5 * p.k_g * dt * np.abs(v0 - p.v_d).max())


def test_rk4_is_fourth_order():
    x, m = flocks.dense(5, 5.0)
    x = x + np.random.default_rng(0).normal(0, 1.0, x.shape)
    v = np.tile([1.0, 0.0, 0.0], (5, 1)) + 0.2
    ref_x, _ = flock_rollout(x, v, P, steps=800, dt=0.005, integrator="rk4")
    errs = []
    for dt, steps in ((0.2, 20), (0.1, 40)):
        xx, _ = flock_rollout(x, v, P, steps=steps, dt=dt, integrator="rk4")
        errs.append(np.max(np.abs(np.asarray(xx) - np.asarray(ref_x))))
    order = np.log2(errs[0] / errs[1])
    assert 3.5 < order < 4.6, (errs, order)


def test_two_birds_settle_at_R_safe():
    x = np.array([[0.0, 0.0, 0.0], [11.0, 3.0, 0.0]])
    v = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    xf, vf = flock_rollout(x, v, P, steps=8000, dt=0.05)
    d = np.linalg.norm(np.asarray(xf[1] - xf[0]))
    assert abs(d - P.R_safe) < 1e-3, d
    np.testing.assert_allclose(vf, np.tile(P.v_d, (2, 1)), atol=1e-4)


def test_flock_alone_converges_to_v_d_and_stays_connected():
    x, mask = flocks.dense(16, 6.0, n_max=20)
    key = jax.random.PRNGKey(1)
    x = flocks.perturb(key, x, mask, sigma=1.0)
    v = np.where(mask[:, None], np.array([1.0, 0, 0]) + 0.5 * np.random.default_rng(2).normal(size=(20, 3)), 0)
    cfg = SimConfig(n_max=20, steps=6000, dt=0.05, stride=50)
    xf, vf, traj = rollout(x, v, P, cfg, mask=mask)
    vs = np.asarray(traj.v)[:, mask]
    # undirected graph: v_cg obeys dv_cg/dt = k_g (v_d - v_cg) exactly (eq. 14, f = 0)
    cg_err = np.linalg.norm(vs.mean(1) - P.v_d, axis=-1)
    np.testing.assert_allclose(cg_err[1:], cg_err[0] * (1 - P.k_g * 0.05) ** (50 * np.arange(1, len(cg_err))),
                               rtol=1e-6, atol=1e-12)
    # every bird converges to v_d (the slow shape modes set the pace)
    err = np.max(np.linalg.norm(vs - P.v_d, axis=-1), axis=1)
    assert err[-1] < 1e-2 and err[-1] < err[len(err) // 2] / 3, (err[-1], err[len(err) // 2])
    comps = jax.vmap(lambda xx: metrics.n_components(xx, P.R_com, mask))(traj.x)
    assert int(np.max(comps)) == 1
    assert np.all(np.isfinite(traj.x))
    # padded birds neither move nor get a velocity
    assert np.all(np.asarray(traj.x)[:, ~mask] == np.asarray(x)[~mask][None])
    assert np.all(np.asarray(vf)[~mask] == 0)


def test_recording_layout_and_consistency():
    x, mask = flocks.dense(6, 5.0)
    v = np.tile(P.v_d, (6, 1))
    cfg = SimConfig(n_max=6, steps=47, dt=0.1, stride=10)
    xf, vf, traj = rollout(x, v, P, cfg, x_p=np.array([-15.0, 0, 0]), v_p=np.array([1.5, 0, 0]))
    assert traj.x.shape == (5, 6, 3) and traj.t.shape == (5,)
    np.testing.assert_allclose(traj.t, np.arange(5) * 1.0)
    np.testing.assert_allclose(traj.x[0], x)
    np.testing.assert_allclose(traj.x_p[2], [-15.0 + 1.5 * 2.0, 0, 0], atol=1e-12)
    # 40 recorded steps then 7 more equal 47 steps in one go
    x40, _ = flock_rollout(x, v, P, steps=40, dt=0.1, x_p=np.array([-15.0, 0, 0]), v_p=np.array([1.5, 0, 0]))
    np.testing.assert_allclose(traj.x[4], x40, rtol=1e-12, atol=1e-12)
    x47, _ = flock_rollout(x, v, P, steps=47, dt=0.1, x_p=np.array([-15.0, 0, 0]), v_p=np.array([1.5, 0, 0]))
    np.testing.assert_allclose(xf, x47, rtol=1e-12, atol=1e-12)


def test_retrace_guard_three_params_compile_once():
    x, mask = flocks.dense(7, 5.0, n_max=8)
    v = np.where(mask[:, None], np.array([1.0, 0, 0]), 0.0)
    cfg = SimConfig(n_max=8, steps=13, dt=0.05, stride=13)
    params = [P, P.replace(k_a=0.3), P.replace(k_p=np.float64(20.0), v_d=np.array([0.0, 2.0, 0.0]))]
    before = TRACE_COUNT["rollout"]
    outs = [rollout(x, v, p, cfg, mask=mask)[1] for p in params]
    assert TRACE_COUNT["rollout"] - before == 1
    # and the three runs really used their own parameters
    assert not np.allclose(outs[0], outs[2])


def test_vmap_over_params_and_states_matches_single_runs():
    x, mask = flocks.dense(5, 5.0)
    xs = np.stack([x, x + 1.0, x * 1.1])
    vs = np.tile(P.v_d, (3, 5, 1))
    ks = jnp.array([0.01, 0.02, 0.04])
    run = jax.vmap(lambda xx, vv, k: flock_rollout(xx, vv, P.replace(k_s=k), steps=30, dt=0.05))
    bx, _ = run(xs, vs, ks)
    for i in range(3):
        sx, _ = flock_rollout(xs[i], vs[i], P.replace(k_s=float(ks[i])), steps=30, dt=0.05)
        np.testing.assert_allclose(bx[i], sx, rtol=1e-12, atol=1e-12)
