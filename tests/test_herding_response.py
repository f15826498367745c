"""The response models and the wind in the herding rollout: eq. (5) in calm air reproduces main's
numbers bit for bit; every model herds; the keys reach the scenario through presets and sweeps.

tests/data/herd_summaries_main.json holds the summaries of ``herd_jit(PRNGKey(0), preset)`` in
float64 recorded on main before the response models existed (commit 9b32422, after issue 10),
re-recorded (same keys) when the control period's dynamics scan was rolled (47 of 176 values
moved, by at most 3.6e-12 relative, no boolean; studies/benchmarks/RESULTS-herding.md): ``quick:`` with
t_max = 60 s, ``full:`` the presets as they are."""
import json
import math
import pathlib
import tomllib

import numpy as np
import pytest
import recorded
import jax

from jaxflock import presets
from jaxflock.herding import rollout as hr
from jaxflock.params import ParameterError
from jaxflock.sweep.engine import KINDS
from jaxflock.sweep.spec import parse_spec, scenario_table

RECORDED = json.loads((pathlib.Path(__file__).parent / "data" / "herd_summaries_main.json")
                      .read_text())


def _summary(name, **over):
    scen, cfg, _ = presets.build(name, dict(stride=0, **over))
    s, _ = hr.herd_jit(jax.random.PRNGKey(0), scen, cfg)
    return {k: float(np.asarray(v)) for k, v in s.items()}


def _assert_bitwise(got, rec, label):
    # fields added after the recording (issue 12: min_pursuer_separation_m, NaN for one pursuer)
    assert set(rec) <= set(got), label
    assert math.isnan(got.get("min_pursuer_separation_m", math.nan)), label
    for k in rec:
        v = got[k]
        want = float.fromhex(rec[k])
        # equal, or within recorded.RTOL on a machine other than the recording one
        assert recorded.same(v, want), f"{label}: {k} = {v!r}, main recorded {want!r}"


@pytest.mark.parametrize("name,over", [
    ("paper-fig18", {"response": "paper", "wind.speed": 0.0, "wind.heading_deg": 77.0}),
    ("paper-fig18", {"response": "delayed", "response.tau_r": 0.0}),
    pytest.param("paper-fig17", {}, marks=pytest.mark.slow),
    pytest.param("paper-fig18", {"response": "heterogeneous", "response.spread": 0.0,
                                 "response.spread_R": 0.0}, marks=pytest.mark.slow),
])
def test_paper_response_in_calm_air_equals_main_bit_for_bit(name, over):
    _assert_bitwise(_summary(name, t_max=60.0, **over), RECORDED[f"quick:{name}"],
                    f"{name} {over}")


@pytest.mark.slow
@pytest.mark.parametrize("name", presets.names())
def test_full_presets_equal_main_bit_for_bit(name):
    _assert_bitwise(_summary(name), RECORDED[f"full:{name}"], name)


@pytest.mark.slow
@pytest.mark.parametrize("kind,over", [
    ("saturated", {"response.a_max": 0.2}), ("delayed", {"response.tau_r": 0.5}),
    ("smooth", {}), ("heterogeneous", {"response.spread": 0.8})])
def test_every_response_model_herds(kind, over):
    s = _summary("paper-fig18", response=kind, **over)
    paper = {k: float.fromhex(v) for k, v in RECORDED["full:paper-fig18"].items()}
    for k in ("sim_time_s", "min_pursuer_distance_m", "max_radius_m", "start_distance_m"):
        assert math.isfinite(s[k]), k
    assert s["n_engagements"] >= 1
    # the world's approach bound holds whatever the birds' response (safety filter, issue 10)
    assert s["approach_violation_m"] <= 0.01, s["approach_violation_m"]
    # and each model is herded from the preset's start (measured: 106-153 m)
    assert s["success"] and not s["entered_pz"], (s["success"], s["entered_pz"])
    # a different flock response moves the run off eq. (5)'s
    assert any(s[k] != paper[k] for k in ("min_pursuer_distance_m", "sim_time_s",
                                           "final_radius_m"))


@pytest.mark.slow
def test_wind_drifts_the_unherded_flock_and_pursuer():
    """--no-pursuer in a 1 m/s wind blowing east: the CG moves at v_d + w over the ground."""
    over = dict(stride=40, t_max=40.0, **{"wind.speed": 1.0, "wind.heading_deg": 90.0})
    scen, cfg, _ = presets.build("paper-fig18", over, pursuer_on=False)
    _, traj = hr.herd_jit(jax.random.PRNGKey(0), scen, cfg)
    mask = np.asarray(scen.mask)
    x = np.asarray(traj["x"])[:, mask]
    cg = x.mean(axis=1)
    t = np.asarray(traj["t"])
    valid = np.asarray(traj["valid"])
    drift = (cg[valid] - cg[0]) / np.maximum(t[valid], 1e-9)[:, None]
    np.testing.assert_allclose(drift[1:, :2], np.tile([1.0, 1.0], (valid.sum() - 1, 1)),
                               atol=0.02)


def test_keys_reach_the_scenario_and_config():
    scen, cfg, info = presets.build("paper-fig18", {
        "response": "delayed", "response.tau_r": 0.35, "response.tau_max": 2.0,
        "response.a_max": 4.0, "wind.speed": 2.5, "wind.heading_deg": 45.0, "stride": 0})
    assert cfg.response == "delayed" and cfg.response_tau_max == 2.0
    assert float(scen.response.tau_r) == 0.35 and float(scen.response.a_max) == 4.0
    assert float(scen.wind.speed) == 2.5 and float(scen.wind.heading_deg) == 45.0
    assert info["response"] == "delayed" and info["wind.speed"] == 2.5
    for bad in ({"response": "panic"}, {"response.tau_r": 3.0, "response": "delayed"},
                {"response.a_max": -1.0}, {"response.colour": 1.0}, {"wind.speed": -2.0},
                {"wind.gust": 1.0}, {"response.width": "wide"}):
        with pytest.raises(ParameterError):
            presets.build("paper-fig18", dict(bad, stride=0))


def test_response_and_wind_keys_are_sweep_axes():
    kind = KINDS["herding"]
    spec = parse_spec(tomllib.loads("""
        [sweep]
        kind = "herding"
        buckets = [8]
        [base]
        preset = "paper-fig18"
        [config]
        t_max = 30.0
        response = "saturated"
        "response.tau_max" = 0.5
        [grid]
        response.a_max = [0.5, 2.0]
        wind.speed = [0.0, 1.5]
        """))
    rows = [kind.resolve_row(r) for r in scenario_table(spec).to_dict("records")]
    cfg = kind.make_config(spec.config, 8)
    assert cfg.response == "saturated" and cfg.response_tau_max == 0.5
    got = sorted((float(kind.build(r, cfg).response.a_max), float(kind.build(r, cfg).wind.speed))
                 for r in rows)
    assert got == [(0.5, 0.0), (0.5, 1.5), (2.0, 0.0), (2.0, 1.5)]
    with pytest.raises(ParameterError):
        kind.check_config({"response": "panic"})
