"""The sweep on a real Slurm cluster: a single-node one started here (tests/slurm_cluster.py).

``make test-cluster`` (marker ``cluster``, kept out of ``make test``): installs slurm-wlm and munge
with apt-get when missing (skipped, with the reason on one line, where that is impossible),
starts munged/slurmctld/slurmd on this host, and checks that

1. ``jaxflock sweep sweeps/smoke.toml --scheduler slurm:2`` writes the same results.parquet as an
   in-process run, row for row and bit for bit;
2. the GPU-partition recipe of docs/cluster.md (``slurm:2,partition=gpu,gpus=1``: one GPU per
   worker job) is scheduled as asked, on a node whose two GPUs are stand-ins (Slurm counts them;
   the workers compute on the CPU), and gives the same rows;
3. cancelling one of the two worker jobs (``scancel``) while the sweep runs loses no row and
   duplicates none: the killed worker's task runs again on the other one, the command exits 0
   and its results equal the in-process run's.

Every daemon is stopped by its pid and the cluster's folder removed afterwards.
"""
import glob
import os
import subprocess
import sys
import time

import pandas as pd
import pytest

pytest.importorskip("dask_jobqueue")

sys.path.insert(0, os.path.dirname(__file__))
import slurm_cluster  # noqa: E402

pytestmark = pytest.mark.cluster
ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SMOKE = os.path.join(ROOT, "sweeps", "smoke.toml")
WORKER = "jaxflock-worker"  # the job name of jaxflock/sweep/slurm.py


@pytest.fixture(scope="module")
def cluster():
    reason = slurm_cluster.ensure_slurm()
    if reason:
        pytest.skip(f"Slurm cluster test skipped: {reason}")
    with slurm_cluster.SingleNodeSlurm(gpus=2) as c:
        assert c.node_idle()
        yield c
    assert not os.path.exists(c.dir)
    for p in c.procs.values():  # every daemon stopped
        assert p.poll() is not None


def sweep_cmd(out, *extra):
    return [sys.executable, "-m", "jaxflock", "sweep", SMOKE, "--out", str(out), "--json",
            "--no-progress", *extra]


def run_local(out, *extra):
    r = subprocess.run(sweep_cmd(out, *extra), capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-2000:]
    return pd.read_parquet(os.path.join(out, "results.parquet"))


@pytest.fixture(scope="module")
def local_results(tmp_path_factory):
    return run_local(tmp_path_factory.mktemp("local") / "out")


def wait_no_jobs(cluster, timeout: float = 30.0) -> bool:
    """True once squeue lists no worker job (a cancelled job shows as COMPLETING briefly)."""
    end = time.monotonic() + timeout
    while cluster.jobs(name=WORKER):
        if time.monotonic() > end:
            return False
        time.sleep(0.5)
    return True


def assert_same_rows(local: pd.DataFrame, out) -> pd.DataFrame:
    """results.parquet of ``out`` equals ``local`` row for row; the parts hold each id once."""
    got = pd.read_parquet(os.path.join(out, "results.parquet"))
    pd.testing.assert_frame_equal(local, got, check_exact=True)
    ids = pd.concat([pd.read_parquet(p, columns=["scenario_id"])
                     for p in glob.glob(os.path.join(out, "parts", "part-*.parquet"))])
    assert sorted(ids["scenario_id"].tolist()) == local["scenario_id"].tolist()  # no dup, no loss
    return got


@pytest.mark.timeout(480)
def test_slurm_sweep_equals_in_process(cluster, local_results, tmp_path):
    out = tmp_path / "slurm"
    r = subprocess.run(sweep_cmd(out, "--scheduler", f"slurm:2,logs={tmp_path / 'logs'}"),
                       env=cluster.env(), capture_output=True, text=True, timeout=420,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "Slurm worker job(s) submitted" in r.stderr
    got = assert_same_rows(local_results, out)
    # 8 distinct scenarios (since issue 10's printed readings some smoke rows fail: NaN distance)
    hd = got["herding_distance_m"].dropna()
    assert len(got) == 8 and len(hd) >= 4 and hd.nunique() == len(hd)
    # the tasks ran in Slurm jobs: their worker logs exist; the jobs are gone afterwards
    assert len(glob.glob(str(tmp_path / "logs" / f"{WORKER}-*.err"))) == 2
    assert wait_no_jobs(cluster)  # the client cancelled its worker jobs
    assert not glob.glob(os.path.join(ROOT, "slurm-*.out"))  # logs= went where it was told


@pytest.mark.timeout(480)
def test_scancel_a_worker_mid_sweep_loses_and_duplicates_nothing(cluster, local_results,
                                                                   tmp_path):
    """One scenario per task (8 tasks); one of the two worker jobs is cancelled as soon as the
    first part is on disk, i.e. with tasks still queued and running."""
    out = tmp_path / "slurm"
    proc = subprocess.Popen(sweep_cmd(out, "--chunk-size", "1", "--scheduler",
                                      f"slurm:2,logs={tmp_path / 'logs'}"),
                            env=cluster.env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    try:
        parts = os.path.join(out, "parts", "part-*.parquet")
        end = time.monotonic() + 360
        while time.monotonic() < end and proc.poll() is None and not glob.glob(parts):
            time.sleep(0.1)
        running = cluster.jobs(name=WORKER, state="RUNNING")
        done_at_cancel = len(glob.glob(parts))
        assert proc.poll() is None, "the sweep ended before a worker could be cancelled"
        assert len(running) == 2 and 1 <= done_at_cancel < 8, (running, done_at_cancel)
        cluster.cmd("scancel", running[0])
        print(f"cancelled job {running[0]} with {done_at_cancel} of 8 parts written")
        stdout, stderr = proc.communicate(timeout=360)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-2000:]
    assert wait_no_jobs(cluster)
    assert_same_rows(local_results, out)
    # the surviving worker wrote the rest: 8 one-scenario parts in all
    assert len(glob.glob(parts)) == 8 > done_at_cancel


@pytest.mark.timeout(480)
def test_gpu_partition_one_gpu_per_worker_job(cluster, local_results, tmp_path):
    out = tmp_path / "slurm"
    proc = subprocess.Popen(sweep_cmd(out, "--scheduler",
                                      f"slurm:2,partition=gpu,gpus=1,logs={tmp_path / 'logs'}"),
                            env=cluster.env(), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, cwd=tmp_path)
    seen = set()
    try:
        end = time.monotonic() + 360
        while time.monotonic() < end and proc.poll() is None:
            for line in cluster.cmd("squeue", "-h", "-n", WORKER, "-t", "RUNNING",
                                    "-o", "%i %P %b").splitlines():
                seen.add(tuple(line.split()))
            time.sleep(0.3)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, stderr[-2000:]
    assert len({job for job, _, _ in seen}) == 2, seen  # both worker jobs ran at once...
    assert {(p, g) for _, p, g in seen} == {("gpu", "gres:gpu:1")}, seen  # ...1 GPU each
    assert_same_rows(local_results, out)
