"""Gradient-based (multiple-shooting) fitting through the simulator, on synthetic tracks."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock.dynamics import acceleration_T
from jaxflock.identify import gradient as G
from jaxflock.identify import synthetic
from jaxflock.identify.tracks import Smoothing
from jaxflock.params import PAPER_TABLE_I

TRUE = synthetic.TRUE_PARAMS
TRUE_VEC = np.array([TRUE["k_s"], TRUE["k_a"], TRUE["k_g"], TRUE["k_p"]])


def _phi_paper(x, dt):
    v_cg = np.diff(x.mean(1), axis=0).mean(0) / dt
    return jnp.asarray(G.from_params(PAPER_TABLE_I["k_s"], PAPER_TABLE_I["k_a"],
                                     PAPER_TABLE_I["k_g"], PAPER_TABLE_I["k_p"], v_cg))


def _rel(phi):
    return np.abs(np.exp(np.asarray(phi)[:4]) - TRUE_VEC) / TRUE_VEC


@pytest.fixture(scope="module")
def flock():
    return synthetic.flock_tracks(seed=0, n=8, duration=30.0)


def test_noise_free_recovery_within_5_percent_from_table_one(flock):
    """Start from Table I (k_p 3x too small, k_g 2x): Adam + LM reach the true gains."""
    data = G.make_shooting_data(flock.x, 0.1, x_p=flock.x_p, segment=20)
    cfg = G.GradientConfig(dt=0.1, steps=100, substeps=4, integrator="euler", polish=6)
    phi0 = _phi_paper(flock.x, 0.1)
    res = G.fit_jit(phi0, data, cfg)
    rel = _rel(res.phi)
    assert rel.max() < 0.05, rel
    np.testing.assert_allclose(np.asarray(res.phi)[4:], TRUE["v_d"], atol=0.05)
    curve = np.asarray(res.loss_curve)
    assert curve[-1] < 0.05 * curve[0]  # Adam made real progress
    assert float(res.loss) <= curve[-1] * (1 + 1e-9)  # LM did not undo it
    assert np.all(np.isfinite(np.asarray(res.stderr)))
    # the truth lies within a few Gauss-Newton standard errors (noise-free: tiny, so loose)
    assert np.all(np.asarray(res.stderr)[:4] < 0.05 * TRUE_VEC)


def test_batched_loss_and_gradient_match_per_flock():
    """A flock's loss and gradient do not depend on the batch it is evaluated in."""
    flocks = [synthetic.flock_tracks(seed=s, n=4, duration=8.0) for s in (3, 4)]
    datas = [G.make_shooting_data(f.x, 0.1, x_p=f.x_p, segment=10) for f in flocks]
    cfg = G.GradientConfig(dt=0.1, substeps=2, integrator="euler")
    phi0s = [_phi_paper(f.x, 0.1) for f in flocks]
    vg = jax.jit(jax.value_and_grad(G.loss_fn), static_argnums=2)
    lb, gb = jax.jit(jax.vmap(jax.value_and_grad(G.loss_fn), in_axes=(0, 0, None)),
                     static_argnums=2)(jnp.stack(phi0s), G.stack(datas), cfg)
    for b, (p0, d) in enumerate(zip(phi0s, datas)):
        l1, g1 = vg(p0, d, cfg)
        assert float(lb[b]) == pytest.approx(float(l1), rel=1e-10)
        np.testing.assert_allclose(np.asarray(gb[b]), np.asarray(g1), rtol=1e-8, atol=1e-14)
        assert np.all(np.isfinite(np.asarray(g1))) and float(jnp.max(jnp.abs(g1))) > 0


@pytest.mark.slow
def test_batched_fit_matches_sequential_fits():
    flocks = [synthetic.flock_tracks(seed=s, n=4, duration=8.0) for s in (3, 4)]
    datas = [G.make_shooting_data(f.x, 0.1, x_p=f.x_p, segment=10) for f in flocks]
    cfg = G.GradientConfig(dt=0.1, steps=15, substeps=2, integrator="euler", polish=2)
    phi0s = [_phi_paper(f.x, 0.1) for f in flocks]
    batch = G.fit_batch(jnp.stack(phi0s), G.stack(datas), cfg)
    for b, (p0, d) in enumerate(zip(phi0s, datas)):
        one = G.fit_jit(p0, d, cfg)
        np.testing.assert_allclose(np.asarray(batch.phi[b]), np.asarray(one.phi), rtol=1e-6,
                                   atol=1e-8)
        np.testing.assert_allclose(np.asarray(batch.loss_curve[b]), np.asarray(one.loss_curve),
                                   rtol=1e-6)


