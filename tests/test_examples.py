"""The quick start runs: the README's Python blocks and every ``examples/*.py`` script execute
(in a subprocess, as a user would run them) and each example writes its figure; the notebook is
paired with its script (same cells) and runs under nbmake (slow suite).

The examples run with ``JAXFLOCK_EXAMPLES_QUICK=1`` (fewer seeds, generations and scenarios):
together about 2 minutes of CPU time (most of it compilation), 6-7 minutes of wall time on
2 cores shared with other jobs (load 11-13)."""
import json
import os
import re
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXAMPLES = os.path.join(ROOT, "examples")
sys.path.insert(0, EXAMPLES)
import _pair  # noqa: E402

#: each example script and the figure it writes into its --out folder
FIGURES = {"herd_preset.py": "herd_preset.png", "vmap_seeds.py": "vmap_seeds.png",
           "sweep_summary.py": "sweep_summary.png", "fit_gains.py": "fit_gains.png",
           "tiny_policy.py": "tiny_policy.png", "quickstart.py": "quickstart.png"}


def _env(out):
    env = dict(os.environ, JAXFLOCK_EXAMPLES_QUICK="1", JAXFLOCK_EXAMPLES_OUT=str(out),
               JAX_PLATFORMS="cpu", MPLBACKEND="Agg")
    env["PYTHONPATH"] = os.pathsep.join([ROOT] + [p for p in [env.get("PYTHONPATH")] if p])
    env.pop("JAX_ENABLE_X64", None)
    return env


def readme_python_blocks() -> list[str]:
    with open(os.path.join(ROOT, "README.md")) as f:
        text = f.read()
    return re.findall(r"^```python\n(.*?)^```", text, flags=re.M | re.S)


def test_every_example_script_is_listed():
    scripts = {f for f in os.listdir(EXAMPLES) if f.endswith(".py") and not f.startswith("_")}
    assert scripts == set(FIGURES)


def test_readme_python_blocks_run(tmp_path):
    blocks = readme_python_blocks()
    assert blocks, "README.md has no ```python block"
    for i, code in enumerate(blocks):
        r = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(tmp_path),
                           capture_output=True, text=True, timeout=600)
        assert r.returncode == 0, f"README python block {i + 1} failed:\n{r.stderr[-3000:]}"


@pytest.mark.parametrize("script", sorted(FIGURES))
def test_example_runs_and_writes_its_figure(script, tmp_path):
    out = tmp_path / "out"
    args = [sys.executable, os.path.join(EXAMPLES, script)]
    if script != "quickstart.py":  # the notebook's script reads the folder from the env only
        args += ["--out", str(out)]
    r = subprocess.run(args, cwd=tmp_path, env=_env(out), capture_output=True, text=True,
                       timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    fig = out / FIGURES[script]
    assert fig.is_file() and fig.stat().st_size > 10_000, (fig, r.stdout[-2000:])


def test_notebook_holds_the_scripts_cells():
    with open(os.path.join(EXAMPLES, "quickstart.py")) as f:
        want = _pair.notebook(f.read())
    with open(os.path.join(EXAMPLES, "quickstart.ipynb")) as f:
        have = json.load(f)
    got = [(c["cell_type"], "".join(c["source"])) for c in have["cells"]]
    assert got == [(c["cell_type"], "".join(c["source"])) for c in want["cells"]], (
        "examples/quickstart.ipynb is out of date: run python examples/_pair.py")


@pytest.mark.slow
def test_quickstart_notebook_runs_under_nbmake(tmp_path):
    pytest.importorskip("nbmake")
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider",
                        "-p", "no:xdist", "--nbmake", "--nbmake-timeout=600", "-o", "addopts=",
                        os.path.join(EXAMPLES, "quickstart.ipynb")],
                       cwd=tmp_path, env=_env(out), capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert (out / "quickstart.png").is_file()
