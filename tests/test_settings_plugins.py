"""A plug-in's parameters live with the plug-in: m-waypoint's floats are its own MWaypointParams
(traced) and its counts its MWaypointConfig (static, ``HerdConfig.policy_config``), the motion
primitives' floats the policies' shared MotionParams, and the world's HerdParams holds only the
world's. Each structure's fields are exactly the key table's keys landing in it, so a new key
needs only the table and its structure: presets, the sweep kind and m-waypoint's
``make_params`` / ``make_config`` route it by its target."""
import dataclasses

import pytest

from jaxflock import presets, settings
from jaxflock.errors import ParameterError
from jaxflock.herding import (HerdConfig, HerdParams, MotionParams, MWaypointConfig,
                              MWaypointParams, calibrated_parts)
from jaxflock.herding.policies import get
from jaxflock.herding.switches import SWITCHES

WORLD = {"R_PZ", "s", "R_min", "v_p_max", "eps_div", "margin_per_sigma"}


def _targets(structure):
    return {k.name: k for k in settings.KEYS.values()
            if k.target.rpartition(".")[0] == structure}


def test_the_world_holds_only_the_worlds_fields():
    assert set(HerdParams.field_names()) == WORLD
    assert set(_targets("HerdParams")) == WORLD == set(settings.names("world"))
    cfg_fields = {f.name for f in dataclasses.fields(HerdConfig)}
    for k in settings.names("mwaypoint", "motion"):
        assert k not in HerdParams.field_names() and k not in cfg_fields, k
    with pytest.raises(ParameterError, match="tau_e: MWaypointParams"):
        HerdParams.calibrated(tau_e=3.0)
    with pytest.raises(ParameterError, match="fly_margin: MotionParams"):
        HerdParams.calibrated(fly_margin=3.0)


def test_each_structure_is_its_table_group():
    traced = set(settings.names("mwaypoint", static=False))
    static = set(settings.names("mwaypoint", static=True))
    assert set(MWaypointParams.field_names()) == traced == set(_targets("MWaypointParams"))
    assert {f.name for f in dataclasses.fields(MWaypointConfig)} == static \
        == set(_targets("MWaypointConfig"))
    assert set(MotionParams.field_names()) == set(settings.names("motion")) \
        == set(_targets("MotionParams"))
    # every switch lives in exactly one structure
    owners = [n for n in SWITCHES if n in MWaypointParams.field_names()] + \
        [n for n in SWITCHES if n in MotionParams.field_names()]
    assert sorted(owners) == sorted(SWITCHES)
    # the run's record lists every float of the three structures
    _, _, info = presets.build("paper-fig18", dict(t_max=1.0, stride=0))
    for f in HerdParams.field_names() + MWaypointParams.field_names() + MotionParams.field_names():
        assert f in info, f
    assert get("mwaypoint").group == "mwaypoint"


def _nondefault(key):
    if key.type == "switch":
        return key.choices[1 - key.choices.index(key.default)]
    if key.type == "bool":
        return not key.default
    if key.hi is not None:
        return key.default / 2
    return type(key.default)(key.default * 2 + 1)


@pytest.mark.parametrize("group", ["world", "mwaypoint", "motion"])
def test_a_key_lands_in_its_structure_by_its_target(group):
    """Every key of the group set to a value that is not its default reaches the structure its
    target names, through presets.build and through the sweep kind, with no code naming it."""
    from jaxflock.herding.switches import switch_code
    from jaxflock.sweep.registry import KINDS

    keys = [settings.KEYS[n] for n in settings.names(group)]
    values = {k.name: _nondefault(k) for k in keys}
    sc, cfg, info = presets.build("paper-fig18", dict(values, t_max=1.0, stride=0))
    where = {"HerdParams": sc.herd, "MWaypointParams": sc.policy_params, "MotionParams": sc.motion,
             "MWaypointConfig": cfg.policy_config}
    kind = KINDS["herding"]
    static = {k.name: values[k.name] for k in keys if k.static}
    kcfg = kind.make_config(dict(static, t_max=1.0), 8)
    row = kind.resolve_row(dict({k.name: values[k.name] for k in keys if not k.static},
                                preset="paper-fig18", seed=0))
    ksc = kind.build(row, kcfg)
    kwhere = {"HerdParams": ksc.herd, "MWaypointParams": ksc.policy_params,
              "MotionParams": ksc.motion, "MWaypointConfig": kcfg.policy_config}
    for k in keys:
        head, _, field = k.target.rpartition(".")
        want = switch_code(k.name, values[k.name]) if k.type == "switch" else values[k.name]
        for tree in (where, kwhere):
            got = getattr(tree[head], field)
            assert (got == want if k.static else float(got) == float(want)), (k.name, got, want)
        if not k.static:
            assert info[k.name] == values[k.name], k.name


def test_calibrated_parts_routes_the_flat_names():
    parts = calibrated_parts(R_min=5.0, tau_e=3.0, fly_margin=1.5, selection="greedy")
    assert float(parts["herd"].R_min) == 5.0
    assert float(parts["policy_params"].tau_e) == 3.0
    assert float(parts["policy_params"].selection) == 0.0
    assert float(parts["motion"].fly_margin) == 1.5
    with pytest.raises(ParameterError, match="unknown herding parameter"):
        calibrated_parts(tau=1.0)


def test_mwaypoint_defaults_equal_empty_params():
    """``Scenario.policy_params = ()`` (a scenario built without presets) runs m-waypoint with
    its calibrated parameters: the same summary as the presets' MWaypointParams."""
    import jax
    import numpy as np

    from jaxflock.herding import herd_jit

    sc, cfg, _ = presets.build("paper-fig18", dict(start_distance=60.0, t_max=20.0, stride=0))
    a, _ = herd_jit(jax.random.PRNGKey(0), sc, cfg)
    b, _ = herd_jit(jax.random.PRNGKey(0), sc.replace(policy_params=()),
                    cfg.replace(policy_config=None))
    for k in a:
        np.testing.assert_array_equal(np.asarray(a[k]), np.asarray(b[k]), err_msg=k)
