"""Evasion-response models (jaxflock/response.py) and wind (jaxflock/wind.py) against the
independent NumPy references; their invariants; gradient safety."""
import numpy as np
import pytest
import jax
import jax.numpy as jnp

from jaxflock import FlockParams
from jaxflock import response as rsp
from jaxflock import wind as wnd
from jaxflock.dynamics import evasion_T
from jaxflock.integrate import flock_rollout
from jaxflock.params import ParameterError

import reference_numpy as ref
from test_dynamics import CASES, P, pdict, relerr

RP = rsp.ResponseParams.defaults(a_max=0.3, width=1.0, rate_width=0.5)
_evasive = jax.jit(rsp.evasive_acceleration_T, static_argnums=0)
_eq5 = jax.jit(lambda xT, vT, x_p, v_p, p, mask: p.k_p * evasion_T(xT, vT, x_p, v_p, p, mask))


N_PAD = 64  # every case padded to 64 birds with the mask: one compiled program per kind/dtype


def _pad(a, fill=0.0):
    a = np.asarray(a)
    return np.concatenate([a, np.full((N_PAD - len(a),) + a.shape[1:], fill, a.dtype)])


def _model(kind, x, v, x_p, v_p, rp=RP, k_mult=None, R_mult=None, p=P):
    dtype = np.asarray(x).dtype
    n = len(x)
    pd = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), p)
    rpd = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), rp)
    km = None if k_mult is None else jnp.asarray(_pad(np.asarray(k_mult, dtype), 1.0))
    Rm = None if R_mult is None else jnp.asarray(_pad(np.asarray(R_mult, dtype), 1.0))
    mask = jnp.asarray(np.arange(N_PAD) < n)
    out = _evasive(kind, jnp.asarray(_pad(x)).T, jnp.asarray(_pad(v)).T, jnp.asarray(x_p),
                   jnp.asarray(v_p), pd, rpd, mask, km, Rm)
    out = np.asarray(out).T
    assert np.all(out[n:] == 0)  # padded birds feel nothing
    return out[:n]


def _reference(kind, x, v, x_p, v_p, rp=RP, k_mult=None, R_mult=None):
    x, v, x_p, v_p = (np.asarray(a, float) for a in (x, v, x_p, v_p))
    kp, Rf, Rs = 10.0, 10.0, 5.0
    out = []
    for i in range(len(x)):
        if kind == "saturated":
            out.append(ref.evasion_saturated(x[i], v[i], x_p, v_p, kp, Rf, Rs, float(rp.a_max)))
        elif kind == "smooth":
            out.append(ref.evasion_smooth(x[i], v[i], x_p, v_p, kp, Rf, Rs, float(rp.width),
                                          float(rp.rate_width)))
        elif kind == "heterogeneous":
            out.append(ref.evasion_heterogeneous(x[i], v[i], x_p, v_p, kp, Rf, Rs, k_mult[i],
                                                 R_mult[i]))
        else:
            out.append(kp * ref.evasion(x[i], v[i], x_p, v_p, Rf, Rs))
    return np.array(out)


@pytest.mark.parametrize("kind", ["paper", "saturated", "smooth", "heterogeneous"])
@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_response_matches_reference_on_random_states(kind, dtype, tol):
    rng = np.random.default_rng(7)
    worst, nonzero, clipped = 0.0, 0, 0
    for x, v, x_p, v_p in CASES:
        n = len(x)
        km = rng.uniform(0.3, 3.0, n) if kind == "heterogeneous" else None
        Rm = rng.uniform(0.5, 1.5, n) if kind == "heterogeneous" else None
        x, v, x_p, v_p = (np.asarray(a, dtype) for a in (x, v, x_p, v_p))
        got = _model(kind, x, v, x_p, v_p, k_mult=km, R_mult=Rm)
        assert got.dtype == dtype
        want = _reference(kind, x, v, x_p, v_p, k_mult=km, R_mult=Rm)
        if np.any(want):
            nonzero += 1
            worst = max(worst, relerr(got, want))
        else:
            assert np.all(got == 0)
        if kind == "saturated":
            free = _reference("paper", x, v, x_p, v_p)
            clipped += int(np.any(np.linalg.norm(free, axis=1) > float(RP.a_max)))
    assert worst <= tol, worst
    assert nonzero >= 10  # the cases exercise the response, not only its off branch
    if kind == "saturated":
        assert clipped >= 5  # ... and the bound


