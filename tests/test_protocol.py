"""The evaluation protocols (jaxflock.optimise.protocol, ``policy eval --protocol``, ``policy
compare``): the design, the held-out seeds, the pooled statistics, resumption and the CLI."""
from __future__ import annotations

import collections
import glob
import itertools
import json
import math
import os

import numpy as np
import pytest

from jaxflock.optimise import protocol as P

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _toml(path):
    import tomllib

    with open(path, "rb") as f:
        return tomllib.load(f)


def test_catalog_lists_the_protocols():
    from jaxflock import catalog

    assert catalog.PROTOCOL_NAMES == P.names()


def test_training_specs_share_no_flock_seed_with_any_protocol():
    """Every shipped training spec (policies/*/spec.toml and the recorded ones) draws its flocks
    from seeds no protocol uses, and the trainer refuses a spec that would."""
    used = {s for name in P.names() for s in P.seeds(P.get(name))}
    assert used and all(P.SEED_BASE <= s < P.SEED_BASE + P.SEED_SPAN for s in used)
    specs = glob.glob(os.path.join(ROOT, "policies", "*", "spec.toml")) + glob.glob(
        os.path.join(ROOT, "studies", "**", "*.toml"), recursive=True)
    checked = 0
    for f in specs:
        d = _toml(f)
        seeds = d.get("scenarios", {}).get("flock_seeds")
        if seeds is None:
            continue
        assert not set(map(int, seeds)) & used, f
        checked += 1
    assert checked >= 3
    from jaxflock.errors import ParameterError
    from jaxflock.optimise.train import check_spec

    bad = {"scenarios": {"flock_seeds": [100, P.SEED_BASE + 5]}}
    with pytest.raises(ParameterError, match="evaluation protocols"):
        check_spec(bad)


def test_full_protocol_has_every_combination_and_the_half_is_balanced():
    full = P.cells(P.get("heldout-v1"))
    assert len(full) == 3 * 3 * 2 * 2 * 2
    assert {c["generator"] for c in full} == {"hex", "sparse", "line"}
    assert {c["n"] for c in full} == {5, 16, 32}
    assert {c["obs_sigma"] for c in full} == {0.0, 0.5}
    assert {c["response"] for c in full} == {"paper", "escape+stress"}
    assert {c["R_min"] for c in full} == {5.0, 8.0}
    half = P.cells(P.get("heldout-v1-half"))
    assert len(half) == 36 and {c["cell"] for c in half} <= {c["cell"] for c in full}
    fs = ("generator", "n", "response", "R_min", "obs_sigma")
    for a, b in itertools.combinations(fs, 2):
        counts = collections.Counter((c[a], c[b]) for c in half)
        assert len(set(counts.values())) == 1, (a, b, counts)  # every pair equally often


def test_flocks_differ_in_seed_heading_offset_and_are_reproducible():
    pr = P.get("heldout-v1")
    rows = [r for c in P.cells(pr) for r in P.flock_rows(pr, c)]
    assert len({r["seed"] for r in rows}) == len(rows)
    headings = np.array([r["_heading_deg"] for r in rows])
    assert headings.min() < 30 and headings.max() > 330 and np.std(headings) > 80
    assert np.ptp([r["lateral_offset"] for r in rows]) > 25
    assert all(abs(np.hypot(*r["v_d"][:2]) - 1.0) < 1e-12 for r in rows)
    assert [P.flock_rows(pr, c) for c in P.cells(pr)[:5]] == \
        [P.flock_rows(pr, c) for c in P.cells(pr)[:5]]
    # a cell of the half protocol holds the same flocks as that cell of the full one
    c = P.cells(P.get("heldout-v1-half"))[3]
    assert P.flock_rows(P.get("heldout-v1-half"), c)[:2] == P.flock_rows(pr, c)[:2]


def test_iqm_is_scipy_trim_mean_and_the_profile_counts():
    from scipy import stats as st

    from jaxflock.stats import iqm, performance_profile

    rng = np.random.default_rng(3)
    for n in (1, 2, 3, 4, 7, 8, 13, 40):
        x = rng.normal(size=n)
        assert abs(float(iqm(x)) - st.trim_mean(x, 0.25)) < 1e-12
    x = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, np.inf])  # a quarter at the top: inf cut
    assert float(iqm(x)) == pytest.approx(4.5)
    np.testing.assert_array_equal(performance_profile([0.5, 0.8, 1.2, np.inf], [0.5, 1.0, 2.0]),
                                  [0.25, 0.5, 0.75])


def _rec(cell, ds, seeds=None):
    return dict(cell=cell, seeds=seeds or list(range(len(ds))), dpmin_per_flock_m=ds)


