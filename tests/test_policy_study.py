"""The pursuer-policy study (issues 12-13): a trained policy's folder as a sweep's policy, the
strict success kind, the study's statistics (``jaxflock.analysis.policies``) on hand-made
results, and the shipped study specs. All fast (no rollout)."""
import json

import numpy as np
import pandas as pd
import pytest

from jaxflock.params import ParameterError
from jaxflock.sweep.spec import parse_spec, scenario_table


def _policy_dir(tmp_path, theta=(0.3, -0.2, 0.1, 0.0)):
    d = tmp_path / "pol"
    d.mkdir()
    (d / "policy.json").write_text(json.dumps({"policy": "param", "theta": list(theta)}))
    return d, list(theta)


def _spec(config, base=None, kind="herding"):
    return {"sweep": dict(kind=kind, mode="dpmin", seeds=[1000, 1001], buckets=[8],
                          chunk_size=4, lanes=4),
            "base": dict({"preset": "paper-fig17", "n": 3}, **(base or {})),
            "config": config, "dpmin": dict(lo=20.0, hi=100.0, candidates=4, tol=10.0)}


def test_sweep_spec_takes_a_trained_policy_folder(tmp_path):
    from jaxflock.sweep.registry import KINDS

    d, theta = _policy_dir(tmp_path)
    spec = parse_spec(_spec({"policy": str(d)}, kind="herding-strict"))
    assert spec.config["policy"] == "param" and spec.kind == "herding-strict"
    assert spec.base["policy.theta"] == theta
    table = scenario_table(spec)
    assert all(list(t) == theta for t in table["policy.theta"])
    kind = KINDS[spec.kind]
    row = table.drop(columns=["scenario_id", "bucket"]).iloc[0].to_dict()
    cfg = kind.make_config(dict(spec.config), 8)
    assert cfg.policy == "param"
    sc = kind.build(dict(row, start_distance=60.0), cfg)
    np.testing.assert_allclose(np.asarray(sc.policy_params["theta"]), theta)
    # the folder sets theta: a second theta in the spec is refused, a bad folder is one message
    with pytest.raises(ParameterError, match="policy.theta"):
        parse_spec(_spec({"policy": str(d)}, base={"policy.theta": [0.0] * 4}))
    with pytest.raises(ParameterError, match="not a trained policy folder"):
        parse_spec(_spec({"policy": str(tmp_path / "nope") + "/"}))


def test_strict_kind_needs_the_pursuer_outside_the_pz():
    import jax.numpy as jnp

    from jaxflock.sweep.herding_kind import StrictHerding

    class Fake:
        name = "fake"

        def run(self, key, inputs, cfg):
            return dict(success=jnp.asarray(inputs[0]), pursuer_entered_pz=jnp.asarray(inputs[1]))

    strict = StrictHerding(Fake())
    got = [bool(strict.run(None, (s, p), None)["success"])
           for s, p in ((True, False), (True, True), (False, False), (False, True))]
    assert got == [True, False, False, False]
    assert strict.supports_dpmin and strict.name == "herding-strict"


def _write_folder(root, name, policy, k, rows, kind="herding", preset="paper-fig17"):
    d = root / name
    d.mkdir()
    df = pd.DataFrame(rows)
    df["dpmin_lo_m"] = df["dpmin_m"] - 0.5
    df["dpmin_status"] = np.where(np.isfinite(df["dpmin_m"]), "ok", "above_hi")
    df.to_parquet(d / "results.parquet")
    spec = dict(kind=kind, mode="dpmin", base=dict(preset=preset, n=16),
                config=dict(policy=policy, n_pursuers=k),
                dpmin=dict(lo=20.0, hi=440.0, candidates=8, tol=5.0))
    (d / "manifest.json").write_text(json.dumps(dict(spec=spec)))
    return str(d)


def test_policy_study_statistics_on_known_numbers(tmp_path):
    from jaxflock.analysis import policies

    seeds = [1000, 1001, 1002, 1003]
    d1 = [200.0, 180.0, 220.0, 190.0]
    d2 = [120.0, 90.0, 143.0, 114.0]  # D(2)/D(1) = 0.6, 0.5, 0.65, 0.6
    dp = [100.0, 110.0, np.nan, 95.0]  # one search above hi
    rows = lambda d: [dict(n=16, seed=s, dpmin_m=x, pursuer_entered_pz=0.0) for s, x in zip(seeds, d)]
    folders = [_write_folder(tmp_path, "mw1", "mwaypoint", 1, rows(d1)),
               _write_folder(tmp_path, "mw2", "mwaypoint", 2, rows(d2)),
               _write_folder(tmp_path, "p1", "param", 1, rows(dp), kind="herding-strict"),
               _write_folder(tmp_path, "mw1_8", "mwaypoint", 1, rows(d1), preset="paper-fig16")]
    df = policies.collect(folders)
    assert set(df.loc[df["study"] == "mw1_8", "R_min"]) == {8.0}
    assert set(df.loc[df["study"] == "p1", "strict"]) == {True}
    np.testing.assert_allclose(df.loc[df["study"] == "mw1", "bracket_m"], 0.5)
    summ = {(s["policy"], s["n_pursuers"], s["R_min"]): s for s in policies.summarise(df, B=200)}
    assert summ[("mwaypoint", 1, 5.0)]["median_m"] == pytest.approx(195.0)
    p = summ[("param", 1, 5.0)]
    # the search above the bracket ranks above every measured D_p,min: median of 95, 100, 110, inf
    assert p["median_m"] == pytest.approx(105.0) and p["above_hi"] == 1 and p["ok"] == 3
    assert p["dpmin_per_seed_m"][2] == np.inf
    lo, hi = summ[("mwaypoint", 1, 5.0)]["ci_m"]
    assert 180.0 <= lo <= 195.0 <= hi <= 220.0
    (v,) = policies.pursuer_value(df, B=200)
    assert v["k"] == 2 and v["ratio_median"] == pytest.approx(0.6)
    assert v["saving"] == pytest.approx(0.4) and v["shorter_on"] == 4
    (vs,) = [x for x in policies.versus(df, B=200) if x["R_min"] == 5.0]
    assert vs["ratio"] == pytest.approx(105.0 / 195.0) and vs["worse_on"] == 1
    # the stacked table round-trips through the CSV the report reads
    out = tmp_path / "out"
    res = policies.analyse(folders, B=50, out=str(out))
    back = policies.analyse(table=pd.read_csv(out / "policy_study.csv"), B=50)
    assert [s["median_m"] for s in back["summary"]] == [s["median_m"] for s in res["summary"]]
    assert (out / "policies.png").stat().st_size > 0