def test_paper_kind_is_eq5_bit_for_bit():
    for x, v, x_p, v_p in CASES[:12]:
        got = _model("paper", x, v, x_p, v_p)
        mask = jnp.asarray(np.arange(N_PAD) < len(x))
        want = np.asarray(_eq5(jnp.asarray(_pad(x)).T, jnp.asarray(_pad(v)).T, jnp.asarray(x_p),
                               jnp.asarray(v_p), P, mask)).T[:len(x)]
        np.testing.assert_array_equal(got, want)


def test_smooth_tends_to_paper_as_width_goes_to_zero():
    sharp = rsp.ResponseParams.defaults(width=1e-9, rate_width=1e-9)
    errs = {w: 0.0 for w in (1.0, 0.1, 1e-9)}
    for x, v, x_p, v_p in CASES:
        want = _model("paper", x, v, x_p, v_p)
        for w in errs:
            rp = rsp.ResponseParams.defaults(width=w, rate_width=w)
            errs[w] = max(errs[w], float(np.max(np.abs(_model("smooth", x, v, x_p, v_p, rp)
                                                          - want))))
    assert errs[1e-9] <= 1e-12, errs
    assert errs[1.0] > errs[0.1] > errs[1e-9]  # converges as the width shrinks
    del sharp


def test_heterogeneous_with_zero_spread_is_paper_bit_for_bit():
    rp = rsp.ResponseParams.defaults(spread=0.0, spread_R=0.0)
    for x, v, x_p, v_p in CASES[:18:3]:
        km, Rm = rsp.draw_birds(jax.random.PRNGKey(3), rp, np.ones(len(x), bool))
        np.testing.assert_array_equal(_model("heterogeneous", x, v, x_p, v_p, rp, km, Rm),
                                      _model("paper", x, v, x_p, v_p))


def test_heterogeneous_draw_distribution_and_padding():
    rp = rsp.ResponseParams.defaults(spread=0.5, spread_R=0.2)
    mask = np.arange(4000) < 3990
    km, Rm = (np.asarray(a) for a in rsp.draw_birds(jax.random.PRNGKey(11), rp, mask))
    assert np.all(km[~mask] == 1.0) and np.all(Rm[~mask] == 1.0)
    lk, lR = np.log(km[mask]), np.log(Rm[mask])
    assert abs(np.std(lk) - 0.5) < 0.03 and abs(np.median(lk)) < 0.03
    assert abs(np.std(lR) - 0.2) < 0.012
    np.testing.assert_allclose(lR, 0.4 * lk, rtol=1e-12, atol=1e-12)  # one z: bold in both
    # one in six or so bold (k_p < 0.61 k_p) and timid (> 1.65 k_p)
    assert 0.12 < np.mean(km[mask] < np.exp(-0.5)) < 0.2
    assert 0.12 < np.mean(km[mask] > np.exp(0.5)) < 0.2
    km2, _ = rsp.draw_birds(jax.random.PRNGKey(11), rp, mask)
    np.testing.assert_array_equal(km, np.asarray(km2))  # a function of the key alone


@pytest.mark.parametrize("kind", ["saturated", "smooth", "heterogeneous"])
def test_gradients_finite_at_coincidence_and_padding(kind):
    x = jnp.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [3.0, 1.0, 0.0], [0.0, 0.0, 0.0]])
    v = jnp.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.5, 0.2, 0.0], [0.0, 0.0, 0.0]])
    mask = jnp.array([True, True, True, False])
    x_p = jnp.zeros(3)  # on top of birds 0 and 1
    v_p = jnp.array([2.0, 0.0, 0.0])
    km = jnp.array([0.5, 1.0, 2.0, 1.0])

    def f(x, x_p, rp, p):
        a = rsp.evasive_acceleration_T(kind, x.T, v.T, x_p, v_p, p, rp, mask, km, km)
        return jnp.sum(a * a)

    g = jax.grad(f, argnums=(0, 1, 2, 3))(x, x_p, RP, P)
    for leaf in jax.tree_util.tree_leaves(g):
        assert np.all(np.isfinite(np.asarray(leaf)))
    if kind == "smooth":  # differentiable in the state: a nonzero gradient where eq. 5 is 0
        x2 = x.at[2].set(jnp.array([10.5, 0.0, 0.0]))  # just outside R_fear
        gx = jax.grad(f)(x2, x_p, RP, P)
        assert np.all(np.isfinite(np.asarray(gx))) and float(jnp.abs(gx[2]).max()) > 0
        grp = jax.grad(f, argnums=2)(x2, x_p, RP, P)
        assert float(jnp.abs(grp.width)) > 0


