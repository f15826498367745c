"""Noisy observation (issue 14 item 3): the tracker between the world and the policy.

A perfect tracker (sigma = drop = 0, no latency) is main's rollout bit for bit; the latency buffer
equals a NumPy reference; what a policy sees has the noise's standard deviation, the drop rate and
the delay it was given (read through a probe policy); the true approach-bound breaks are counted;
the noise does not depend on the batch."""
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from test_herding_response import RECORDED, _assert_bitwise, _summary
from jaxflock import presets
from jaxflock.herding import herd_batch, herd_jit, stack_scenarios, tracker
from jaxflock.herding.policies.base import Policy, register
from jaxflock.params import ParameterError


def test_perfect_tracker_and_true_belief_are_main_bit_for_bit():
    """(one program for items 2 and 3: the belief equal to the truth, a perfect tracker)"""
    from test_belief import TRUTH

    got = _summary("paper-fig18", t_max=60.0, **TRUTH, **{
        "obs.sigma": 0.0, "obs.sigma_v": 0.0, "obs.drop": 0.0, "obs.latency": 0.0})
    _assert_bitwise(got, RECORDED["quick:paper-fig18"], "perfect tracker, belief == truth")
    assert got["approach_break_steps"] == 0 and got["approach_break_fraction"] == 0.0


@pytest.mark.slow
def test_traced_zero_noise_tracker_agrees_with_main_to_rounding():
    """A sweep with an obs axis runs its sigma = 0 rows through the tracker (traced zeros):
    the same numbers up to floating-point rounding (XLA fuses the extra operations otherwise)."""
    sc, cfg, _ = presets.build("paper-fig18", {"stride": 0, "t_max": 60.0})
    assert sc.obs is None
    sc = sc.replace(obs=tracker.ObsParams.defaults())
    s, _ = herd_jit(jax.random.PRNGKey(0), sc, cfg)
    rec = RECORDED["quick:paper-fig18"]
    for k in rec:
        want = float.fromhex(rec[k])
        got = float(np.asarray(s[k]))
        assert (math.isnan(want) and math.isnan(got)) or got == pytest.approx(
            want, rel=1e-9, abs=1e-9), k


@pytest.mark.parametrize("lag", [0, 1, 3, 7])
def test_latency_buffer_matches_numpy(lag):
    rng = np.random.default_rng(lag)
    n, steps = 5, 20
    states = rng.normal(size=(steps + 1, 6, n))
    buf, ptr = tracker.buffer_init(jnp.asarray(states[0, :3]), jnp.asarray(states[0, 3:]), lag)
    history = [states[0]]  # the reference: a plain list, the state lag steps back (or the first)
    for s in range(steps + 1):
        xs, vs = tracker.buffer_read(buf, ptr)
        want = history[max(s - lag, 0)]
        np.testing.assert_array_equal(np.concatenate([np.asarray(xs), np.asarray(vs)]), want)
        if s < steps:
            buf, ptr = tracker.buffer_push(buf, ptr, jnp.asarray(states[s + 1, :3]),
                                           jnp.asarray(states[s + 1, 3:]))
            history.append(states[s + 1])
    assert buf.shape == (lag + 1, 6, n)


# ------------------------------------------------------------------ what a policy sees
_SEEN = []


def _probe_init(key, obs, params, ctx):
    return ()


