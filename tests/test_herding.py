"""The herding rollout (Algs. 1-2 around eq. 4-5): termination, the mirrored scenario, batch
invariance, the retrace guard, the pursuer switched off."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams
from jaxflock.herding import (HerdConfig, HerdParams, MWaypointParams, herd_batch, herd_jit,
                              make_scenario, stack_scenarios)
from jaxflock.herding import rollout as hr

P = FlockParams.paper()
# a small, quick problem: 5 compact birds, approach bound 5 m, 300 m from the PZ
CFG = HerdConfig(n_max=8, steps=8000, dt=0.05, stride=None)
HP = HerdParams.calibrated(R_min=5.0)


def _scenario(**kw):
    args = dict(n=5, shape="dense", start_distance=300.0, seed=0, cfg=CFG)
    args.update(kw)
    return make_scenario(P, HP, **args).replace(policy_params=MWaypointParams.calibrated())


def _mirror(sc):
    flip = np.array([1.0, -1.0, 1.0])  # v_d is north: mirror east <-> west
    return sc.replace(x0=np.asarray(sc.x0) * flip, v0=np.asarray(sc.v0) * flip,
                      x_p0=np.asarray(sc.x_p0) * flip)


def _np(tree):
    return jax.tree_util.tree_map(np.asarray, tree)


@pytest.fixture(scope="module")
def base_and_mirror():
    sc = _scenario(lateral_offset=2.0)
    key = jax.random.PRNGKey(7)
    return sc, _np(herd_jit(key, sc, CFG)[0]), _np(herd_jit(key, _mirror(sc), CFG)[0])


def test_herds_the_small_flock(base_and_mirror):
    sc, s, _ = base_and_mirror
    assert s["success"] and s["reached_line"]
    assert not s["entered_pz"] and not s["fragmented"]
    assert s["side"] == 1.0
    assert 0.0 < s["herding_distance_m"] < 300.0
    assert s["min_pursuer_distance_m"] >= 5.0 - 0.5  # approach bound less the tolerance
    assert s["n_engagements"] >= 1 and s["theta_rad"] > 0  # pushed towards the locus
    np.testing.assert_allclose(s["start_distance_m"], 300.0, atol=1e-9)


def test_mirrored_scenario_goes_to_the_other_locus(base_and_mirror):
    _, s, m = base_and_mirror
    assert m["side"] == -1.0 and m["success"]
    assert m["theta_rad"] > 0  # heading measured towards the chosen locus: positive again
    # both stop on their own line through x_div (within one control period of travel)
    assert -0.5 < s["final_lateral_m"] <= 0.0 and -0.5 < m["final_lateral_m"] <= 0.0


def test_termination_fires_on_the_line_through_x_div():
    """A flock already drifting east across the line through x_div stops there at once."""
    R_div = float(HP.R_PZ + HP.s)
    sc = _scenario(lateral_offset=R_div - 1.0, pursuer_on=False)
    sc = sc.replace(v0=np.where(np.asarray(sc.mask)[:, None],
                                np.asarray(sc.v0) + np.array([0.0, 0.5, 0.0]), 0.0))
    s = _np(herd_jit(jax.random.PRNGKey(0), sc, CFG)[0])
    assert s["reached_line"] and s["success"]
    assert s["sim_time_s"] < 5.0
    assert -0.2 < s["final_lateral_m"] <= 0.0
    np.testing.assert_allclose(s["herding_distance_m"], 1.0 * s["sim_time_s"], rtol=0.05)


def test_no_pursuer_flies_into_the_pz():
    s = _np(herd_jit(jax.random.PRNGKey(0), _scenario(pursuer_on=False), CFG)[0])
    assert s["entered_pz"] and not s["success"] and not s["reached_line"]
    assert np.isnan(s["min_pursuer_distance_m"]) and s["n_engagements"] == 0
    # it reached the PZ edge after flying (start - R_PZ - R_F) at |v_d| = 1 m/s
    assert abs(s["sim_time_s"] - (300.0 - 20.0 - s["initial_radius_m"])) < 2.0


def test_batch_invariance_and_retrace_guard(base_and_mirror):
    sc, alone, mirrored = base_and_mirror
    others = [_scenario(seed=3, start_distance=250.0, lateral_offset=-4.0),
              _scenario(n=8, seed=1).replace(herd=HerdParams.calibrated(R_min=6.0),
                                             policy_params=MWaypointParams.calibrated(tau_e=3.0))]
    before = hr.TRACE_COUNT["herd"]
    batch = stack_scenarios([others[0], sc, others[1], _mirror(sc)])
    keys = jnp.stack([jax.random.PRNGKey(1), jax.random.PRNGKey(7), jax.random.PRNGKey(2),
                      jax.random.PRNGKey(7)])
    s = _np(herd_batch(keys, batch, CFG)[0])
    for k in alone:
        np.testing.assert_allclose(s[k][1], alone[k], rtol=1e-7, atol=1e-9, err_msg=k)
        np.testing.assert_allclose(s[k][3], mirrored[k], rtol=1e-7, atol=1e-9, err_msg=k)
    # a second batch of different scenarios and parameters reuses the compiled rollout
    batch2 = stack_scenarios([others[1], others[0], sc.replace(herd=HerdParams.calibrated(
        R_min=7.0)), sc.replace(flock=P.replace(k_p=20.0))])
    s2 = _np(herd_batch(keys, batch2, CFG)[0])
    assert hr.TRACE_COUNT["herd"] - before <= 1
    np.testing.assert_allclose(s2["start_distance_m"][0], s["start_distance_m"][2])
