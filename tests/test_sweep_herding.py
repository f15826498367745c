"""The herding kind in the engine, the D_p,min search on real herding runs, `jaxflock dpmin`.

Every test here shares one compiled program (bucket 8, lanes 4, chunks of 4, t_max 525 s, the
config of sweeps/smoke.toml), so the file costs one compilation."""
import json
import math

import numpy as np
import pytest

pytest.importorskip("jaxflock.herding")

from jaxflock import metrics  # noqa: E402
from jaxflock.cli import main  # noqa: E402
from jaxflock.sweep.dpmin import dpmin_search, theorem2  # noqa: E402
from jaxflock.sweep.engine import KINDS, evaluate  # noqa: E402
from jaxflock.sweep.herding_kind import resolve  # noqa: E402
from jaxflock.sweep.spec import DpminSettings, parse_spec, scenario_table  # noqa: E402

KIND = KINDS["herding"]
CONFIG = {"t_max": 525.0}  # = sweeps/smoke.toml's derived t_max: one compile for all
SPEC = {
    "sweep": {"kind": "herding", "repeats": 2, "buckets": [8], "chunk_size": 4, "lanes": 4},
    "base": {"preset": "paper-fig17"},
    "config": CONFIG,
    "grid": {"n": [3, 5], "start_distance": [60.0, 250.0]},
}


@pytest.fixture(scope="module")
def cfg():
    return KIND.make_config(CONFIG, 8)


def _run(rows, cfg, order=None):
    order = list(range(len(rows))) if order is None else list(order)
    inputs = [KIND.build(rows[i], cfg) for i in order]
    res = evaluate(KIND, cfg, inputs, [rows[i]["scenario_id"] for i in order], 0, 4, lanes=4)
    back = np.argsort(order)
    return {k: v[back] for k, v in res.items()}


def test_herding_rows_follow_the_contract_and_ignore_their_neighbours(cfg):
    rows = scenario_table(parse_spec(SPEC)).to_dict("records")
    assert [r["n"] for r in rows] == [3, 3, 3, 3, 5, 5, 5, 5]
    a = _run(rows, cfg)
    b = _run(rows, cfg, order=[5, 2, 7, 0, 3, 6, 1, 4])  # every chunk gets new neighbours
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    # the start distance is where the row put the CG; success as CONTRACT.md defines it
    np.testing.assert_allclose(a["start_distance_m"], [r["start_distance"] for r in rows],
                               atol=1e-9)
    assert np.all(a["success"] == (a["reached_line"] & ~a["entered_pz"] & ~a["fragmented"]))
    # from 250 m every flock is herded (Fig. 17-18 herd within about 150-270 m); from 60 m,
    # 2 R_div, far inside the cone of eq. (18), none is
    far = np.array([r["start_distance"] == 250.0 for r in rows])
    assert np.all(a["success"][far]) and not np.any(a["success"][~far])


def test_the_flock_is_relaxed_on_the_sweeps_graph():
    # [config] graph = "sknn:3": the row's flock is relaxed on that graph (adjacent birds near
    # R_safe = 5 m), as jaxflock simulate --set graph=sknn:3 does, not on the undirected one
    row = dict(preset="paper-fig17", n=16, seed=0, start_distance=500.0, scenario_id=0)
    spacing = {}
    for graph in ("undirected", "sknn:3"):
        cfg = KIND.make_config(dict(CONFIG, graph=graph), 16)
        sc = KIND.build(resolve(row), cfg)  # a table row is resolved once
        spacing[graph] = float(metrics.mean_nearest_distance(sc.x0, sc.mask))
    assert spacing["undirected"] < 3.0 and 4.5 < spacing["sknn:3"] < 5.3, spacing


def test_dpmin_search_on_herding_is_consistent_with_single_runs(cfg):
    spec = parse_spec(dict(SPEC, grid={}, base={"preset": "paper-fig17", "n": 5}))
    rows = scenario_table(spec).to_dict("records")[:1]
    settings = DpminSettings(lo=40.0, hi=250.0, candidates=4, tol=20.0)
    out = dpmin_search(KIND, cfg, rows, [0], 0, settings, 4, lanes=4)
    assert out["dpmin_status"][0] == "ok"
    d, f = out["dpmin_m"][0], out["dpmin_lo_m"][0]
    assert 40.0 < d <= 250.0 and 0 < d - f <= 20.0
    # rerun the scenario (same key) at the two ends of the bracket: succeeds at d, fails at f
    again = _run([dict(rows[0], start_distance=d), dict(rows[0], start_distance=f)], cfg)
    assert list(again["success"]) == [True, False]
    assert again["theta_rad"][0] == out["theta_rad"][0]
    # Theorem 2 from the measured theta, tau_e, tau_f of the run at dpmin (eq. 20, R_div 30 m)
    assert out["dpmin_theorem2_m"][0] == pytest.approx(
        30.0 / math.tan(out["theta_rad"][0]) * (1 + out["tau_f_s"][0] / out["tau_e_s"][0]))
    assert theorem2(30.0, out["theta_rad"][0], out["tau_e_s"][0], out["tau_f_s"][0]) > 0


def test_dpmin_search_on_herding_same_numbers_for_any_lanes_and_chunk(cfg):
    """The top-down search (candidates below a known failure never run) gives the numbers of
    running every candidate, and the same numbers with one lane, four, or chunks of 8."""
    spec = parse_spec(dict(SPEC, grid={"n": [3, 5]}, base={"preset": "paper-fig17"}))
    rows = scenario_table(spec).to_dict("records")[:3]
    ids = [r["scenario_id"] for r in rows]
    settings = DpminSettings(lo=40.0, hi=250.0, candidates=4, tol=20.0)
    ref = [evaluate(KIND, cfg, [KIND.build(dict(r, start_distance=float(d)), cfg)
                                for d in np.linspace(40.0, 250.0, 4)], [i] * 4, 0, 4, lanes=4)
           for r, i in zip(rows, ids)]
    outs = [dpmin_search(KIND, cfg, rows, ids, 0, settings, chunk, lanes=lanes)
            for chunk, lanes in [(4, 4), (4, 1), (8, 4)]]
    for out in outs[1:]:
        for k in outs[0]:
            np.testing.assert_array_equal(out[k] if k != "dpmin_evaluations" else 0,
                                          outs[0][k] if k != "dpmin_evaluations" else 0,
                                          err_msg=k)
    for a, (r, out) in enumerate(zip(ref, [outs[0]] * 3)):
        fail = np.flatnonzero(~r["success"].astype(bool))
        if out["dpmin_status"][a] == "ok":  # the bracket's round: the last failure, the next
            assert out["dpmin_lo_m"][a] >= np.linspace(40.0, 250.0, 4)[fail[-1]]
            assert out["dpmin_m"][a] <= np.linspace(40.0, 250.0, 4)[fail[-1] + 1]
    assert np.all(outs[0]["dpmin_evaluations"] <= 4 * 3)


def test_dpmin_command_prints_contract_fields(capsys):
    rc = main(["dpmin", "--preset", "paper-fig18", "--json", "--candidates", "4", "--lanes", "4",
               "--lo", "40", "--hi", "250", "--tol", "20", "--set", "t_max=525"])
    assert rc == 0
    res = json.loads(capsys.readouterr().out)
    for k in ("dpmin_m", "dpmin_theorem2_m", "theta_rad", "tau_e_s", "tau_f_s"):
        assert isinstance(res[k], float) and math.isfinite(res[k]), k
    assert res["n"] == resolve({"preset": "paper-fig18"})["n"] == 5
    assert res["dpmin_lo_m"] < res["dpmin_m"] <= res["dpmin_lo_m"] + 20.0
    assert res["dpmin_theorem2_m"] == pytest.approx(
        res["R_div_m"] / math.tan(res["theta_rad"]) * (1 + res["tau_f_s"] / res["tau_e_s"]),
        rel=1e-6)


