"""m-waypoint with an optional ``policy.theta``: 6 log-multipliers on its calibrated floats
(tau_e, t_samp_max, delta_w, fly_margin, engage_margin, eps_fly; value = base * exp(theta_i)).
Absent: the printed algorithm; zeros: the same run bit for bit; a trained policy's folder with
``"policy": "mwaypoint"`` runs through ``--set policy=DIR``, ``policy eval`` and ``policy train``."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import presets
from jaxflock.errors import ParameterError
from jaxflock.herding import MotionParams, MWaypointParams, herd_jit
from jaxflock.herding.policies import learned, mwaypoint

SHORT = dict(start_distance=60.0, t_max=30.0, stride=0)


def _run(**over):
    sc, cfg, info = presets.build("paper-fig18", dict(SHORT, **over))
    s, _ = herd_jit(jax.random.PRNGKey(0), sc, cfg)
    return {k: np.asarray(v) for k, v in jax.device_get(s).items()}, sc, info


def test_the_theta_map_is_documented_and_exact():
    assert [n for n, _ in mwaypoint.THETA_FIELDS] == ["tau_e", "t_samp_max", "delta_w",
                                                      "fly_margin", "engage_margin", "eps_fly"]
    assert learned.param_dim("mwaypoint") == mwaypoint.THETA_DIM == 6
    np.testing.assert_array_equal(learned.init_theta("mwaypoint"), np.zeros(6))
    th = np.array([0.1, -0.2, 0.3, -0.4, 0.5, math.log(2.0)])
    wp0, mp0 = MWaypointParams.calibrated(), MotionParams.calibrated()
    wp, mp = mwaypoint.tuned(wp0.replace(theta=jnp.asarray(th)), mp0, jnp.float64)
    assert wp.theta is None
    for i, (name, where) in enumerate(mwaypoint.THETA_FIELDS):
        base, got = ((wp0, wp) if where == "mwaypoint" else (mp0, mp))
        assert float(getattr(got, name)) == pytest.approx(float(getattr(base, name))
                                                         * math.exp(th[i]), rel=1e-15), name
    # the fields theta does not scale are untouched
    assert float(wp.abort_frac) == float(wp0.abort_frac) and float(mp.k_hold) == float(mp0.k_hold)
    # zeros: every value bit for bit
    wz, mz = mwaypoint.tuned(wp0.replace(theta=jnp.zeros(6)), mp0, jnp.float64)
    for st, ref in ((wz, wp0), (mz, mp0)):
        for f in ref.field_names():
            assert float(getattr(st, f)) == float(getattr(ref, f)), f


def test_theta_zeros_is_the_printed_run_bit_for_bit():
    a, sc_a, _ = _run()
    b, sc_b, info = _run(**{"policy": "mwaypoint", "policy.theta": [0.0] * 6})
    assert sc_a.policy_params.theta is None and np.asarray(sc_b.policy_params.theta).shape == (6,)
    assert info["policy.theta"] == [0.0] * 6
    assert int(a["n_engagements"]) >= 1
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_a_nonzero_theta_scales_tau_e_as_documented():
    base, _, _ = _run(node_advance="latched")
    half, sc, _ = _run(node_advance="latched", **{"policy.theta": [math.log(0.5)] + [0.0] * 5})
    assert float(sc.policy_params.tau_e) == 4.0  # the base stays the table's; theta scales it
    # latched: an engagement lasts tau_e unless aborted: the measured mean follows the scale
    assert float(base["tau_e_s"]) == pytest.approx(4.0, abs=0.1)
    assert float(half["tau_e_s"]) == pytest.approx(2.0, abs=0.1)
    with pytest.raises(ParameterError, match="6 finite numbers"):
        presets.build("paper-fig18", dict(SHORT, **{"policy.theta": [0.0] * 4}))


def test_a_trained_mwaypoint_folder_runs_through_set(tmp_path):
    d = tmp_path / "tuned"
    d.mkdir()
    (d / "policy.json").write_text(json.dumps({"policy": "mwaypoint", "theta": [0.0] * 6}))
    a, _, _ = _run()
    b, sc, info = _run(policy=str(d))
    assert info["policy"] == "mwaypoint" and "policy_folder" in info
    np.testing.assert_array_equal(np.asarray(sc.policy_params.theta), np.zeros(6))
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_simulate_cli_theta_zeros_equals_the_printed_run(tmp_path):
    from jaxflock.cli import main

    outs = []
    for i, extra in enumerate(([], ["--set", "policy=mwaypoint", "--set",
                                    "policy.theta=[0,0,0,0,0,0]"])):
        out = tmp_path / f"run{i}"
        argv = ["simulate", "--preset", "paper-fig18", "--out", str(out), "--set",
                "start_distance=60", "--set", "t_max=20"] + extra
        assert main(argv) == 0
        outs.append(json.loads((out / "summary.json").read_text()))
    a, b = outs
    keys = [k for k in a if k != "settings"]
    assert keys and all(a[k] == b[k] for k in keys if not (isinstance(a[k], float)
                                                           and math.isnan(a[k])))


def test_train_spec_with_mwaypoint_validates_and_trains(tmp_path):
    from jaxflock.optimise.train import check_spec, train

    spec = check_spec({"policy": {"name": "mwaypoint"},
                       "es": {"population": 2, "generations": 1},
                       "scenarios": {"n": [2], "flock_seeds": [100], "per_generation": 1,
                                     "start_distance": [60.0, 70.0], "t_max": 2.0}})
    assert spec["policy"]["name"] == "mwaypoint"
    r = train(spec, tmp_path / "tuned", progress=False)
    assert r["generations"] == 1
    rec = json.loads((tmp_path / "tuned" / "policy.json").read_text())
    assert rec["policy"] == "mwaypoint" and len(rec["theta"]) == 6
    with pytest.raises(ParameterError, match="mwaypoint"):
        check_spec({"policy": {"name": "hold"}})


def test_policy_eval_takes_an_mwaypoint_folder(tmp_path, monkeypatch):
    """``policy eval DIR`` of an m-waypoint folder: the folder's theta reaches the policy's rows,
    m-waypoint (no theta) is the baseline; both configs are m-waypoint's."""
    import jaxflock.sweep.dpmin as dpmin_mod
    from jaxflock.optimise.evaluate import evaluate_policy

    class _Stop(Exception):
        pass

    seen = []

    def fake_search(kind, cfg, rows, *a, **kw):
        seen.append((cfg, rows))
        if len(seen) == 2:
            raise _Stop
        return {"dpmin_m": np.full(len(rows), 50.0)}

    monkeypatch.setattr(dpmin_mod, "dpmin_search", fake_search)
    rec = {"policy": "mwaypoint", "theta": [0.1] * 6}
    with pytest.raises(_Stop):
        evaluate_policy(rec, "paper-fig17", 3, 2, 1000)
    (c1, r1), (c2, r2) = seen
    assert c1.policy == c2.policy == "mwaypoint" and c1.policy_config.m == 5
    assert all(r["policy.theta"] == [0.1] * 6 for r in r1)
    assert all(r.get("policy.theta") is None for r in r2)
