"""The command line: entry points, JSON output, exit 2 with one line on bad input."""
import json
import subprocess
import sys
import os

import pytest

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
JAXFLOCK = os.path.join(os.path.dirname(sys.executable), "jaxflock")


def run(*args, module=False):
    cmd = [sys.executable, "-m", "jaxflock", *args] if module else [JAXFLOCK, *args]
    return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, timeout=300)


@pytest.mark.parametrize("module", [False, True])
def test_help(module):
    r = run("--help", module=module)
    assert r.returncode == 0
    assert "flock" in r.stdout


def test_flock_json_and_figure(tmp_path):
    r = run("flock", "--preset", "dense5", "--t", "60", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)  # exactly one JSON object on stdout
    assert out["fragmented"] is False
    assert abs(out["final_v_cg"][0] - 1.0) < 1e-3  # the flock flies at v_d
    assert (tmp_path / "flock.png").stat().st_size > 1000


@pytest.mark.parametrize("args,needle", [
    (["flock", "--preset", "nope"], "unknown preset"),
    (["flock", "--set", "k_q=2"], "unknown"),
    (["flock", "--set", "k_g=-1"], "k_g"),
    (["flock", "--set", "k_g"], "KEY=VALUE"),
    (["flock", "--t", "-3"], "--t"),
])
def test_bad_input_exit_2_one_line(args, needle):
    r = run(*args)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.strip().splitlines() if ln.strip()]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr
