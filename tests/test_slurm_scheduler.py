"""``--scheduler slurm:...`` parsing and the cluster test's skip path (no Slurm needed here;
the real cluster runs in tests/test_cluster_slurm.py, ``make test-cluster``)."""
import os
import subprocess
import sys

import pytest

from jaxflock.params import ParameterError
from jaxflock.sweep.slurm import parse_slurm

sys.path.insert(0, os.path.dirname(__file__))
import slurm_cluster  # noqa: E402


def test_parse_slurm_address():
    assert parse_slurm("slurm:3") == (3, {})
    jobs, opts = parse_slurm("slurm:8,partition=gpu,gpus=1,walltime=02:00:00,memory=16GB")
    assert jobs == 8
    assert opts == {"partition": "gpu", "gpus": "1", "walltime": "02:00:00", "memory": "16GB"}


@pytest.mark.parametrize("bad", ["slurm:", "slurm:0", "slurm:x", "slurm:2,foo=1",
                                 "slurm:2,gpus=0", "slurm:2,cores=two", "slurm:2,partition"])
def test_bad_slurm_address_is_one_clear_error(bad):
    with pytest.raises(ParameterError, match="--scheduler"):
        parse_slurm(bad)


def test_cli_rejects_a_bad_slurm_address_before_writing(tmp_path):
    out = tmp_path / "o"
    r = subprocess.run([sys.executable, "-m", "jaxflock", "sweep", "sweeps/smoke.toml", "--out",
                        str(out), "--scheduler", "slurm:2,queue=x"], capture_output=True,
                       text=True, timeout=120,
                       cwd=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "unknown key 'queue'" in r.stderr
    assert not out.exists()


def test_cluster_test_skips_with_one_line_without_apt(monkeypatch):
    monkeypatch.setattr(slurm_cluster, "missing", lambda: ["slurmctld"])
    monkeypatch.setattr(slurm_cluster.shutil, "which", lambda name: None)
    reason = slurm_cluster.ensure_slurm()
    assert reason == "Slurm not installed (slurmctld missing) and apt-get unavailable"


def test_worker_job_script_asks_for_what_the_address_says():
    """The sbatch script dask-jobqueue writes: partition, one GPU, CPUs, memory, one thread."""
    pytest.importorskip("dask_jobqueue")
    from dask_jobqueue.slurm import SLURMJob

    from jaxflock.sweep.slurm import cluster_kwargs

    _, opts = parse_slurm("slurm:4,partition=gpu,gpus=1,cores=8,memory=32GB,walltime=02:00:00")
    kw = cluster_kwargs(opts)
    kw.pop("scheduler_options")
    script = SLURMJob(scheduler="tcp://127.0.0.1:1", **kw).job_script()
    for line in ("#SBATCH -p gpu", "#SBATCH --gres=gpu:1", "#SBATCH --cpus-per-task=8",
                 "#SBATCH -t 02:00:00", "#SBATCH -J jaxflock-worker", "#SBATCH -n 1",
                 "--nthreads 1", "--memory-limit 29.80GiB", sys.executable):
        assert line in script, (line, script)
    assert "--nworkers" not in script  # one worker process per job