def test_soft_relaxation_tends_to_the_exact_model():
    rng = np.random.default_rng(0)
    p = synthetic.true_params()
    pj = jax.tree_util.tree_map(jnp.asarray, p)
    xT = jnp.asarray(rng.uniform(-12, 12, (3, 10)))
    vT = jnp.asarray(rng.normal(0, 1, (3, 10)))
    x_p, v_p = jnp.asarray([14.0, 0.0, 0.0]), jnp.asarray([-2.0, 0.0, 0.0])
    mask = jnp.ones(10, bool)
    exact = acceleration_T(xT, vT, x_p, v_p, pj, mask)
    soft = jax.jit(G.soft_acceleration_T)
    errs = [float(jnp.max(jnp.abs(soft(xT, vT, x_p, v_p, pj, mask, w) - exact)))
            for w in (1.0, 0.1, 1e-3)]
    assert errs[2] < 1e-6 < errs[0] and errs[1] < errs[0]


@pytest.mark.slow
def test_rk4_model_noise_free_recovery(flock):
    """The RK4 path of the fit (about 8x slower than Euler x4 on CPU; same accuracy here)."""
    data = G.make_shooting_data(flock.x, 0.1, x_p=flock.x_p, segment=20)
    cfg = G.GradientConfig(dt=0.1, steps=60, substeps=1, integrator="rk4", polish=4)
    res = G.fit_jit(_phi_paper(flock.x, 0.1), data, cfg)
    assert _rel(res.phi).max() < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("integrator, substeps", [("euler", 4)])
def test_noisy_recovery_within_15_percent(integrator, substeps):
    """16 birds, 60 s at 10 Hz, 0.1 m position noise on birds and pursuer: Savitzky-Golay
    (21 samples, order 3) for the segment-start estimates, free segment-start states."""
    f = synthetic.flock_tracks(seed=0, n=16, duration=60.0)
    x = synthetic.add_noise(f.x, 0.1, seed=1)
    xp = synthetic.add_noise(f.x_p, 0.1, seed=2)
    data = G.make_shooting_data(x, 0.1, x_p=xp, segment=20, smoothing=Smoothing(21, 3))
    cfg = G.GradientConfig(dt=0.1, steps=100, substeps=substeps, integrator=integrator,
                           polish=8)
    res = G.fit_jit(_phi_paper(x, 0.1), data, cfg)
    rel = _rel(res.phi)
    assert rel.max() < 0.15, rel
    # the errors are consistent with the reported standard errors (within 3 sigma)
    err = np.abs(np.exp(np.asarray(res.phi)[:4]) - TRUE_VEC)
    assert np.all(err < 3 * np.asarray(res.stderr)[:4] + 1e-3 * TRUE_VEC), (err, res.stderr)
    assert float(np.sqrt(res.loss)) == pytest.approx(0.1, rel=0.2)  # residual ~ the noise


@pytest.mark.slow
def test_fixed_initial_states_are_biased_under_noise():
    """Without free segment-start states, noisy starts bias the gains (errors in variables)."""
    f = synthetic.flock_tracks(seed=0, n=16, duration=60.0)
    x = synthetic.add_noise(f.x, 0.1, seed=1)
    xp = synthetic.add_noise(f.x_p, 0.1, seed=2)
    data = G.make_shooting_data(x, 0.1, x_p=xp, segment=20, smoothing=Smoothing(21, 3))
    cfg = G.GradientConfig(dt=0.1, steps=100, substeps=4, integrator="euler", polish=8,
                           free_initial=False)
    res = G.fit_jit(_phi_paper(x, 0.1), data, cfg)
    assert _rel(res.phi).max() > 0.15


@pytest.mark.slow
def test_bootstrap_over_segments_spreads_around_the_fit():
    f = synthetic.flock_tracks(seed=5, n=4, duration=20.0)
    x = synthetic.add_noise(f.x, 0.05, seed=6)
    data = G.make_shooting_data(x, 0.1, x_p=f.x_p, segment=10)
    cfg = G.GradientConfig(dt=0.1, steps=40, substeps=2, integrator="euler", polish=3)
    phi0 = _phi_paper(x, 0.1)
    best = G.fit_jit(phi0, data, cfg)
    boots = np.asarray(G.bootstrap_segments(jax.random.PRNGKey(0), phi0, data, cfg, n_boot=6))
    assert boots.shape == (6, 7) and np.all(np.isfinite(boots))
    spread = boots.std(0)
    assert np.all(spread[:4] > 0)  # resampling segments changes the estimates
    # the bootstrap centre is near the full-data fit (within 4 bootstrap spreads)
    assert np.all(np.abs(boots.mean(0) - np.asarray(best.phi)) < 4 * spread + 1e-6)