def _approach_state(n=5):
    rng = np.random.default_rng(5)
    x = rng.uniform(-6, 6, (n, 3)) * np.array([1, 1, 0.2])
    v = np.tile([1.0, 0.0, 0.0], (n, 1))
    return x, v, np.array([-14.0, 0.5, 0.0]), np.array([3.0, 0.0, 0.0])


def test_saturated_bound_holds_along_a_trajectory():
    x, v, x_p, v_p = _approach_state()
    rp = rsp.ResponseParams.defaults(a_max=0.3)
    resp = rsp.Response(params=rp, kind="saturated")
    xs, vs, xp = jnp.asarray(x), jnp.asarray(v), jnp.asarray(x_p)
    worst_free = 0.0
    for _ in range(40):  # the pursuer flies through the flock
        a = resp.acceleration(xs.T, vs.T, xp, jnp.asarray(v_p), P)
        assert float(jnp.max(jnp.linalg.norm(a, axis=0))) <= 0.3 * (1 + 1e-12)
        free = 10.0 * evasion_T(xs.T, vs.T, xp, jnp.asarray(v_p), P)
        worst_free = max(worst_free, float(jnp.max(jnp.linalg.norm(free, axis=0))))
        xs, vs = flock_rollout(xs, vs, P, 5, 0.05, x_p=xp, v_p=v_p, response=resp)
        xp = xp + 5 * 0.05 * jnp.asarray(v_p)
    assert worst_free > 0.6  # eq. (5) alone would have broken the bound


def _ref_delayed_rollout(x, v, x_p0, v_p, steps, dt, d):
    """Semi-implicit Euler of eq. (4) with the birds reacting to the pursuer d steps ago."""
    p = pdict(P)
    x, v = np.array(x, float), np.array(v, float)
    history = []
    for k in range(steps):
        history.append((x_p0 + k * dt * v_p, np.asarray(v_p, float)))
        xs, vs = ref.delayed_pursuer(history, k, d)
        v = v + dt * ref.acceleration(x, v, xs, vs, p)
        x = x + dt * v
    return x, v


@pytest.mark.parametrize("tau_r,dtype,tol", [(0.3, np.float64, 1e-9), (0.3, np.float32, 1e-4),
                                             (0.85, np.float64, 1e-9)])
def test_delayed_matches_reference_rollout(tau_r, dtype, tol):
    x, v, x_p, v_p = _approach_state()
    resp = rsp.Response(params=rsp.ResponseParams.defaults(tau_r=tau_r), kind="delayed")
    steps, dt = 120, 0.05
    got_x, got_v = flock_rollout(np.asarray(x, dtype), np.asarray(v, dtype), P, steps, dt,
                                 x_p=x_p, v_p=v_p, response=resp, response_tau_max=1.0)
    want_x, want_v = _ref_delayed_rollout(x, v, x_p, v_p, steps, dt, round(tau_r / dt))
    paper_x, _ = _ref_delayed_rollout(x, v, x_p, v_p, steps, dt, 0)
    assert relerr(got_x, want_x) <= tol and relerr(got_v, want_v) <= tol
    assert relerr(paper_x, want_x) > 1e-6  # the delay changes the outcome


def test_delayed_with_zero_delay_is_paper_bit_for_bit():
    x, v, x_p, v_p = _approach_state()
    resp = rsp.Response(params=rsp.ResponseParams.defaults(tau_r=0.0), kind="delayed")
    a = flock_rollout(x, v, P, 80, 0.05, x_p=x_p, v_p=v_p, response=resp)
    b = flock_rollout(x, v, P, 80, 0.05, x_p=x_p, v_p=v_p)
    for u, w in zip(a, b):
        np.testing.assert_array_equal(np.asarray(u), np.asarray(w))


