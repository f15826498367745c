"""The command line answers ``--help``, ``--version`` and bad arguments without importing JAX
(or pandas): a help page in a fraction of a second, not after seconds of imports."""
import os
import subprocess
import sys

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

#: modules whose import costs seconds (JAX) or a large fraction of one (pandas, matplotlib)
HEAVY = ("jax", "jaxlib", "pandas", "matplotlib", "optax", "scipy")

# Runs jaxflock.cli.main on argv in a fresh interpreter and prints the heavy modules it loaded
# (as the last line of stderr), whatever main returned.
_PROBE = """
import sys
from jaxflock.cli import main
rc = main(sys.argv[1:])
sys.stdout.flush()
heavy = sorted(m for m in {heavy!r} if m in sys.modules)
sys.stderr.write("\\nLOADED " + ",".join(heavy) + "\\n")
sys.exit(rc)
"""


def _probe(*argv):
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", _PROBE.format(heavy=HEAVY), *argv],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=120)
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("LOADED"), proc.stderr
    loaded = [m for m in last[len("LOADED"):].strip().split(",") if m]
    return proc, loaded


def _commands():
    from jaxflock.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return sorted(sub.choices)


def test_help_and_version_import_no_jax():
    proc, loaded = _probe("--help")
    assert proc.returncode == 0 and "simulate" in proc.stdout
    assert loaded == []
    proc, loaded = _probe("--version")
    assert proc.returncode == 0 and loaded == []


@pytest.mark.parametrize("command", _commands())
def test_command_help_imports_no_jax(command):
    proc, loaded = _probe(command, "--help")
    assert proc.returncode == 0 and f"jaxflock {command}" in proc.stdout
    assert loaded == [], f"jaxflock {command} --help imported {loaded}"


def test_argument_errors_are_fast_and_one_line():
    for argv in (("simulate", "--no-such-option"), ("no-such-command",), ("dpmin", "--lanes")):
        proc, loaded = _probe(*argv)
        assert proc.returncode == 2
        lines = [ln for ln in proc.stderr.strip().splitlines() if ln and not ln.startswith("LOADED")]
        assert len(lines) == 1 and "error" in lines[0], proc.stderr
        assert loaded == [], f"jaxflock {' '.join(argv)} imported {loaded}"


def test_import_jaxflock_is_lazy_and_complete():
    code = ("import sys, jaxflock; assert 'jax' not in sys.modules, 'import jaxflock loaded jax'; "
            "[getattr(jaxflock, n) for n in jaxflock.__all__]; "
            "from jaxflock import FlockParams, herd_batch, ParameterError; "
            "from jaxflock.params import ParameterError as P; assert P is ParameterError; "
            "print(FlockParams.paper().k_p)")
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert float(proc.stdout) == 10.0  # Table I's k_p


def test_catalog_agrees_with_the_modules_that_define_the_names():
    from jaxflock import catalog, presets, stability

    assert catalog.PRESET_NAMES == presets.names()
    assert catalog.STABILITY_SHAPES == tuple(stability.SHAPES)