def test_a_shipped_policy_is_labelled_by_its_folder(tmp_path):
    from jaxflock.analysis import policies

    theta = json.load(open("policies/param-fig17/policy.json"))["theta"]
    assert policies.policy_label("param", theta) == "param-fig17"
    assert policies.policy_label("param", [0.0, 0.0, 0.0, 0.0]) == "param"
    assert policies.policy_label("mlp", theta) == "mlp"
    assert policies.policy_label("mwaypoint") == "mwaypoint"
    # through a study folder: the folder's theta in [base] names the row
    d = _write_folder(tmp_path, "p1", "param", 1, [dict(n=16, seed=1000, dpmin_m=100.0)],
                      kind="herding-strict")
    man = json.loads(open(f"{d}/manifest.json").read())
    man["spec"]["base"]["policy.theta"] = theta
    open(f"{d}/manifest.json", "w").write(json.dumps(man))
    assert set(policies.collect([d])["policy"]) == {"param-fig17"}


def test_analyse_policies_bad_folder_is_one_line(tmp_path, capsys):
    from jaxflock.cli import main

    rc = main(["analyse", "policies", str(tmp_path / "nothing")])
    assert rc == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_shipped_policy_specs_hold_out_the_training_seeds():
    from jaxflock.sweep.spec import load_spec

    import glob

    train = {"flock_seeds": sorted({s for f in glob.glob("policies/*/policy.json")
                                    for s in json.load(open(f))["spec"]["scenarios"]["flock_seeds"]})}
    assert train["flock_seeds"]
    for name, R, ns in (("n16_5m", 5.0, {16}), ("n16_8m", 8.0, {16}),
                        ("n_5m", 5.0, {2, 4, 8, 32, 64}), ("n_8m", 8.0, {2, 4, 8, 32, 64})):
        spec = load_spec(f"sweeps/policies/{name}.toml")
        t = scenario_table(spec)
        assert spec.mode == "dpmin" and set(t["n"]) == ns and set(t["R_min"]) == {R}
        assert t.groupby("n")["seed"].nunique().min() >= 8
        assert not set(t["seed"]) & set(train["flock_seeds"])
    with pytest.raises(ParameterError):
        from jaxflock.herding.policies.store import load

        load("sweeps/policies")


@pytest.mark.parametrize("name", ["param-fig17", "param-fig16", "mlp-fig17"])
def test_shipped_policy_is_what_its_spec_trains(name):
    """policies/NAME: policy.json's spec is spec.toml's (merged over the defaults the training
    saw), its theta has the policy's length and is finite."""
    from jaxflock.herding.policies.learned import param_dim
    from jaxflock.optimise.train import DEFAULTS, load_spec

    rec = json.load(open(f"policies/{name}/policy.json"))
    spec = load_spec(f"policies/{name}/spec.toml")
    # keys added to DEFAULTS after a policy was trained take their defaults, which are the
    # rules it was trained with (es.ties = "index", es.select = "best")
    old = {t: dict({k: DEFAULTS[t][k] for k in DEFAULTS[t]}, **v) for t, v in rec["spec"].items()}
    assert old == spec
    assert len(rec["theta"]) == param_dim(rec["policy"]) and np.all(np.isfinite(rec["theta"]))
    assert rec["policy"] == spec["policy"]["name"]


def test_success_vs_start_finds_a_second_failure_window(tmp_path):
    from jaxflock.analysis import policies

    d = tmp_path / "svs"
    d.mkdir()
    starts = [100.0, 200.0, 300.0, 400.0]
    succ = [False, True, False, True]  # succeeds from 200 m, fails again at 300 m
    pd.DataFrame(dict(start_distance=starts, R_min=5.0, success=succ,
                      pursuer_entered_pz=[False, True, False, False])).to_parquet(
        d / "results.parquet")
    (d / "manifest.json").write_text(json.dumps(dict(spec=dict(
        kind="herding", mode="simulate", config=dict(policy="drive")))))
    res = policies.success_vs_start([str(d)])
    (w,) = res["windows"]
    assert w["first_all_success_m"] == 200.0 and w["fails_again_at_m"] == [300.0]
    # strict: the 200 m success had the pursuer in the PZ, so the first success is 400 m
    spec = json.loads((d / "manifest.json").read_text())
    spec["spec"]["kind"] = "herding-strict"
    (d / "manifest.json").write_text(json.dumps(spec))
    (w,) = policies.success_vs_start([str(d)])["windows"]
    assert w["first_all_success_m"] == 400.0 and w["fails_again_at_m"] == []
    assert "1/1 (PZ 1)" in policies.success_markdown(res)
