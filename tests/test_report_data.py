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
    with open(os.path.join(ROOT, "pyproject.toml")) as f:
        text = f.read()
    assert '"jaxflock.report" = ["data/*.csv", "data/sweeps/*.toml", "data/behaviour/*/*"]' in text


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
