"""The robustness study (issue 14 item 5): its specs cover the brief, its analysis counts and
bounds success rates correctly, and a tiny version runs end to end through `jaxflock sweep` and
`jaxflock analyse robustness` (slow)."""
import glob
import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaxflock.analysis import robustness
from jaxflock.herding.policies.store import load as load_policy
from jaxflock.sweep.spec import load_spec, scenario_table

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SPECS = sorted(glob.glob(os.path.join(ROOT, "sweeps", "robustness", "*.toml")))


#: the recorded nominal D_p,min of each policy (sweeps/robustness_dpmin/, the study's record)
NOMINAL = os.path.join(ROOT, "studies", "robustness", "dpmin_nominal.json")


def test_specs_cover_the_brief(monkeypatch):
    monkeypatch.chdir(ROOT)  # the param specs name the policy folder relative to the repository
    total, seen = 0, {}
    with open(NOMINAL) as fh:
        nominal = json.load(fh)["dpmin_median_m"]
    theta = load_policy("policies/param-fig17")["theta"]
    for f in SPECS:
        spec = load_spec(f)
        table = scenario_table(spec)
        total += len(table)
        pol, resp = spec.config["policy"], spec.config.get("response", "paper")
        seen.setdefault(pol, set()).add(resp)
        # every policy starts at 1.2x its own nominal D_p,min (rounded to the metre)
        assert set(table["n"]) == {16}
        assert set(table["start_distance"]) == {round(1.2 * nominal[pol])}, f
        assert spec.mode == "simulate"
        if pol == "param":  # the trained folder's theta, read from the folder
            assert all(list(t) == theta for t in table["policy.theta"])
        if resp == "paper":
            kb = sorted(set(np.round(table["belief.k_p"] / 10.0, 2)))
            assert kb == [0.5, 0.71, 1.0, 1.41, 2.0]
            assert sorted(set(table["obs.sigma"])) == [0.0, 0.5, 1.0, 2.0]
            assert sorted(set(table["wind.speed"])) == [0.0, 1.0, 2.0, 3.0]
            assert len(set(table["wind.heading_deg"])) >= 3
    assert set(seen) == {"mwaypoint", "hold", "drive", "param"}
    for pol, resps in seen.items():
        assert resps == {"paper", "saturated", "delayed", "smooth", "heterogeneous"}, pol
    assert total >= 5000


def _fake(tmp, name, policy, response, success, extra=None):
    d = tmp / name
    d.mkdir()
    spec = {"config": {"policy": policy, **({"response": response} if response else {})},
            "base": {}}
    (d / "manifest.json").write_text(json.dumps({"spec": spec}))
    n = len(success)
    df = pd.DataFrame({"success": success, "k_p": 10.0, "approach_break_fraction": 0.0,
                       "start_distance_m": 180.0,
                       "approach_violation_m": 0.0, "herding_distance_m": 100.0,
                       "min_pursuer_distance_m": 6.0,
                       **(extra or {})}, index=range(n))
    df.to_parquet(d / "results.parquet")