def _probe_act(key, state, obs, params, ctx):
    g = obs.block * (ctx.cfg.block // ctx.cfg.control_every) + obs.period
    jax.debug.callback(lambda g, x, v, m: _SEEN.append((int(g), np.asarray(x), np.asarray(v),
                                                        np.asarray(m))),
                       g, obs.xT, obs.vT, obs.mask)
    return jnp.zeros((ctx.k, 3), ctx.dtype), state  # the pursuer hovers


register(Policy(name="probe_test", init=_probe_init, act=_probe_act,
                make_params=lambda k, hp, over: (), doc="test: records its observations"))


def _probe_run(**obs):
    _SEEN.clear()
    sc, cfg, _ = presets.build("paper-fig17", {"policy": "probe_test", "t_max": 60.0,
                                               "stride": 40, "start_distance": 300.0, **obs})
    _, traj = herd_jit(jax.random.PRNGKey(3), sc, cfg)
    seen = {g: (x, v, m) for g, x, v, m in _SEEN}
    return seen, jax.tree_util.tree_map(np.asarray, traj), cfg, np.asarray(sc.mask, bool)


def test_observation_has_the_noise_drop_and_delay_it_was_given():
    sigma, sigma_v, drop, latency = 0.8, 0.3, 0.25, 2.0
    seen, traj, cfg, mask = _probe_run(**{"obs.sigma": sigma, "obs.sigma_v": sigma_v,
                                          "obs.drop": drop, "obs.latency": latency})
    ce = cfg.control_every
    lag = round(latency / cfg.dt)
    assert lag == 40 and cfg.stride == 40
    ex, ev, kept = [], [], []
    for r, step in enumerate(range(0, cfg.steps, cfg.stride)):
        g = (step + lag) // ce  # the measurement reporting the true state of `step`
        if g not in seen or not traj["valid"][r]:
            continue
        x, v, m = seen[g]
        ex.append((x.T - traj["x"][r])[mask])
        ev.append((v.T - traj["v"][r])[mask])
    for g, (_, _, m) in seen.items():
        kept.append(m[mask])
    ex, ev, kept = np.concatenate(ex), np.concatenate(ev), np.concatenate(kept)
    assert ex.size >= 1000
    # standard deviation per axis within 3 sigma of its estimate (1/sqrt(2N) relative)
    for e, want in ((ex, sigma), (ev, sigma_v)):
        tol = 3.0 * want / math.sqrt(2 * e.size)
        assert abs(e.std() - want) < tol, (e.std(), want, tol)
        assert abs(e.mean()) < 3.0 * want / math.sqrt(e.size)
    # the drop rate: a binomial proportion within 3 standard errors
    p_drop = 1.0 - kept.mean()
    assert abs(p_drop - drop) < 3.0 * math.sqrt(drop * (1 - drop) / kept.size), p_drop
    assert np.all(kept.sum() > 0)


@pytest.mark.slow
def test_observation_without_noise_is_the_delayed_truth():
    seen, traj, cfg, mask = _probe_run(**{"obs.latency": 2.0})
    checked = 0
    for r, step in enumerate(range(cfg.stride, cfg.steps, cfg.stride)):
        g = (step + 40) // cfg.control_every
        if g in seen and traj["valid"][r + 1]:
            np.testing.assert_array_equal(seen[g][0].T[mask], traj["x"][r + 1][mask])
            checked += 1
    assert checked >= 10
    # before t = 0 the flock was where it starts
    np.testing.assert_array_equal(seen[5][0].T[mask], traj["x"][0][mask])


@pytest.mark.slow
def test_dropped_birds_fool_the_filter_and_the_true_breaks_are_counted():
    """The filter acts on the reported birds: with a third of them missing each period the
    pursuer comes inside the bound of birds it does not see; the world counts the steps on the
    true distances (and a perfect tracker has none)."""
    s = _summary("paper-fig18", t_max=60.0, **{"obs.drop": 0.3})
    assert s["approach_break_steps"] > 0 and s["approach_violation_m"] > 0.01
    assert s["approach_break_fraction"] == pytest.approx(
        s["approach_break_steps"] / round(s["sim_time_s"] / 0.05))
    assert not s["success"]  # success needs the (true) bound kept


@pytest.mark.slow
def test_noise_does_not_depend_on_the_batch():
    over = {"obs.sigma": 1.0, "obs.drop": 0.1, "t_max": 40.0, "stride": 0}
    sa, cfg, _ = presets.build("paper-fig18", dict(over, seed=0))
    sb, _, _ = presets.build("paper-fig18", dict(over, seed=1, start_distance=200.0))
    ka, kb = jax.random.PRNGKey(11), jax.random.PRNGKey(12)
    alone, _ = herd_jit(ka, sa, cfg)
    both, _ = herd_batch(jnp.stack([kb, ka]), stack_scenarios([sb, sa]), cfg)
    for k, v in alone.items():
        np.testing.assert_allclose(np.asarray(both[k])[1], np.asarray(v), rtol=1e-12,
                                   atol=1e-12, err_msg=k)


def test_bad_tracker_settings_are_refused():
    for key, value in (("obs.sigma", -1.0), ("obs.drop", 1.0), ("obs.latency", -0.1),
                       ("obs.latency", "soon"), ("obs.color", 1.0)):
        with pytest.raises(ParameterError, match="obs"):
            presets.build("paper-fig17", {key: value, "t_max": 1.0})