def test_pooled_ratio_pairs_flocks_and_ranks_failures():
    a = [_rec(0, [50.0, 60.0]), _rec(1, [math.inf, 100.0]), _rec(2, [math.inf, 10.0])]
    b = [_rec(0, [100.0, 100.0]), _rec(1, [200.0, math.inf]), _rec(2, [math.inf, 20.0])]
    r, strata = P._paired(a, b)
    # both failed: dropped; the policy failed: inf; the baseline failed: 0
    np.testing.assert_array_equal(r, [0.5, 0.6, math.inf, 0.0, 0.5])
    np.testing.assert_array_equal(strata, [0, 0, 1, 1, 2])
    s = P.summary_against(a, b, reps=200)
    assert s["flocks"] == 5 and s["policy_above_hi"] == 1 and s["baseline_above_hi"] == 1
    assert s["ratio_iqm"] == pytest.approx(np.mean([0.5, 0.5, 0.6]))
    assert math.isnan(s["ratio_geomean"])  # an infinite and a zero ratio: no geometric mean
    lo, hi = s["ratio_iqm_ci"]
    assert lo <= s["ratio_iqm"] <= hi


@pytest.fixture(scope="module")
def smoke(tmp_path_factory):
    out = tmp_path_factory.mktemp("protocol")
    res = P.compare(["hold"], P.get("smoke-v1"), ["mwaypoint"], out=out, progress=False)
    return out, res


def test_smoke_protocol_runs_and_resumes_from_its_records(smoke, monkeypatch):
    out, res = smoke
    assert res["policies"] == ["mwaypoint", "hold"] and len(res["table"]) == 4
    for r in res["table"]:
        assert all(d > 0 for d in r["dpmin_per_flock_m"])
        assert r["runs_at_1p1"] <= 1
    s = res["summary"]["hold"]["against"]["mwaypoint"]
    assert s["flocks"] >= 1 and s["ratio_iqm"] > 0
    files = sorted(glob.glob(str(out / "cells" / "*" / "*.json")))
    assert len(files) == 4
    import jaxflock.sweep.dpmin as dpmin

    def boom(*a, **k):
        raise AssertionError("a resumed protocol must not search again")

    monkeypatch.setattr(dpmin, "dpmin_search", boom)
    again = P.compare(["hold"], P.get("smoke-v1"), ["mwaypoint"], out=out, progress=False)
    assert again["table"] == res["table"]


def test_a_cells_numbers_do_not_depend_on_its_batch(smoke):
    """Cell 1 of the smoke protocol evaluated alone gives the numbers it got beside cell 0."""
    _, res = smoke
    pr = P.get("smoke-v1")
    pol = P.policy_record("mwaypoint")
    alone = P._run_group(pr, pol, [P.cells(pr)[1]], lanes=4)[0]
    both = [r for r in res["table"] if r["cell"] == 1 and r["policy"] == "mwaypoint"][0]
    assert alone["dpmin_per_flock_m"] == both["dpmin_per_flock_m"]
    assert alone["success_at_1p1"] == both["success_at_1p1"]


def test_cli_refuses_bad_protocol_input(tmp_path):
    from cli_helpers import refused

    refused(["policy", "compare", "mwaypoint", "--protocol", "heldout-v9"], "did you mean")
    f = tmp_path / "file"
    f.write_text("x")
    refused(["policy", "compare", "hold", "--protocol", "smoke-v1", "--out", f], "not a folder")
    busy = tmp_path / "busy"
    busy.mkdir()
    (busy / "mine.txt").write_text("keep")
    refused(["policy", "compare", "hold", "--protocol", "smoke-v1", "--out", busy],
            "something else")
    assert os.listdir(busy) == ["mine.txt"] and (busy / "mine.txt").read_text() == "keep"
    refused(["policy", "eval", "no/such/folder", "--protocol", "smoke-v1"], "no/such/folder")
    refused(["policy", "compare", "hold", "nosuchpolicy", "--protocol", "smoke-v1"],
            "nosuchpolicy")


def test_compare_lists_a_policy_named_two_ways_once(monkeypatch):
    """A folder given as a baseline and as a policy under two spellings is one entry."""
    calls = []

    def fake(value, pr, out=None, progress=True, lanes=4):
        calls.append(value)
        pol = P.policy_record(value)
        return [dict(cell=0, generator="hex", n=5, response="paper", R_min=5.0, obs_sigma=0.0,
                     policy=pol["label"], seeds=[1], dpmin_per_flock_m=[100.0],
                     dpmin_status=["ok"], dpmin_median_m=100.0, success_at_1p1=1,
                     runs_at_1p1=1, fragmented_at_1p1=0, fragmented_successes=0)]

    monkeypatch.setattr(P, "evaluate", fake)
    here = os.path.join(ROOT, "policies", "param-fig17")
    res = P.compare([here, os.path.join(ROOT, "policies", ".", "param-fig17")],
                    P.get("smoke-v1"), ["mwaypoint", here], progress=False)
    assert res["policies"] == ["mwaypoint", "param-fig17"] and len(calls) == 2
    assert res["baselines"] == ["mwaypoint", "param-fig17"]