def test_wind_velocity_heading_clockwise_from_north():
    for heading, want in ((0.0, (2, 0, 0)), (90.0, (0, 2, 0)), (180.0, (-2, 0, 0)),
                          (270.0, (0, -2, 0)), (30.0, None)):
        w = np.asarray(wnd.velocity(wnd.WindParams.calm(speed=2.0, heading_deg=heading)))
        np.testing.assert_allclose(w, ref.wind_velocity(2.0, heading), atol=1e-12)
        if want is not None:
            np.testing.assert_allclose(w, want, atol=1e-12)
    with pytest.raises(ParameterError):
        wnd.WindParams.calm(speed=-1.0)
    with pytest.raises(ParameterError):
        wnd.WindParams.calm(gust=1.0)


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_wind_rollout_matches_reference(dtype, tol):
    x, v, x_p, v_p = _approach_state()
    w = ref.wind_velocity(1.5, 60.0)
    got_x, got_v = flock_rollout(np.asarray(x, dtype), np.asarray(v, dtype), P, 60, 0.05,
                                 x_p=x_p, v_p=v_p, wind=w)
    want_x, want_v, _ = ref.euler_rollout_wind(x, v, pdict(P), 60, 0.05, x_p, v_p, w)
    assert relerr(got_x, want_x) <= tol and relerr(got_v, want_v) <= tol
    # Galilean: the air-relative motion is the calm one, drifted by w t
    calm_x, calm_v = flock_rollout(x, v, P, 60, 0.05, x_p=x_p, v_p=v_p)
    if dtype == np.float64:
        np.testing.assert_allclose(np.asarray(got_x), np.asarray(calm_x) + 60 * 0.05 * w,
                                   atol=1e-9)
        np.testing.assert_allclose(np.asarray(got_v), np.asarray(calm_v), atol=1e-9)


@pytest.mark.parametrize("integrator", ["euler", "rk4"])
def test_wind_is_a_galilean_shift_for_both_integrators(integrator):
    """In a uniform wind the air-relative motion (birds and pursuer) is the calm one: positions
    drift by w t, velocities are unchanged, inside RK4's sub-steps as well."""
    x, v, x_p, v_p = _approach_state()
    w = ref.wind_velocity(5.0, 90.0)
    kw = dict(x_p=x_p, v_p=v_p, integrator=integrator)
    got_x, got_v = flock_rollout(x, v, P, 200, 0.05, wind=w, **kw)
    calm_x, calm_v = flock_rollout(x, v, P, 200, 0.05, **kw)
    np.testing.assert_allclose(np.asarray(got_x), np.asarray(calm_x) + 200 * 0.05 * w, atol=1e-8)
    np.testing.assert_allclose(np.asarray(got_v), np.asarray(calm_v), atol=1e-8)


def test_unknown_kind_and_bad_params_are_parameter_errors():
    with pytest.raises(ParameterError):
        rsp.check_kind("panic")
    with pytest.raises(ParameterError):
        rsp.ResponseParams.defaults(a_max=0.0)
    with pytest.raises(ParameterError):
        rsp.ResponseParams.defaults(colour=1.0)


# --- escape: the push fades into a climb or dive as the pursuer presses close -----------------

RP_ESC = rsp.ResponseParams.defaults()


def _escape_reference(x, v, x_p, v_p, rp=RP_ESC):
    return np.array([ref.evasion_escape(np.asarray(x[i], float), np.asarray(v[i], float),
                                        np.asarray(x_p, float), np.asarray(v_p, float), 10.0,
                                        10.0, 5.0, float(rp.R_esc), float(rp.esc_width),
                                        float(rp.esc_time), float(rp.a_esc))
                     for i in range(len(x))])


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_escape_matches_reference_on_random_states(dtype, tol):
    worst, blended = 0.0, 0
    for x, v, x_p, v_p in CASES:
        x, v, x_p, v_p = (np.asarray(a, dtype) for a in (x, v, x_p, v_p))
        got = _model("escape", x, v, x_p, v_p, rp=RP_ESC)
        want = _escape_reference(x, v, x_p, v_p)
        assert got.dtype == dtype
        if np.any(want):
            worst = max(worst, relerr(got, want))
        else:
            assert np.all(got == 0)
        blended += int(np.any(np.abs(want[:, 2]) > 0))
    assert worst <= tol, worst
    assert blended >= 5  # the cases reach the escape band, not only the push


def _pass_state(d, closing=1.0, z=0.0):
    """One bird at distance d east of a pursuer approaching it at ``closing`` m/s."""
    x = np.array([[0.0, d, z]])
    v = np.zeros((1, 3))
    return x, v, np.zeros(3), np.array([0.0, closing, 0.0])


