"""The herding world + policy interface (issue 12): m-waypoint moved behind the interface
reproduces the pre-interface rollout bit for bit (float64; to 1e-9 on another machine:
tests/recorded.py), the registry, hold/drive, k pursuers."""
import json

import jax
import pytest

import policy_fixture as fx
from recorded import same


def _rows():
    return json.loads(fx.PATH.read_text())


def _check(i):
    row = _rows()[i]
    assert row["preset"] == fx.SCENARIOS[i][0] and row["overrides"] == fx.SCENARIOS[i][1]
    got = fx.run(i)
    want = row["summary"]
    assert set(want) <= set(got)
    # equal, or within recorded.RTOL on a machine other than the recording one
    diff = {k: (want[k], got[k]) for k in want if not same(got[k], want[k])}
    assert not diff, f"scenario {i} {fx.SCENARIOS[i]}: {diff}"


def test_fixture_covers_the_brief():
    rows = _rows()
    assert len(rows) >= 20 and len(rows) == len(fx.SCENARIOS)
    assert {r["preset"] for r in rows} == {"paper-fig16", "paper-fig17", "paper-fig18"}
    assert any(r["summary"]["success"] for r in rows)
    assert jax.config.jax_enable_x64


@pytest.mark.parametrize("i", fx.FAST)
def test_mwaypoint_bit_identical_fast(i):
    _check(i)


@pytest.mark.slow
@pytest.mark.parametrize("i", range(len(fx.SCENARIOS)))
def test_mwaypoint_bit_identical_all(i):
    _check(i)


# ------------------------------------------------------------------ several pursuers, eq. (5)
import dataclasses  # noqa: E402

import jax.numpy as jnp  # noqa: E402
import numpy as np  # noqa: E402

import reference_numpy as ref  # noqa: E402
from jaxflock import FlockParams, presets  # noqa: E402
from jaxflock.dynamics import acceleration  # noqa: E402
from jaxflock.herding import herd_jit  # noqa: E402
from jaxflock.herding.policies import base as pbase  # noqa: E402
from jaxflock.params import ParameterError  # noqa: E402


@pytest.mark.parametrize("dtype,tol", [(np.float32, 2e-4), (np.float64, 1e-11)])
def test_evasion_summed_over_pursuers_matches_numpy(dtype, tol):
    rng = np.random.default_rng(3)
    p = FlockParams.paper()
    x = rng.normal(0, 4, (9, 3))
    v = rng.normal(0, 1, (9, 3))
    x_p = rng.normal(0, 6, (3, 3))
    v_p = rng.normal(0, 1, (3, 3))
    want = ref.acceleration(x, v, x_p, v_p, {f.name: np.asarray(getattr(p, f.name))
                                             for f in dataclasses.fields(p)})
    got = np.asarray(acceleration(jnp.asarray(x, dtype), jnp.asarray(v, dtype),
                                  jnp.asarray(x_p, dtype), jnp.asarray(v_p, dtype), p))
    np.testing.assert_allclose(got, want, rtol=tol, atol=tol)
    # the sum is the superposition: not the single-pursuer term of any one of them
    one = ref.acceleration(x, v, x_p[0], v_p[0], {f.name: np.asarray(getattr(p, f.name))
                                                  for f in dataclasses.fields(p)})
    assert np.max(np.abs(want - one)) > 1e-3


def test_registry_and_bad_names():
    assert {"mwaypoint", "hold", "drive"} <= set(pbase.names())
    with pytest.raises(ParameterError, match="unknown policy"):
        presets.build("paper-fig17", dict(policy="nope"))
    with pytest.raises(ParameterError, match="policy.bogus"):
        presets.build("paper-fig17", dict(policy="hold", **{"policy.bogus": 1.0}))
    with pytest.raises(ParameterError, match="n_pursuers"):
        presets.build("paper-fig17", dict(n_pursuers=5))
    with pytest.raises(ParameterError, match="list of 2"):
        presets.build("paper-fig17", dict(policy="hold", n_pursuers=2,
                                          **{"policy.angle_deg": [1.0, 2.0, 3.0]}))


def _short(policy, k, steps=1200, **over):
    sc, cfg, _ = presets.build("paper-fig17", dict(policy=policy, n_pursuers=k,
                                                   start_distance=60.0, steps=steps,
                                                   stride=200, **over))
    return sc, cfg, herd_jit(jax.random.PRNGKey(0), sc, cfg)


