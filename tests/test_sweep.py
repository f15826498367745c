"""The sweep engine: specs, scenario table, chunk/neighbour/device invariance, retrace guard,
physics of the flock kind, resumable store."""
import json
import os

import jax
import numpy as np
import pandas as pd
import pytest

from jaxflock.cli import main
from jaxflock.params import ParameterError
from jaxflock.sweep import engine
from jaxflock.sweep.engine import KINDS, evaluate, make_mesh, run_sweep
from jaxflock.sweep.spec import SpecError, parse_spec, scenario_table

FLOCK = KINDS["flock"]


def flock_spec(**over):
    d = {
        "sweep": {"kind": "flock", "repeats": 2, "buckets": [4, 8], "chunk_size": 4, "lanes": 2},
        "config": {"t": 1.0, "dt": 0.05},
        "grid": {"n": [3, 6], "k_a": [0.2, 0.4]},
        "base": {"sigma_v": 0.2},
    }
    for k, v in over.items():
        d[k] = v
    return d


# ---------------------------------------------------------------- specs


def test_grid_zip_random_expansion_and_stable_ids():
    data = flock_spec(zip={"k_s": [0.01, 0.02, 0.03], "R_safe": [4.0, 5.0, 6.0]},
                      random={"samples": 4, "k_g": [0.1, 0.3]})
    spec = parse_spec(data)
    t = scenario_table(spec)
    # 2 x 2 grid, 3 zipped, 4 LHS samples, 2 seeds
    assert len(t) == 2 * 2 * 3 * 4 * 2
    assert t["scenario_id"].tolist() == list(range(len(t)))
    # zipped axes move together
    assert set(zip(t["k_s"], t["R_safe"])) == {(0.01, 4.0), (0.02, 5.0), (0.03, 6.0)}
    # Latin hypercube: exactly one sample in each quarter of [0.1, 0.3]
    kg = np.sort(t["k_g"].unique())
    assert len(kg) == 4 and np.all(np.floor((kg - 0.1) / 0.05) == np.arange(4))
    # the same spec expands to the same table (ids are stable); n -> its bucket
    pd.testing.assert_frame_equal(t, scenario_table(parse_spec(data)))
    assert set(t.loc[t.n == 3, "bucket"]) == {4} and set(t.loc[t.n == 6, "bucket"]) == {8}
    assert spec.hash() == parse_spec(data).hash()
    assert spec.hash() != parse_spec(flock_spec(base={"sigma_v": 0.3})).hash()


@pytest.mark.parametrize("mutate, needle", [
    (lambda d: d["grid"].update(k_pp=[1.0]), "[grid] k_pp: unknown parameter"),
    (lambda d: d["grid"].update(k_a=[]), "[grid] k_a: is an empty axis"),
    (lambda d: d["grid"].update(k_g=[-1.0]), "[grid] k_g: invalid value -1.0"),
    (lambda d: d["grid"].update(n=[3, 100]), "largest bucket 8 < largest n 100"),
    (lambda d: d.update(zip={"k_s": [0.1], "R_safe": [4.0, 5.0]}), "[zip]: axes must have one length"),
    (lambda d: d.update(random={"samples": 3, "k_p": [5.0, 5.0]}), "[random] k_p: is an empty range"),
    (lambda d: d.update(bogus={}), "[bogus]: unknown section"),
    (lambda d: d["sweep"].update(mode="fast"), "[sweep] mode"),
    (lambda d: d["sweep"].update(repeats=0), "[sweep] repeats"),
    (lambda d: d["config"].update(steps=3), "[config]: unknown key 'steps'"),
    (lambda d: d["base"].update(k_a=0.1), "[base] k_a: is also varied in [grid]"),
    (lambda d: d["grid"].update(R_safe=[20.0]), "R_safe must satisfy 0 < R_safe < R_com"),
])
def test_one_clear_error_per_mistake(mutate, needle):
    data = flock_spec()
    mutate(data)
    with pytest.raises(SpecError) as exc:
        parse_spec(data, source="x.toml")
    msg = str(exc.value)
    assert needle in msg and "\n" not in msg and msg.startswith("x.toml: ")


# ---------------------------------------------------------------- engine


def _rows(spec):
    t = scenario_table(spec)
    return t, t.to_dict("records")


def _eval(rows, cfg, chunk, mesh=None, order=None):
    order = list(range(len(rows))) if order is None else order
    inputs = [FLOCK.build(rows[i], cfg) for i in order]
    ids = [rows[i]["scenario_id"] for i in order]
    res = evaluate(FLOCK, cfg, inputs, ids, 0, chunk, mesh, lanes=2)
    back = np.argsort(order)
    return {k: v[back] for k, v in res.items()}


def test_results_do_not_depend_on_chunk_neighbours_or_devices():
    """A scenario's numbers are bit-identical whatever the chunk size, the scenarios beside it
    (shuffled order), the padding of the last chunk and the number of devices (2 host CPUs)."""
    spec = parse_spec(flock_spec(grid={"n": [7], "k_a": [0.2, 0.3, 0.4, 0.5, 0.6]}))
    t, rows = _rows(spec)
    cfg = FLOCK.make_config(spec.config, 8)
    ref = _eval(rows, cfg, 4)
    perm = list(np.random.default_rng(0).permutation(len(rows)))
    assert len(jax.devices()) >= 2, "tests/conftest.py sets up 2 host devices"
    for chunk, mesh, order in [(2, None, None), (4, None, perm), (3, None, None),
                               (8, make_mesh(2), perm), (8, make_mesh(2), None)]:
        got = _eval(rows, cfg, chunk, mesh, order)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{k} chunk={chunk}")
    # the inputs differ, so the results must too (the test could fail)
    assert len(np.unique(ref["final_radius_m"])) == len(rows)