def test_escape_push_weakens_as_the_pursuer_presses_inside_R_esc():
    """Pressing from R_esc towards R_agg = 5 m gives less horizontal push, not more (eq. 5
    alone grows as 1/d^2), and the vertical escape grows; beyond the band it is eq. 5."""
    slow = 1e-3  # barely closing: the band is not widened
    push = {d: np.abs(_model("escape", *_pass_state(d, slow))[0, 1]) for d in (4.0, 5.0, 6.0)}
    eq5 = {d: np.abs(_model("paper", *_pass_state(d, slow))[0, 1]) for d in (5.0, 9.0)}
    assert push[4.0] < push[5.0] < push[6.0]
    assert eq5[5.0] > push[6.0]
    np.testing.assert_allclose(_model("escape", *_pass_state(9.0, slow)),
                               _model("paper", *_pass_state(9.0, slow)), rtol=1e-12)
    up = _model("escape", *_pass_state(5.0, slow, z=0.5))[0, 2]
    down = _model("escape", *_pass_state(5.0, slow, z=-0.5))[0, 2]
    assert up > 0 > down  # climb above the pursuer, dive below (and at its level)
    assert _model("escape", *_pass_state(5.0, slow))[0, 2] < 0


def test_escape_band_widens_with_the_approach_speed():
    """Fig. 12: a fast, close approach makes the bird escape earlier (at 8 m)."""
    slow = _model("escape", *_pass_state(8.0, 0.1))
    fast = _model("escape", *_pass_state(8.0, 3.0))
    assert slow[0, 2] == 0 and fast[0, 2] < 0 and abs(fast[0, 1]) < abs(slow[0, 1])


def test_escape_gradients_finite_at_coincidence():
    x = jnp.zeros((4, 3)).at[1].set(jnp.array([1.0, 0.0, 0.0]))

    def f(x, x_p):
        a = rsp.evasive_acceleration_T("escape", x.T, jnp.ones_like(x).T, x_p, jnp.zeros(3), P,
                                       RP_ESC, jnp.ones(4, bool))
        return jnp.sum(a ** 2)

    g = jax.grad(f, argnums=(0, 1))(x, jnp.zeros(3))
    assert all(np.all(np.isfinite(np.asarray(t))) for t in g)


def test_close_pass_escape_dives_and_pushes_less_than_eq5():
    """The close-pass study: under ``escape`` the birds nearest the pass dive and the flock is
    pushed sideways less than under eq. (5); under eq. (5) nothing leaves the plane."""
    from jaxflock.analysis import close_pass

    r = close_pass.run(n=7, t=24.0, record_every=20)
    xp, xe = r["paper"]["x"], r["escape"]["x"]
    d = np.linalg.norm(xe - r["x_p"][:, None, :], axis=2).min()
    assert 3.0 < d < 7.0  # the pass reaches the escape band
    assert np.all(xp[:, :, 2] == 0) and xe[:, :, 2].min() < -1.0
    lateral = lambda x: float(np.abs(x[-1, :, 1] - x[0, :, 1]).mean())  # noqa: E731
    assert lateral(xe) < lateral(xp)


# --- stress: exposure within R_fear accumulates; an over-stressed bird bolts -----------------

def _stress_cases(dtype, seed):
    """The random cases at ``dtype`` with a stress level per bird (uniform in [0, 30] s), and
    the flock and response parameters cast to it."""
    rng = np.random.default_rng(seed)
    rp = rsp.ResponseParams.defaults()
    pd = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), P)
    rpd = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), rp)
    for x, v, x_p, v_p in CASES:
        n = len(x)
        s = rng.uniform(0.0, 30.0, n)
        x, v, x_p, v_p = (np.asarray(a, dtype) for a in (x, v, x_p, v_p))
        yield x, v, x_p, v_p, n, s, pd, rpd, rp


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_stress_matches_reference_on_random_states(dtype, tol):
    worst, bolted = 0.0, 0
    for x, v, x_p, v_p, n, s, pd, rpd, rp in _stress_cases(dtype, 11):
        got = np.asarray(rsp.evasive_acceleration_T(
            "stress", jnp.asarray(x).T, jnp.asarray(v).T, jnp.asarray(x_p), jnp.asarray(v_p), pd,
            rpd, jnp.ones(n, bool), stress=jnp.asarray(s, dtype))).T
        want = np.array([ref.evasion_stress(np.asarray(x[i], float), np.asarray(v[i], float),
                                            np.asarray(x_p, float), np.asarray(v_p, float),
                                            10.0, 10.0, 5.0, s[i], 20.0, 2.0, 1.0,
                                            np.asarray(P.v_d, float))
                         for i in range(n)])
        assert got.dtype == dtype
        worst = max(worst, relerr(got, want)) if np.any(want) else worst
        bolted += int(np.any(s > 20.0))
        s1 = np.asarray(rsp.stress_step(jnp.asarray(s, dtype), jnp.asarray(x).T,
                                        jnp.asarray(x_p), pd, rpd, 0.05))
        np.testing.assert_allclose(s1, ref.stress_step(s, np.asarray(x, float),
                                                       np.asarray(x_p, float), 10.0, 30.0, 0.05),
                                   rtol=tol, atol=tol)
    assert worst <= tol, worst
    assert bolted >= 10


