"""What ``jaxflock report`` reads at run time ships with the package (``jaxflock/report/data``,
declared as package data in pyproject.toml): the recorded policy study, the recorded behaviour
runs, and the full report's sweep specs, which are copies of the repository's sweeps/ files."""
import os

from jaxflock.report.dpmin import _spec_data
from jaxflock.report.policies import BEHAVIOUR, RECORD, data_path

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_the_recorded_study_and_behaviour_runs_are_package_data():
    assert data_path(RECORD).is_file()
    runs = [d for d in data_path(BEHAVIOUR).iterdir() if d.is_dir()]
    assert runs
    for d in runs:
        assert d.joinpath("behaviour.json").is_file() and d.joinpath("behaviour.png").is_file()


def test_the_report_specs_equal_the_repositorys():
    for name in ("dpmin_quick.toml", "theorem2.toml"):
        with open(os.path.join(ROOT, "sweeps", name)) as f:
            assert _spec_data(name).read_text() == f.read(), (
                f"jaxflock/report/data/sweeps/{name} differs from sweeps/{name}: copy it over")


def test_pyproject_declares_the_package_data():
    """Every file under jaxflock/report/data/ matches a package-data glob (so a wheel has it)."""
    import tomllib
    from pathlib import PurePosixPath as P

    with open(os.path.join(ROOT, "pyproject.toml"), "rb") as f:
        globs = tomllib.load(f)["tool"]["setuptools"]["package-data"]["jaxflock.report"]
    base = os.path.join(ROOT, "jaxflock", "report")
    files = [os.path.relpath(os.path.join(d, n), base)
             for d, _, names in os.walk(os.path.join(base, "data")) for n in names
             if not n.endswith(".pyc")]
    assert len(files) > 5
    def covered(p, g):  # setuptools' globs: "*" never crosses a "/"
        return len(P(p).parts) == len(P(g).parts) and P(p).match(g)

    missing = [p for p in files if not any(covered(p, g) for g in globs)]
    assert not missing, missing


def test_made_by_lines_are_jaxflock_commands():
    """The report's "Made by" lines name commands a pip install has (``jaxflock analyse ...``),
    never the repository's study scripts."""
    import ast
    import pathlib

    pkg = pathlib.Path(__file__).parent.parent / "jaxflock" / "report"
    bad = []
    for f in sorted(pkg.glob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, ast.Constant) and isinstance(node.value, str) \
                    and "python analysis/" in node.value:
                bad.append(f"{f.name}: {node.value.strip()[:60]}")
    assert not bad, bad


def test_the_recorded_kg_study_separates_the_lag_from_the_pulse_term():
    """The report's k_g table (package data, the recorded float64 study): with the pulsed
    pursuer the lag model explains eq. (20) at every k_g; with the default FLY eq.20 / sim
    follows 1 + tau_f/tau_e while L falls with k_g."""
    from jaxflock.report.dpmin import _kg_rows

    header, rows = _kg_rows("unused")
    col = {h: i for i, h in enumerate(header)}
    by = {(r[col["FLY"]], float(r[col["k_g (1/s)"]])): r for r in rows}
    assert set(by) == {(f, k) for f in ("inside", "outside") for k in (0.2, 0.5, 1.0)}
    for k in (0.2, 0.5, 1.0):
        out = by[("outside", k)]
        assert 0.9 <= float(out[col["eq.20 / L / sim"]]) <= 1.0
        assert float(out[col["fly_push_fraction"]]) == 0.0
        ins = by[("inside", k)]
        ratio, one_plus = float(ins[col["eq.20 / sim"]]), float(ins[col["1 + τ_f/τ_e"]])
        assert abs(ratio / one_plus - 1) < 0.1
    assert float(by[("inside", 1.0)][col["eq.20 / L / sim"]]) > 1.3


def test_report_carries_the_recorded_protocol_comparison(tmp_path):
    """The report's policies section shows the held-out protocol's pooled ratios, the same
    numbers as the study's record (studies/evaluation/compare.json)."""
    import json as _json

    from jaxflock.report.page import Section
    from jaxflock.report.policies import _evaluation

    s = Section("policies", "x")
    res = _evaluation(s, str(tmp_path))
    rec = _json.load(open(os.path.join(ROOT, "studies", "evaluation", "compare.json")))
    for pol, sm in rec["summary"].items():
        for base, a in sm["against"].items():
            assert res["summary"][pol]["against"][base]["ratio_iqm"] == a["ratio_iqm"]
    assert "param-fig17 | mwaypoint | 0.782" in s.body[-1]
    assert "--protocol heldout-v1-half" in s.body[-2]


def test_report_carries_the_recorded_target_condition(tmp_path):
    """The report's policies section shows the study of the escape+stress and noise cells, the
    numbers of its record (studies/evaluation/target/target.json): param-fig17 loses there."""
    import json as _json

    from jaxflock.report.page import Section
    from jaxflock.report.policies import _evaluation_target

    s = Section("policies", "x")
    res = _evaluation_target(s, str(tmp_path))
    rec = _json.load(open(os.path.join(ROOT, "studies", "evaluation", "target", "target.json")))
    got = {r["policy"]: r for r in res["rows"]}
    for r in rec["rows"]:
        assert got[r["policy"]]["above_hi"] == r["totals"]["above_hi"]
        for base, a in r["vs"].items():
            assert got[r["policy"]]["vs"][base]["ratio_median"] == a["ratio_median"]
    assert got["param-fig17"]["vs"]["mwaypoint"]["ratio_median"] > 1.5
    assert "| param-fig17 | 2 | 19/36 | 1.68 |" in s.body[-1]