@pytest.mark.parametrize("policy", ["mwaypoint", pytest.param("drive", marks=pytest.mark.slow)])
def test_two_pursuers_kept_apart_and_off_the_birds(policy):
    sc, cfg, (s, traj) = _short(policy, 2)
    assert np.asarray(sc.x_p0).shape == (2, 3)
    assert traj["x_ps"].shape[1:] == (2, 3) and traj["x_p"].shape[1:] == (3,)
    np.testing.assert_array_equal(np.asarray(traj["x_p"]), np.asarray(traj["x_ps"])[:, 0])
    assert float(s["min_pursuer_separation_m"]) >= 2.0 - 0.05
    assert float(s["min_pursuer_distance_m"]) >= 5.0 - 0.01
    # both pursuers moved (each got its own command)
    moved = np.linalg.norm(np.asarray(traj["x_ps"])[-1] - np.asarray(traj["x_ps"])[0], axis=-1)
    assert np.all(moved > 5.0)


def test_policy_params_are_traced_and_change_the_run():
    # hold at two radii through the same compiled program (params are a pytree, not static)
    sc, cfg, _ = presets.build("paper-fig17", dict(policy="hold", start_distance=60.0,
                                                   steps=400, stride=0))
    a = herd_jit(jax.random.PRNGKey(0), sc, cfg)[0]
    from jaxflock.herding.policies.simple import HOLD

    p2 = HOLD.make_params(1, sc.herd, {"radius": 20.0})
    b = herd_jit(jax.random.PRNGKey(0), sc.replace(policy_params=p2), cfg)[0]
    assert float(a["min_pursuer_distance_m"]) != float(b["min_pursuer_distance_m"])


def _fig17_batch(policy, k, seeds, **over):
    from jaxflock.herding import herd_batch, stack_scenarios

    scs = []
    for s in seeds:
        sc, cfg, _ = presets.build("paper-fig17", dict(policy=policy, n_pursuers=k, seed=s,
                                                       stride=0, **over))
        scs.append(sc)
    keys = jnp.stack([jax.random.PRNGKey(s) for s in seeds])
    out = herd_batch(keys, stack_scenarios(scs), cfg)[0]
    return {key: np.asarray(v) for key, v in out.items()}


@pytest.mark.slow
def test_two_mwaypoint_pursuers_herd_fig17_shorter_on_8_seeds():
    """Issue 12's target: k = 2 herds the Fig. 17 flock (500 m) in a shorter distance than
    k = 1 on every one of 8 seeds, no PZ entry, no fragmentation, approach bound kept."""
    seeds = list(range(8))
    one = _fig17_batch("mwaypoint", 1, seeds)
    two = _fig17_batch("mwaypoint", 2, seeds)
    print("k=1", np.round(one["herding_distance_m"], 1), "k=2",
          np.round(two["herding_distance_m"], 1))
    assert np.all(two["success"]) and np.all(one["success"])
    assert not np.any(two["entered_pz"]) and not np.any(two["fragmented"])
    assert np.all(two["min_pursuer_distance_m"] >= 5.0 - 0.01)
    assert np.all(two["min_pursuer_separation_m"] >= 2.0 - 0.05)
    assert np.all(two["herding_distance_m"] < one["herding_distance_m"])


@pytest.mark.slow
@pytest.mark.parametrize("policy", ["hold", "drive"])
def test_hold_and_drive_herd_fig17_from_500m(policy):
    """The calibrated defaults (docs/policies.md) herd the Fig. 17 flock from 500 m."""
    r = _fig17_batch(policy, 1, [0, 1, 2, 3])
    print(policy, np.round(r["herding_distance_m"], 1))
    assert np.all(r["success"])
    assert np.all(r["min_pursuer_distance_m"] >= 5.0 - 0.01)


def test_policy_keys_reach_a_sweep_row_and_dpmin_spec():
    """--set policy / n_pursuers go to [config], policy.KEY to the row: the built scenario has
    k pursuer starts and the policy's parameters (no run)."""
    from jaxflock.commands.dpmin import dpmin_spec
    from jaxflock.sweep.engine import scenario_table_for
    from jaxflock.sweep.registry import KINDS
    from jaxflock.sweep.spec import parse_spec

    d = dpmin_spec("paper-fig17", 0, {"policy": "hold", "n_pursuers": 2,
                                      "policy.angle_deg": [-100.0, -60.0]}, 25, 525, 8, 5.0)
    assert d["config"] == {"policy": "hold", "n_pursuers": 2}
    spec = parse_spec(d, source="test")
    kind = KINDS["herding"]
    cfg = kind.make_config(dict(spec.config), 16)
    sc = kind.build(scenario_table_for(spec).iloc[0].to_dict(), cfg)
    assert (cfg.policy, cfg.n_pursuers) == ("hold", 2)
    assert np.asarray(sc.x_p0).shape == (2, 3)
    np.testing.assert_array_equal(np.asarray(sc.policy_params["angle_deg"]), [-100.0, -60.0])
