"""The key table (jaxflock.settings): its defaults are the structures' own, every settable field
has a key, an unknown key says ``did you mean``, one rule splits ``--set`` pairs for every command,
and docs/keys.md is the table's own rendering."""
import ast
import dataclasses
import os

import numpy as np
import pytest

from jaxflock import presets, settings
from jaxflock.commands._shared import parse_sets
from jaxflock.params import FlockParams, ParameterError

ROOT = os.path.join(os.path.dirname(__file__), os.pardir)


def _structure_defaults():
    from jaxflock.herding import (HerdConfig, HerdParams, MotionParams, MWaypointConfig,
                                  MWaypointParams)
    from jaxflock.herding.scenario import SWITCHES, switch_name
    from jaxflock.herding.tracker import ObsParams
    from jaxflock.response import ResponseParams
    from jaxflock.wind import WindParams

    def floats(st):
        return {f: (switch_name(f, getattr(st, f)) if f in SWITCHES else float(getattr(st, f)))
                for f in st.field_names()}
    fp = FlockParams.paper()
    return {
        "FlockParams": {f: (list(np.asarray(fp.v_d, float)) if f == "v_d" else
                            float(getattr(fp, f))) for f in FlockParams.field_names()},
        "HerdParams": floats(HerdParams.calibrated()),
        "MWaypointParams": floats(MWaypointParams.calibrated()),
        "MotionParams": floats(MotionParams.calibrated()),
        "HerdConfig": {f.name: f.default for f in dataclasses.fields(HerdConfig)},
        "MWaypointConfig": {f.name: f.default for f in dataclasses.fields(MWaypointConfig)},
        "ResponseParams": {f: float(getattr(ResponseParams.defaults(), f))
                           for f in ResponseParams.field_names()},
        "WindParams": {f: float(getattr(WindParams.calm(), f)) for f in WindParams.field_names()},
        "ObsParams": {f: float(getattr(ObsParams.defaults(), f)) for f in ObsParams.field_names()},
    }


def test_the_table_defaults_are_the_structures_defaults():
    structs = _structure_defaults()
    checked = 0
    for key in settings.KEYS.values():
        head, _, field = key.target.rpartition(".")
        if head not in structs or key.default is None:
            continue
        want = structs[head][field]
        got = list(key.default) if isinstance(key.default, tuple) else key.default
        assert got == want, (key.name, got, want)
        checked += 1
    assert checked > 50


def test_every_settable_field_has_a_key():
    structs = _structure_defaults()
    # fields the engine sets itself (loop length from t_max / steps, the progress hook, the
    # policy's own config: built from its keys, MWaypointConfig's for m-waypoint)
    engine = {"HerdConfig": {"steps", "progress", "policy_config"}}
    for head, fields in structs.items():
        keyed = {k.target.rpartition(".")[2] for k in settings.KEYS.values()
                 if k.target.rpartition(".")[0] == head}
        missing = set(fields) - keyed - engine.get(head, set())
        assert not missing, (head, missing)
    assert set(presets.BELIEF_FIELDS) == {k[7:] for k in settings.names("belief", static=False)}
    scen = {k for k in presets.scenario_defaults()}
    assert scen == set(settings.names("scenario")) - {"steps"}


def test_the_response_models_are_the_registry():
    from jaxflock.response import KINDS

    assert set(settings.KEYS["response"].choices) == set(KINDS)
    assert set(settings.KEYS["belief.response"].choices) == set(KINDS)


def test_the_policy_keys_are_declared_by_the_policies():
    from jaxflock import catalog
    from jaxflock.herding import policies

    shipped = [n for n in policies.names()  # (tests may register policies of their own)
               if policies.get(n).act.__module__.startswith("jaxflock.")]
    assert {n: tuple(policies.get(n).keys) for n in shipped} == catalog.POLICY_KEYS
    declared = {settings.POLICY_PREFIX + k for n in shipped for k in policies.get(n).keys}
    assert set(settings.policy_keys()) == declared and "policy.theta" in declared


def test_the_key_table_answers_without_jax():
    import subprocess
    import sys

    code = ("import sys; from jaxflock import settings; settings.describe(); "
            "from jaxflock.cli import main; main(['keys']); "
            "assert 'jax' not in sys.modules, 'jax imported'")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    assert "policy.theta" in r.stdout


def test_unknown_keys_say_did_you_mean():
    with pytest.raises(ParameterError, match="did you mean k_p"):
        presets.build("paper-fig17", {"k_pp": 3})
    with pytest.raises(ParameterError, match="did you mean tau_e"):
        settings.split({"tau_ee": 3})
    with pytest.raises(ParameterError, match="did you mean response.a_max"):
        settings.lookup("response.amax")
    with pytest.raises(ParameterError, match=r"one of greedy \| paper"):
        settings.check("selection", "gredy")