def test_analysis_counts_axes_and_wilson(tmp_path):
    # 10 nominal runs (7 succeed), 10 at belief x2 (1 succeeds), 10 at sigma 2 m (0 succeed)
    succ = [True] * 7 + [False] * 3 + [True] * 1 + [False] * 9 + [False] * 10
    extra = {"belief.k_p": [10.0] * 10 + [20.0] * 10 + [10.0] * 10,
             "obs.sigma": [0.0] * 20 + [2.0] * 10, "wind.speed": 0.0, "wind.heading_deg": 0.0}
    _fake(tmp_path, "a", "hold", None, succ, extra)
    _fake(tmp_path, "b", "hold", "smooth", [True] * 5 + [False] * 5)
    rows = robustness.summarise(robustness.load(str(tmp_path)))
    by = {(r["axis"], r["value"]): r for r in rows}
    assert by[("nominal", "nominal")]["successes"] == 7 and by[("nominal", "nominal")]["runs"] == 10
    assert by[("belief", "x2.00")]["rate"] == 0.1
    assert by[("sigma", "2 m")]["rate"] == 0.0 and by[("response", "smooth")]["rate"] == 0.5
    # Wilson 95 % of 7/10: [0.3968, 0.8922] (Wilson 1927; the textbook value)
    r = by[("nominal", "nominal")]
    assert r["lo"] == pytest.approx(0.3968, abs=1e-4) and r["hi"] == pytest.approx(0.8922, abs=1e-4)
    # a D_p,min study of the same policy: nominal 150 m (median of 140, 150, 160), belief x2
    # 300 m on two seeds, above the bracket on one (median 300 m)
    dp = [dict(policy="hold", axis="nominal", value="nominal", seeds=3,
               dpmin_median_m=150.0, dpmin_m=[140.0, 150.0, 160.0], above_hi=0),
          dict(policy="hold", axis="belief", value="x2.00", seeds=3, dpmin_median_m=300.0,
               dpmin_m=[300.0, 300.0, math.inf], above_hi=1)]
    g = robustness.per_policy(rows, dp)["hold"]
    # the start is the rows' start_distance_m (180 m), 1.2x the nominal D_p,min; the shift is
    # the median ratio 300 / 150; worst: belief 0.1 at x2; breaks: Wilson upper bound < 0.5
    # (1/10: 0.40; 0/10: 0.28; 5/10: 0.76 does not)
    assert g["start_m"] == 180.0 and g["dpmin_nominal_m"] == 150.0
    assert g["start_multiple"] == pytest.approx(1.2)
    assert g["dpmin_shift"] == {"belief: x2.00": pytest.approx(2.0)}
    assert g["worst"]["belief"] == dict(rate=0.1, at="x2.00")
    assert robustness.equal_margins({"a": g, "b": dict(g, start_multiple=1.25)})
    assert not robustness.equal_margins({"a": g, "b": dict(g, start_multiple=1.3)})
    assert robustness.equal_margins(robustness.per_policy(rows)) is None
    assert "sigma: 2 m" in g["breaks"] and "belief: x2.00" in g["breaks"]
    assert not any(b.startswith("response") for b in g["breaks"])


@pytest.mark.slow
def test_tiny_study_runs_end_to_end(tmp_path, monkeypatch):
    """Two policies x (nominal, belief x 2, sigma 1 m, wind 2 m/s) and one response model, 2
    seeds each, through the CLI; the analysis reads what the sweeps wrote."""
    monkeypatch.chdir(ROOT)
    jx = [sys.executable, "-m", "jaxflock"]
    specs = []
    for name in ("mwaypoint", "hold_saturated"):
        txt = open(os.path.join(ROOT, "sweeps", "robustness", f"{name}.toml")).read()
        txt = txt.replace("repeats = 64", "repeats = 2").replace("chunk_size = 64",
                                                                 "chunk_size = 8")
        txt = txt.replace("lanes = 16", "lanes = 4")
        if "[zip]" in txt:
            txt = txt[:txt.index("[zip]")] + (
                '[zip]\n"belief.k_p" = [10.0, 20.0, 10.0, 10.0]\n'
                '"obs.sigma" = [0.0, 0.0, 1.0, 0.0]\n"wind.speed" = [0.0, 0.0, 0.0, 2.0]\n'
                '"wind.heading_deg" = [0.0, 0.0, 0.0, 90.0]\n')
        p = tmp_path / f"{name}.toml"
        p.write_text(txt)
        specs.append((name, p))
    for name, p in specs:
        r = subprocess.run(jx + ["sweep", str(p), "--out", str(tmp_path / "res" / name),
                                 "--no-progress"], capture_output=True, text=True)
        assert r.returncode == 0, r.stderr[-2000:]
    r = subprocess.run(jx + ["analyse", "robustness", str(tmp_path / "res"), "--json"],
                       capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["rollouts"] == 4 * 2 + 2 and out["points"] == 5
    assert set(out["per_policy"]) == {"mwaypoint", "hold"} and out["equal_margins"] is None
    for f in out["files"]["figures"].values():
        assert os.path.getsize(f) > 1000
    df = robustness.load(str(tmp_path / "res"))
    assert set(df["axis"]) == {"nominal", "belief", "sigma", "wind", "response"}
    # the tracker's new fields are there, and no run has a negative or >1 break fraction
    assert np.all((df["approach_break_fraction"].fillna(0) >= 0)
                  & (df["approach_break_fraction"].fillna(0) <= 1))
    assert not math.isnan(df["success"].astype(float).mean())
