"""Kill a real ``jaxflock sweep`` with SIGKILL mid-run, resume it, compare with an uninterrupted
run: the same rows, none lost, none twice, every number equal."""
import json
import os
import signal
import subprocess
import sys
import time

import pandas as pd

SPEC = """
[sweep]
kind = "flock"
repeats = 10
buckets = [8]
chunk_size = 2
lanes = 2
[config]
t = 600.0
[base]
sigma_v = 0.2
[grid]
n = [5, 8]
k_a = [0.2, 0.4]
"""


def _cmd(spec, out):
    return [sys.executable, "-m", "jaxflock", "sweep", spec, "--out", out, "--json",
            "--no-progress"]


def _env():
    env = dict(os.environ)
    env["XLA_FLAGS"] = "--xla_force_host_platform_device_count=1"
    return env


def test_sigkill_mid_run_then_resume_equals_uninterrupted(tmp_path):
    spec = tmp_path / "kill.toml"
    spec.write_text(SPEC)
    full, killed = str(tmp_path / "full"), str(tmp_path / "killed")
    proc = subprocess.Popen(_cmd(str(spec), killed), stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, env=_env())
    parts = os.path.join(killed, "parts")
    deadline = time.monotonic() + 120
    n_parts = 0
    while time.monotonic() < deadline and proc.poll() is None:
        if os.path.isdir(parts):
            n_parts = len([f for f in os.listdir(parts) if f.startswith("part-")])
            if n_parts >= 3:
                break
        time.sleep(0.005)
    assert proc.poll() is None, "the sweep ended before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done = [f for f in os.listdir(parts) if f.startswith("part-")]
    assert 3 <= len(done) < 20, f"killed with {len(done)} of 20 parts"  # really mid-run
    # resume, and a clean uninterrupted run
    r1 = subprocess.run(_cmd(str(spec), killed), capture_output=True, text=True, env=_env(),
                        timeout=300)
    r2 = subprocess.run(_cmd(str(spec), full), capture_output=True, text=True, env=_env(),
                        timeout=300)
    assert r1.returncode == 0, r1.stderr
    assert r2.returncode == 0, r2.stderr
    a = pd.read_parquet(json.loads(r1.stdout)["results"])
    b = pd.read_parquet(json.loads(r2.stdout)["results"])
    assert len(a) == 40 and a["scenario_id"].is_unique
    assert sorted(a["scenario_id"]) == list(range(40))
    pd.testing.assert_frame_equal(a, b, check_exact=True)
    man = json.load(open(os.path.join(killed, "manifest.json")))
    assert man["runs"][-1]["resumed_with"] == 2 * len(done)  # it resumed, not restarted
    # --devices 2 in a process that was started with one host device: the command raises the
    # host device count before JAX starts its backend; the numbers do not change
    two = str(tmp_path / "two")
    r3 = subprocess.run(_cmd(str(spec), two) + ["--devices", "2", "--chunk-size", "4"],
                        capture_output=True, text=True, env=_env(), timeout=300)
    assert r3.returncode == 0, r3.stderr
    pd.testing.assert_frame_equal(pd.read_parquet(json.loads(r3.stdout)["results"]), b,
                                  check_exact=True)
    assert json.load(open(os.path.join(two, "manifest.json")))["runs"][-1]["device"].endswith("x2")