def test_stress_below_threshold_is_eq5():
    for x, v, x_p, v_p in CASES[:12]:
        n = len(x)
        got = np.asarray(rsp.evasive_acceleration_T(
            "stress", jnp.asarray(x).T, jnp.asarray(v).T, jnp.asarray(x_p), jnp.asarray(v_p), P,
            rsp.ResponseParams.defaults(), jnp.ones(n, bool), stress=jnp.full(n, 19.0)))
        want = np.asarray(_eq5(jnp.asarray(x).T, jnp.asarray(v).T, jnp.asarray(x_p),
                               jnp.asarray(v_p), P, jnp.ones(n, bool)))
        # the same expression plus a zero bolt: equal to rounding (XLA fuses it differently)
        np.testing.assert_allclose(got, want, rtol=1e-14, atol=1e-17)


def test_a_pursuer_pressing_without_pause_over_stresses_birds():
    """Herding world, response = stress: a pursuer holding station 10 m from the CG (``hold``)
    keeps the near birds within R_fear until their stress passes s_th (they bolt), while the
    same run with s_th out of reach is eq. (5)'s run (to rounding)."""
    from jaxflock import presets
    from jaxflock.herding import herd_jit

    kw = dict(n=7, start_distance=300.0, t_max=60.0, policy="hold", stride=0)
    runs = {}
    for name, over in (("stress", {}), ("calm", {"response.s_th": 1e9}), ("paper", None)):
        sets = dict(kw, response="paper") if over is None else dict(kw, response="stress", **over)
        scen, cfg, _ = presets.build("paper-fig17", sets)
        runs[name] = {k: float(v) for k, v in herd_jit(jax.random.PRNGKey(0), scen, cfg)[0].items()}
    assert runs["stress"]["max_stress_s"] > 20.0  # some bird bolted
    for k in runs["paper"]:
        if k != "max_stress_s":
            np.testing.assert_allclose(runs["calm"][k], runs["paper"][k], rtol=1e-9, err_msg=k)
    assert runs["stress"]["final_radius_m"] > runs["paper"]["final_radius_m"]


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_escape_plus_stress_is_escape_plus_the_bolt(dtype, tol):
    """``escape+stress`` against the NumPy references: the escape blend (evasion_escape) under
    the break-through of ``stress`` (break_through)."""
    worst, both = 0.0, 0
    for x, v, x_p, v_p, n, s, pd, rpd, rp in _stress_cases(dtype, 12):
        got = np.asarray(rsp.evasive_acceleration_T(
            "escape+stress", jnp.asarray(x).T, jnp.asarray(v).T, jnp.asarray(x_p),
            jnp.asarray(v_p), pd, rpd, jnp.ones(n, bool), stress=jnp.asarray(s, dtype))).T
        xf, vf, xpf, vpf = (np.asarray(a, float) for a in (x, v, x_p, v_p))
        esc = _escape_reference(xf, vf, xpf, vpf, rp)
        want = np.array([ref.break_through(esc[i], np.asarray(P.v_d, float), s[i], 20.0, 2.0,
                                           1.0) for i in range(n)])
        assert got.dtype == dtype
        if np.any(want):
            worst = max(worst, relerr(got, want))
        both += int(np.any(np.abs(esc[:, 2]) > 0) and np.any(s > 20.0))
    assert worst <= tol, worst
    assert both >= 3  # cases where the escape band and the bolt act together


def test_escape_plus_stress_runs_in_the_world_and_carries_stress():
    """The herding world integrates the birds' stress for ``escape+stress`` as for ``stress``,
    and the planner plans it as ``escape`` (a held pursuer: stress passes s_th)."""
    from jaxflock import presets
    from jaxflock.herding import herd_jit

    kw = dict(n=7, start_distance=300.0, t_max=60.0, policy="hold", stride=0)
    out = {}
    for kind in ("escape", "escape+stress"):
        scen, cfg, _ = presets.build("paper-fig17", dict(kw, response=kind))
        out[kind] = {k: float(v) for k, v in herd_jit(jax.random.PRNGKey(0), scen, cfg)[0].items()}
    assert np.isnan(out["escape"]["max_stress_s"])
    assert out["escape+stress"]["max_stress_s"] > 20.0