def test_simulate_refuses_a_misspelt_key_with_its_suggestion(capsys):
    from jaxflock import cli

    rc = cli.main(["simulate", "--preset", "paper-fig17", "--set", "k_pp=3"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "did you mean k_p" in err[0], err


@pytest.mark.parametrize("name,value,want", [
    ("n", 16.0, 16), ("dt", 1, 1.0), ("R_min", "R_agg", "R_agg"), ("selection", 0, 0.0),
    ("v_d", [1, 0, 0], [1.0, 0.0, 0.0]), ("obs.drop", 0.5, 0.5), ("policy.theta", [1.0, 2.0],
                                                                   [1.0, 2.0]),
])
def test_check_coerces_good_values(name, value, want):
    assert settings.check(name, value) == want


@pytest.mark.parametrize("name,value,match", [
    ("n", 0, "n must be >= 1"), ("n", 1.5, "integer"), ("dt", 0.0, "dt must be > 0"),
    ("dt", float("nan"), "finite"), ("obs.drop", 1.5, "<= 1"), ("v_d", [1, 0], "3 finite"),
    ("early_exit", 1, "true or false"), ("R_min", "R_aggr", "did you mean R_agg"),
    ("shape", "hex", "dense | linear"), ("k_s", "abc", "k_s must be a finite number"),
])
def test_check_refuses_bad_values(name, value, match):
    with pytest.raises(ParameterError, match=match):
        settings.check(name, value)


def test_config_prefix_and_plain_key_are_the_same_key():
    assert settings.split({"config.dt": 0.1}) == settings.split({"dt": 0.1}) == ({}, {"dt": 0.1})
    rows, config = settings.split({"k_p": 3, "t_max": 50, "m": 3, "response.a_max": 1.0,
                                   "response": "saturated", "policy.theta": [0.0]})
    assert rows == {"k_p": 3, "response.a_max": 1.0, "policy.theta": [0.0]}
    assert config == {"t_max": 50, "m": 3, "response": "saturated"}


def _sweep_spec(tmp_path, sets):
    from jaxflock.commands.sweep import load_with_sets

    p = tmp_path / "s.toml"
    p.write_text('[sweep]\nkind = "herding"\n[base]\npreset = "paper-fig18"\n'
                 '[grid]\nn = [5]\n[config]\nt_max = 10.0\n')
    return load_with_sets(str(p), sets)


@pytest.mark.parametrize("pair", ["dt=0.1", "config.dt=0.1"])
def test_dt_means_the_same_in_simulate_dpmin_sweep_and_policy_eval(tmp_path, pair):
    """``--set dt=0.1`` reaches the compiled program's config as dt = 0.1 in the four commands
    that take --set pairs for a herding run, each by the path the command itself takes."""
    from jaxflock.commands.dpmin import dpmin_spec
    from jaxflock.optimise.evaluate import split_sets
    from jaxflock.sweep.registry import KINDS
    from jaxflock.sweep.spec import parse_spec

    sets = parse_sets([pair])
    kind = KINDS["herding"]
    # simulate: presets.build of the --set pairs
    _, cfg, info = presets.build("paper-fig18", sets)
    assert cfg.dt == 0.1 and info["dt"] == 0.1
    # dpmin: its one-scenario spec
    spec = parse_spec(dpmin_spec("paper-fig18", 0, sets, 20.0, 400.0, 4, 5.0))
    assert kind.make_config(dict(spec.config, t_max=10.0), 8).dt == 0.1
    # sweep --set
    spec = _sweep_spec(tmp_path, [pair])
    assert spec.config["dt"] == 0.1 and kind.make_config(spec.config, 8).dt == 0.1
    # policy eval --set: the config part of its split
    rows, config = split_sets(sets)
    assert rows == {} and kind.make_config(dict(config, t_max=10.0), 8).dt == 0.1


#: names that hold a list of keys of one group; only jaxflock.settings may define them
_GROUP_LISTS = {"CONFIG_KEYS", "RESPONSE_KEYS", "WIND_KEYS", "BELIEF_KEYS", "OBS_KEYS",
                "SCENARIO_KEYS", "CONFIG_ALIASES", "all_keys"}


def _modules_that_split_sets() -> set[str]:
    """Modules that know a key's group by themselves: they define or use a list of one group's
    keys, or strip the ``config.``/``base.`` prefixes of a key."""
    found = set()
    pkg = os.path.join(ROOT, "jaxflock")
    for d, _, files in os.walk(pkg):
        for f in files:
            if not f.endswith(".py"):
                continue
            path = os.path.join(d, f)
            tree = ast.parse(open(path).read())
            mod = os.path.relpath(path, ROOT)[:-3].replace(os.sep, ".")
            for node in ast.walk(tree):
                if isinstance(node, ast.Name) and node.id in _GROUP_LISTS or \
                        isinstance(node, ast.Attribute) and node.attr in _GROUP_LISTS or \
                        isinstance(node, ast.Constant) and node.value in ("config.", "base."):
                    found.add(mod)
    return found


def test_one_module_splits_set_pairs():
    assert _modules_that_split_sets() == {"jaxflock.settings"}


def test_docs_key_table_is_the_tables_rendering():
    from jaxflock.commands.keys import markdown

    text = open(os.path.join(ROOT, "docs", "keys.md")).read()
    assert markdown(settings.describe()) in text, \
        "docs/keys.md is stale: regenerate it with `jaxflock keys --markdown`"


def test_keys_command_prints_the_table(capsys):
    import json

    from jaxflock import cli

    assert cli.main(["keys", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["keys"]
    assert {r["key"] for r in rows} >= set(settings.KEYS) | {"policy.theta"}
    assert cli.main(["keys", "mwaypont"]) == 2
    assert "did you mean mwaypoint" in capsys.readouterr().err