def test_retrace_guard_many_chunks_compile_once():
    spec = parse_spec(flock_spec(grid={"n": [3], "k_a": [0.1, 0.2, 0.3, 0.4, 0.5]}))
    t, rows = _rows(spec)
    cfg = FLOCK.make_config(dict(spec.config, t=0.55), 4)  # a config no other test uses
    key = ("flock", cfg, 2)
    before = engine.TRACE_COUNT[key]
    _eval(rows, cfg, 2)  # 10 scenarios -> 5 chunks
    _eval(rows[:3], cfg, 2)  # 2 more chunks, one padded
    assert engine.TRACE_COUNT[key] - before == 1


def test_flock_kind_physics_vcg_decays_at_k_g():
    """Undirected graph: the pair terms of eq. (4) cancel in the mean over birds, so
    v_cg - v_d decays by (1 - k_g dt) per semi-implicit Euler step exactly, for any n,
    while the flock stays one component (R_com graph)."""
    spec = parse_spec(flock_spec(grid={"n": [3, 7], "k_g": [0.1, 0.4]}))
    t, rows = _rows(spec)
    for bucket in (8,):
        cfg = FLOCK.make_config(spec.config, bucket)  # n = 3 and 7 both padded to 8
        res = _eval(rows, cfg, 4)
        kg = np.array([r["k_g"] for r in rows])
        expect = res["initial_v_cg_error_mps"] * (1 - kg * 0.05) ** 20
        np.testing.assert_allclose(res["v_cg_error_mps"], expect, rtol=1e-9)
        assert np.all(res["initial_v_cg_error_mps"] > 1e-3)
        assert np.all(res["n_components"] == 1)


# ---------------------------------------------------------------- store and CLI


def _write_spec(tmp_path, data, name="s.toml"):
    def val(v):
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, list):
            return "[" + ", ".join(val(x) for x in v) + "]"
        return repr(v)

    lines = []
    for sec, body in data.items():
        lines.append(f"[{sec}]")
        for k, v in body.items():
            lines.append(f"{k} = {val(v)}")
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return str(p)


def test_sweep_writes_contract_results_and_resumes(tmp_path, capsys):
    spec_path = _write_spec(tmp_path, flock_spec())
    out = str(tmp_path / "out")
    assert main(["sweep", spec_path, "--out", out, "--json", "--no-progress"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["scenarios"] == res["completed"] == 8
    df = pd.read_parquet(res["results"])
    assert df["scenario_id"].tolist() == list(range(8))
    for col in ("seed", "n", "k_a", "final_radius_m", "fragmented", "v_cg_error_mps"):
        assert col in df
    man = json.load(open(os.path.join(out, "manifest.json")))
    assert man["spec_hash"] == parse_spec(flock_spec()).hash()
    assert man["jax_version"] == jax.__version__ and man["runs"][0]["device"].startswith("cpu")
    # rerun: nothing to do, same table
    assert main(["sweep", spec_path, "--out", out, "--json", "--no-progress"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(res["results"]), df)
    # lose a part (as if the run had died before it): the rerun redoes exactly those rows
    parts = sorted(os.listdir(os.path.join(out, "parts")))
    os.remove(os.path.join(out, "parts", parts[0]))
    assert main(["sweep", spec_path, "--out", out, "--json", "--no-progress",
                 "--chunk-size", "2"]) == 0
    pd.testing.assert_frame_equal(pd.read_parquet(res["results"]), df)


def test_resume_into_dir_of_another_spec_is_refused(tmp_path, capsys):
    spec_path = _write_spec(tmp_path, flock_spec())
    out = str(tmp_path / "out")
    assert main(["sweep", spec_path, "--out", out, "--json", "--no-progress"]) == 0
    before = open(os.path.join(out, "results.parquet"), "rb").read()
    capsys.readouterr()
    rc = main(["sweep", spec_path, "--out", out, "--json", "--no-progress", "--set", "k_p=3"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "another spec" in err and "\n" not in err
    assert open(os.path.join(out, "results.parquet"), "rb").read() == before


def test_cli_bad_spec_is_one_line_exit_2(tmp_path, capsys):
    data = flock_spec()
    data["grid"]["k_a"] = []
    rc = main(["sweep", _write_spec(tmp_path, data), "--out", str(tmp_path / "o"), "--json"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "empty axis" in err and len(err.splitlines()) == 1
    assert not os.path.exists(tmp_path / "o")
    rc = main(["sweep", str(tmp_path / "missing.toml"), "--out", str(tmp_path / "o")])
    assert rc == 2 and "file not found" in capsys.readouterr().err


@pytest.mark.parametrize("over", [
    {},
    {"zip": {"k_p": [1.0, 2.0, 3.0], "k_g": [0.1, 0.2, 0.3]}},
    {"random": {"samples": 5, "k_p": [1.0, 2.0]}, "grid": {"n": [3]}},
    {"sweep": {"kind": "flock", "seeds": [4, 9, 1], "buckets": [8]}},
])
def test_the_raw_count_is_the_validated_count(over):
    """parse_spec checks the table size once, from the raw axes: on a spec that validates that
    count is the table's row count."""
    from jaxflock.sweep.spec import _raw_count, count_scenarios

    data = flock_spec(**over)
    spec = parse_spec(data)
    assert _raw_count(data) == count_scenarios(spec) == len(scenario_table(spec)) > 1
