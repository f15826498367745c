"""Scale-out: local JAX devices (see ``batch.make_mesh``, ``ensure_cpu_devices``) and Dask.

``--scheduler local:W`` starts a ``dask.distributed.LocalCluster`` of W single-threaded worker
processes; ``--scheduler slurm:JOBS[,key=value...]`` submits JOBS Slurm jobs of one worker each
(dask-jobqueue, ``jaxflock/sweep/slurm.py``, docs/cluster.md); ``--scheduler tcp://host:port``
joins a running scheduler (e.g. one started by dask-jobqueue by hand, docs/sweeps.md). Each task
is one chunk of one bucket (``engine.Task``, plain data); a worker compiles the bucket's program
once and keeps it for later tasks. The client writes each returned chunk as one part, so a
cluster run is as resumable as a local one.
Dask is an optional extra (``pip install jaxflock[cluster]``); it is imported only here.
"""
from __future__ import annotations

import os
import re
import sys
from typing import Callable, Iterator

import jax

from jaxflock.errors import ParameterError
from jaxflock.sweep.slurm import parse_slurm, slurm_cluster

__all__ = ["ensure_cpu_devices", "make_client", "run_tasks_dask"]


def ensure_cpu_devices(count: int) -> None:
    """Make ``count`` host (CPU) devices available, if the JAX backend is not started yet.

    Sets ``--xla_force_host_platform_device_count`` in XLA_FLAGS (and ``jax_num_cpu_devices``),
    which only act before the first computation; afterwards this is a no-op and
    ``batch.make_mesh`` reports too few devices in one line.
    """
    if count <= 1:
        return
    flags = os.environ.get("XLA_FLAGS", "")
    m = re.search(r"--xla_force_host_platform_device_count=(\d+)", flags)
    if m and int(m.group(1)) >= count:
        return
    try:
        from jax._src import xla_bridge

        if xla_bridge.backends_are_initialized():
            return
    except ImportError:  # pragma: no cover
        pass
    flags = re.sub(r"--xla_force_host_platform_device_count=\d+", "", flags).strip()
    os.environ["XLA_FLAGS"] = f"{flags} --xla_force_host_platform_device_count={count}".strip()
    if "jax" in sys.modules:
        try:
            jax.config.update("jax_num_cpu_devices", int(count))
        except (AttributeError, RuntimeError, ValueError):  # pragma: no cover
            pass


def check_scheduler(address: str) -> int | None:
    """Check a ``--scheduler`` address without connecting: ``local:W`` (returns W),
    ``slurm:JOBS[,key=value...]`` (returns JOBS) or ``tcp://host:port`` (returns None);
    ParameterError otherwise."""
    if not isinstance(address, str):
        raise ParameterError(f"--scheduler must be local:W, slurm:JOBS[,key=value...] or "
                             f"tcp://host:port, got {address!r}")
    if address.startswith("slurm:"):
        return parse_slurm(address)[0]
    if address.startswith("local:"):
        try:
            workers = int(address[len("local:"):])
        except ValueError:
            workers = 0
        if workers < 1:
            raise ParameterError(f"--scheduler local:W needs W >= 1 workers, got {address!r}")
        from jaxflock import validate

        cap = workers_cap()
        if validate.LIMITS.enforce and workers > cap:
            raise ParameterError(
                f"--scheduler {address}: {workers} worker processes exceed the cap {cap} "
                f"(4 per core, {os.cpu_count() or 1} cores here); each worker compiles and "
                "holds its own programs (jaxflock --no-limits lifts the cap)")
        return workers
    if re.match(r"^(tcp|tls|ucx|inproc)://", address):
        return None
    raise ParameterError(f"--scheduler must be local:W, slurm:JOBS[,key=value...] or "
                         f"tcp://host:port, got {address!r}")


def workers_cap() -> int:
    """The most ``local:W`` workers accepted while limits are enforced: 4 per core."""
    return 4 * (os.cpu_count() or 1)


def probe_scheduler(address: str, timeout_s: float = 5.0) -> None:
    """What can be checked of a scheduler before a sweep touches its folder: the syntax
    (``check_scheduler``), Slurm's ``sbatch`` on PATH, a ``tcp://host:port`` that accepts a
    connection. ParameterError (one line) otherwise."""
    import shutil
    import socket

    check_scheduler(address)
    if address.startswith("slurm:") and shutil.which("sbatch") is None:
        raise ParameterError("--scheduler slurm: needs Slurm's sbatch on PATH (none found)")
    m = re.match(r"^tcp://\[?([^\]]+?)\]?:(\d+)/?$", address)
    if address.startswith("tcp://"):
        if not m:
            raise ParameterError(f"--scheduler {address}: expected tcp://host:port")
        try:
            with socket.create_connection((m.group(1), int(m.group(2))), timeout=timeout_s):
                pass
        except (OSError, ValueError, OverflowError) as exc:
            raise ParameterError(f"--scheduler {address}: no scheduler answers there "
                                 f"({getattr(exc, 'strerror', None) or exc})") from None


def make_client(address: str):
    """A ``(client, cluster_or_None)`` for ``local:W`` or ``tcp://host:port``."""
    workers = check_scheduler(address)
    try:
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ParameterError("--scheduler needs Dask: pip install 'jaxflock[cluster]'") from None
    if address.startswith("local:"):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               dashboard_address=None, silence_logs=40)
        return Client(cluster), cluster
    if re.match(r"^(tcp|tls|ucx|inproc)://", address):
        try:
            return Client(address, timeout="30s"), None
        except OSError as exc:
            raise ParameterError(f"cannot reach the Dask scheduler at {address}: {exc}") from None
    if address.startswith("slurm:"):  # worker jobs on Slurm (jaxflock/sweep/slurm.py)
        cluster = slurm_cluster(address)
        return Client(cluster), cluster
    raise ParameterError(f"--scheduler must be local:W, slurm:JOBS[,key=value...] or "
                         f"tcp://host:port, got {address!r}")


def run_tasks_dask(tasks, address: str, run_task: Callable) -> Iterator:
    """Submit ``run_task(task)`` for every task (``engine.run_task``: plain data in, a result
    DataFrame out); yield ``(task, result DataFrame)`` as each finishes."""
    from dask.distributed import as_completed

    client, cluster = make_client(address)
    try:
        futures = {}
        for t in tasks:
            futures[client.submit(run_task, t, pure=False)] = t
        for fut in as_completed(list(futures)):
            yield futures[fut], fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