def test_dpmin_command_bad_input_is_one_line(capsys):
    assert main(["dpmin", "--preset", "paper-fig99", "--json"]) == 2
    assert "unknown preset" in capsys.readouterr().err
    assert main(["dpmin", "--preset", "paper-fig17", "--set", "k_pp=3", "--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert "k_pp" in err and len(err.splitlines()) == 1


def test_smoke_sweep_cli_writes_contract_results(tmp_path, capsys):
    from jaxflock.sweep.spec import load_spec

    assert dict(load_spec("sweeps/smoke.toml").config) == CONFIG
    out = str(tmp_path / "smoke")
    assert main(["sweep", "sweeps/smoke.toml", "--out", out, "--json", "--no-progress"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["scenarios"] == res["completed"] == 8
    import pandas as pd

    df = pd.read_parquet(res["results"])
    contract = ["scenario_id", "seed", "n", "start_distance", "success", "entered_pz",
                "fragmented", "start_distance_m", "herding_distance_m", "min_pz_clearance_m",
                "initial_radius_m", "max_radius_m", "final_radius_m", "min_pursuer_distance_m",
                "sim_time_s", "theta_rad", "tau_e_s", "tau_f_s"]
    assert [c for c in contract if c not in df.columns] == []
    assert df["scenario_id"].tolist() == list(range(8))
    np.testing.assert_allclose(df["start_distance_m"], df["start_distance"], atol=1e-9)
    # a successful herd has a herding distance; the PZ was never entered
    ok = df["success"].to_numpy(bool)
    assert np.all(np.isfinite(df["herding_distance_m"][ok])) and not df["entered_pz"][ok].any()
    assert np.all(df["min_pz_clearance_m"][ok] > 0)


def test_shipped_specs_parse_and_cover_what_they_promise():
    from jaxflock.sweep.spec import load_spec

    specs = {name: load_spec(f"sweeps/{name}.toml") for name in
             ("smoke", "dpmin_vs_n", "dpmin_quick", "theorem2", "kp_ragg", "fig16_start",
              "dpmin_sparse")}
    assert all(s.kind == "herding" for s in specs.values())
    t = scenario_table(specs["dpmin_vs_n"])
    assert specs["dpmin_vs_n"].mode == "dpmin" and t["n"].min() == 2 and t["n"].max() == 64
    assert t.groupby("n")["seed"].nunique().min() >= 16
    assert set(specs["theorem2"].varied) == {"k_p", "R_agg", "tau_e"}
    assert set(specs["kp_ragg"].varied) == {"k_p", "R_agg"}
    assert set(specs["fig16_start"].varied) == {"start_distance"}
    assert len(scenario_table(specs["fig16_start"])) == 64
    sparse = specs["dpmin_sparse"]
    assert sparse.mode == "dpmin" and sparse.config["graph"] == "sknn:3"
    assert len(scenario_table(specs["smoke"])) <= 8


@pytest.mark.slow
def test_herding_results_do_not_depend_on_chunk_size_or_devices(cfg):
    """The engine's invariance (tests/test_sweep.py, flock kind) on real herding runs: three
    more compilations (chunk 8; 2 devices), so kept out of the default run."""
    from jaxflock.sweep.engine import make_mesh

    rows = scenario_table(parse_spec(SPEC)).to_dict("records")
    ref = _run(rows, cfg)
    inputs = [KIND.build(r, cfg) for r in rows]
    ids = [r["scenario_id"] for r in rows]
    for chunk, mesh in [(8, None), (8, make_mesh(2)), (16, make_mesh(2))]:
        got = evaluate(KIND, cfg, inputs, ids, 0, chunk, mesh, lanes=4)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{k} chunk={chunk}")


def test_set_puts_dotted_parameters_in_base_and_only_a_leading_section_elsewhere(tmp_path,
                                                                               capsys):
    """`--set response.a_max=2` is [base]'s response.a_max (its first dot names no section),
    `--set config.response.tau_max=3` is [config]'s response.tau_max, `--set policy.radius=30`
    [base]'s policy.radius; the scenario table carries them."""
    from jaxflock.commands.sweep import load_with_sets

    spec = load_with_sets("sweeps/smoke.toml", [
        "response.a_max=2.5", "wind.speed=0.5", "policy.radius=30",
        "config.response.tau_max=3", "config.policy=hold", "config.t_max=525"])
    assert spec.base["response.a_max"] == 2.5 and spec.base["wind.speed"] == 0.5
    assert spec.base["policy.radius"] == 30
    assert spec.config["response.tau_max"] == 3 and spec.config["policy"] == "hold"
    rows = scenario_table(spec)
    assert set(rows["response.a_max"]) == {2.5} and set(rows["policy.radius"]) == {30}
    # a parameter the kind does not know is still refused, one line, exit 2
    rc = main(["sweep", "sweeps/smoke.toml", "--out", str(tmp_path / "out"), "--set", "response.nope=1"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "response.nope" in err and "\n" not in err


@pytest.mark.parametrize("field", ["lo", "hi", "tol"])
def test_dpmin_settings_refuse_a_bool(field):
    """`[dpmin] lo = true` is no start distance (it read as 1 m before)."""
    from jaxflock.sweep.spec import SpecError

    dp = {"lo": 50.0, "hi": 300.0, "candidates": 4, "tol": 5.0, field: True}
    data = {"sweep": {"kind": "herding", "mode": "dpmin", "buckets": [8]},
            "base": {"preset": "paper-fig17", "n": 3}, "config": CONFIG, "dpmin": dp}
    with pytest.raises(SpecError) as exc:
        parse_spec(data, source="x.toml")
    msg = str(exc.value)
    assert msg == f"x.toml: [dpmin] {field} must be a number, got True"
    with pytest.raises(SpecError):
        DpminSettings(**dp)
    # and a number is still taken
    assert parse_spec(dict(data, dpmin=dict(dp, **{field: 1.0 if field != "hi" else 300.0}))
                      ).dpmin.tol > 0


@pytest.mark.parametrize("t_max", [0, -1.0, float("nan"), "x", True])
def test_a_bad_config_t_max_is_refused_naming_it(t_max):
    from jaxflock.sweep.spec import SpecError

    data = {"sweep": {"kind": "herding", "buckets": [8]}, "base": {"n": 3},
            "config": {"t_max": t_max}}
    with pytest.raises(SpecError) as exc:
        parse_spec(data, source="x.toml")
    msg = str(exc.value)
    assert msg.startswith("x.toml: [config]: t_max must be") and "\n" not in msg


@pytest.mark.parametrize("seed", ["-1", str(2**31), "1.5"])
def test_dpmin_seed_out_of_range_is_refused_by_its_type(seed, capsys):
    """--seed is range-checked by its argparse type (run() has no second check)."""
    assert main(["dpmin", "--seed", seed]) == 2
    err = capsys.readouterr().err.strip()
    assert "--seed" in err and "\n" not in err
