"""``--scheduler slurm:JOBS[,key=value...]``: Dask workers as Slurm jobs (dask-jobqueue).

The sweep's client starts a Dask scheduler in its own process, submits JOBS batch jobs with
``sbatch`` (one single-threaded worker process each, the python running the client), sends its
tasks (``engine.Task``: one chunk of one bucket) to whichever worker is free, writes each
returned chunk as one part, and cancels the jobs when it ends. Why dask-jobqueue rather than
submitit job arrays (docs/cluster.md): a worker is a long-lived process that compiles a bucket's
program once and reuses it for every later chunk of that bucket (15-20 s of compilation per
bucket on a CPU, per array element with submitit), tasks go to idle workers as they finish (no
static split of chunks over array elements), results come back over the network to the one
process that writes parts (no shared result folder needed), and a task whose worker dies
(``scancel``, preemption, node failure) is run again on another worker (tested in
tests/test_cluster_slurm.py); a sweep killed outright resumes from its parts like a local one.

Keys (all optional; sbatch's defaults otherwise):

=============  =====================================================================
partition      ``-p``: the partition (queue) of the worker jobs
account        ``-A``
walltime       ``-t`` (default 01:00:00): a worker lives this long at most
memory         per job (default 4GB): ``--mem`` and the worker's memory limit
cores          CPUs per job (default 1); the worker stays one process, one thread
gpus           GPUs per job (``--gres=gpu:G``; one worker per GPU: use 1)
logs           folder for the jobs' stdout/stderr (default: sbatch's, the submit folder)
=============  =====================================================================

Example: ``--scheduler slurm:8,partition=gpu,gpus=1,walltime=02:00:00``.
"""
from __future__ import annotations

import os
import re
import shutil
import sys

from jaxflock.errors import ParameterError

__all__ = ["parse_slurm", "cluster_kwargs", "slurm_cluster"]

_KEYS = ("partition", "account", "walltime", "memory", "cores", "gpus", "logs")


def parse_slurm(address: str) -> tuple[int, dict[str, str]]:
    """``slurm:JOBS[,key=value...]`` -> (JOBS, {key: value}); ParameterError on bad input."""
    body = address[len("slurm:"):]
    head, *rest = body.split(",") if body else [""]
    try:
        jobs = int(head)
    except ValueError:
        jobs = 0
    if jobs < 1:
        raise ParameterError(f"--scheduler slurm:JOBS needs JOBS >= 1 worker jobs, got {address!r}")
    opts: dict[str, str] = {}
    for item in rest:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not value.strip():
            raise ParameterError(f"--scheduler {address!r}: {item!r} is not key=value")
        if key not in _KEYS:
            raise ParameterError(f"--scheduler {address!r}: unknown key {key!r} "
                                 f"(one of {', '.join(_KEYS)})")
        opts[key] = value.strip()
    for key in ("cores", "gpus"):
        if key in opts and not re.fullmatch(r"[1-9][0-9]*", opts[key]):
            raise ParameterError(f"--scheduler {address!r}: {key} must be a positive integer")
    return jobs, opts


def cluster_kwargs(opts: dict[str, str]) -> dict:
    """dask-jobqueue ``SLURMCluster`` arguments for the parsed keys of a slurm: address."""
    directives = []
    if "gpus" in opts:
        directives.append(f"--gres=gpu:{opts['gpus']}")
    # one Dask thread: a JAX worker runs one task at a time (XLA uses the job's CPUs itself)
    kw = dict(cores=1, job_cpu=int(opts.get("cores", 1)), processes=1,
              memory=opts.get("memory", "4GB"), walltime=opts.get("walltime", "01:00:00"),
              python=sys.executable, job_name="jaxflock-worker",
              job_extra_directives=directives, scheduler_options={"dashboard_address": None})
    if "partition" in opts:
        kw["queue"] = opts["partition"]
    if "account" in opts:
        kw["account"] = opts["account"]
    if "logs" in opts:
        kw["log_directory"] = opts["logs"]
    return kw


def slurm_cluster(address: str):
    """A started dask-jobqueue ``SLURMCluster`` with JOBS worker jobs submitted."""
    jobs, opts = parse_slurm(address)
    if shutil.which("sbatch") is None:
        raise ParameterError("--scheduler slurm: needs Slurm's sbatch on PATH (none found)")
    try:
        from dask_jobqueue import SLURMCluster
    except ImportError:
        raise ParameterError("--scheduler slurm: needs dask-jobqueue: "
                             "pip install 'jaxflock[cluster]'") from None
    if "logs" in opts:
        os.makedirs(opts["logs"], exist_ok=True)
    cluster = SLURMCluster(**cluster_kwargs(opts))
    cluster.scale(jobs=jobs)
    print(f"jaxflock sweep: {jobs} Slurm worker job(s) submitted (dask-jobqueue, scheduler "
          f"{cluster.scheduler_address}); tasks start when they run", file=sys.stderr)
    return cluster
