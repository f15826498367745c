"""The herding world + policy interface (issue 12): m-waypoint moved behind the interface
reproduces the pre-interface rollout bit for bit (float64), the registry, hold/drive, k pursuers."""
import json

import jax
import pytest

import policy_fixture as fx


def _rows():
    return json.loads(fx.PATH.read_text())


def _check(i):
    row = _rows()[i]
    assert row["preset"] == fx.SCENARIOS[i][0] and row["overrides"] == fx.SCENARIOS[i][1]
    got = fx.run(i)
    want = row["summary"]
    assert set(want) <= set(got)
    diff = {k: (want[k], got[k]) for k in want if want[k] != got[k]}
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
