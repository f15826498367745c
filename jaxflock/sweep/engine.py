"""The sweep's task scheduling: spec -> scenario table -> buckets -> tasks of fixed-size chunks
-> (``batch``: one compiled ``jit(vmap(kind.run))`` per bucket) -> per-scenario metrics -> parts
on disk, in this process (pipelined) or on Dask workers (``cluster``); resumable.

Invariances (tested): a scenario's numbers depend only on its own row and on its key
``fold_in(PRNGKey(spec.seed), scenario_id)``; not on the chunk size, its neighbours in the chunk,
the padding of the last chunk (by repeating its last row; padded results are dropped), the number
of local devices the chunk is sharded over, or whether it ran in a Dask worker.
"""
from __future__ import annotations

import collections
import contextlib
import dataclasses
import os
import sys
import time
from typing import Any, Callable, Iterable, Sequence

import jax
import pandas as pd

import jaxflock
from jaxflock.errors import ParameterError
from jaxflock.sweep import cluster
from jaxflock.sweep.batch import (TRACE_COUNT, compile_notes, compiled, dispatch, evaluate,
                                  gather, make_mesh, round_chunk)
from jaxflock.sweep.dpmin import dpmin_search
from jaxflock.sweep.registry import DEFAULT_KIND, KINDS
from jaxflock.sweep.spec import scenario_table
from jaxflock.sweep.store import ResultStore
from jaxflock.validate import check_out_dir

__all__ = ["KINDS", "DEFAULT_KIND", "evaluate", "run_sweep", "Task", "run_task", "TRACE_COUNT",
           "make_mesh", "compiled", "sweep_tasks", "round_chunk", "dispatch", "gather",
           "start_task", "scenario_table_for"]


@dataclasses.dataclass
class Task:
    """One unit of work (one part on disk): scenarios of one bucket. Picklable for Dask."""

    kind: str
    mode: str
    config: dict
    dpmin: Any  # DpminSettings
    bucket: int
    rows: list[dict]
    columns: list[str]  # input columns written to the results (scenario_id, seed, varied...)
    root_seed: int
    chunk_size: int
    devices: int = 1
    lanes: int = 4
    x64: bool | None = None


def start_task(task: Task) -> Callable[[], pd.DataFrame]:
    """Begin a task: in simulate mode build and dispatch its chunks (asynchronously) and return
    a function that fetches them into the result rows; a dpmin task runs its whole search here
    (its rounds depend on the previous rounds' results)."""
    if task.x64 is not None and bool(jax.config.read("jax_enable_x64")) != task.x64:
        jax.config.update("jax_enable_x64", task.x64)  # a worker matches its client
    kind = KINDS[task.kind]
    cfg = kind.make_config(task.config, task.bucket)
    mesh = make_mesh(task.devices) if task.devices > 1 else None
    chunk = round_chunk(task.chunk_size, task.lanes, task.devices)
    ids = [int(r["scenario_id"]) for r in task.rows]
    if task.mode == "dpmin":
        metrics = dpmin_search(kind, cfg, task.rows, ids, task.root_seed, task.dpmin, chunk, mesh,
                               task.lanes)
        fetch = lambda: metrics  # noqa: E731
    else:
        inputs = [kind.build(r, cfg) for r in task.rows]
        pending = dispatch(kind, cfg, inputs, ids, task.root_seed, chunk, mesh, task.lanes,
                           depth=2)
        fetch = lambda: gather(pending)  # noqa: E731

    def finish() -> pd.DataFrame:
        cols = {c: [r[c] for r in task.rows] for c in task.columns}
        cols.update(fetch())
        return pd.DataFrame(cols)

    return finish


def run_task(task: Task) -> pd.DataFrame:
    """Run one task (in this process or a Dask worker); returns its result rows."""
    return start_task(task)()


def _pipelined(tasks: Sequence[Task], depth: int = 3):
    """Yield (task, rows) in order, keeping up to ``depth`` tasks dispatched ahead, so that
    building the next chunks and writing the last part overlap the rollouts."""
    queue: collections.deque = collections.deque()
    for t in tasks:
        queue.append((t, start_task(t)))
        if len(queue) >= depth:
            t0, finish = queue.popleft()
            yield t0, finish()
    while queue:
        t0, finish = queue.popleft()
        yield t0, finish()


def result_columns(spec) -> list[str]:
    cols = ["scenario_id", "seed"]
    for c in ("n",) + tuple(spec.varied):
        if c not in cols:
            cols.append(c)
    return cols


def sweep_tasks(spec, table: pd.DataFrame, done: set[int], chunk_size: int, devices: int = 1,
                x64: bool | None = None) -> list[Task]:
    """Cut the not-yet-done scenarios into tasks of ``chunk_size`` scenarios, bucket by bucket."""
    todo = table[~table["scenario_id"].isin(done)] if done else table
    if (todo["bucket"] < 0).any():
        raise ParameterError("some n exceed the largest bucket")
    cols = result_columns(spec)
    tasks = []
    for bucket, grp in todo.groupby("bucket", sort=True):
        rows = grp.sort_values("scenario_id").to_dict("records")
        for start in range(0, len(rows), chunk_size):
            tasks.append(Task(kind=spec.kind, mode=spec.mode, config=dict(spec.config),
                              dpmin=spec.dpmin, bucket=int(bucket),
                              rows=rows[start:start + chunk_size], columns=cols,
                              root_seed=spec.seed, chunk_size=chunk_size, devices=devices,
                              lanes=spec.lanes, x64=x64))
    return tasks


def _device_desc(devices: int) -> str:
    d = jax.local_devices()[0]
    return f"{d.platform}:{getattr(d, 'device_kind', '?')} x{max(devices, 1)}"


def run_sweep(spec, out: str, chunk_size: int | None = None, devices: int = 1,
              scheduler: str | None = None, progress: bool = True,
              consolidate_every_s: float = 30.0) -> dict[str, Any]:
    """Run (or resume) a sweep into ``out``; returns {scenarios, completed, results}.

    Args:
      spec: a validated SweepSpec.
      out: output folder (manifest.json, parts/, results.parquet).
      chunk_size: scenarios per task/part (default: the spec's); each compiled call runs a
        multiple of ``lanes x devices`` rollouts (rounded up).
      devices: local JAX devices to shard each chunk over (a 1-D Mesh).
      scheduler: Dask address (``local:W`` or ``tcp://host:port``); None runs in-process.
      progress: a tqdm bar on stderr (scenarios done, scenarios/s, ETA).
    """
    chunk_size = int(chunk_size or spec.chunk_size)
    if chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {chunk_size}")
    if devices < 1:
        raise ParameterError(f"--devices must be >= 1, got {devices}")
    if scheduler is None:
        make_mesh(devices)  # fail early with one line if there are too few devices
    else:
        cluster.probe_scheduler(scheduler)  # before the manifest is touched
    check_out_dir(out)
    if os.path.exists(os.path.join(out, "policy.json")):
        raise ParameterError(f"--out {out} holds a trained policy (policy.json); use a new "
                             "--out folder")
    rounded = round_chunk(chunk_size, spec.lanes, devices if scheduler is None else 1)
    if rounded != chunk_size and progress:
        print(f"jaxflock sweep: chunk size {chunk_size} rounded up to {rounded} "
              f"(a multiple of lanes={spec.lanes} x devices)", file=sys.stderr)
    table = scenario_table_for(spec)
    manifest = dict(spec_hash=spec.hash(), spec_source=os.path.abspath(spec.source),
                    spec=spec.canonical(), scenarios=int(len(table)),
                    jaxflock_version=jaxflock.__version__, jax_version=jax.__version__,
                    x64=bool(jax.config.read("jax_enable_x64")))
    manifest.update(_policy_record(spec.source))
    with ResultStore(out, manifest) as store:
        return _run_in_store(store, spec, table, manifest, out, chunk_size, devices, scheduler,
                             progress, consolidate_every_s)


def _policy_record(source: str) -> dict[str, Any]:
    """The trained policy's folder and theta digest of a spec whose ``[config] policy`` is a
    folder (``herding.policies.store.describe``), else {}."""
    from jaxflock.herding.policies.store import describe

    try:
        import tomllib
    except ImportError:  # pragma: no cover - Python 3.10
        import tomli as tomllib
    try:
        with open(source, "rb") as fh:
            pol = tomllib.load(fh).get("config", {}).get("policy")
    except (OSError, ValueError, AttributeError):
        return {}
    return describe(pol) if isinstance(pol, str) else {}


def _run_in_store(store, spec, table, manifest, out, chunk_size, devices, scheduler, progress,
                  consolidate_every_s):
    from tqdm import tqdm

    if store.manifest.get("x64", manifest["x64"]) != manifest["x64"]:
        raise ParameterError(
            f"{out} was written in {_precision(store.manifest.get('x64'))}, this run is "
            f"{_precision(manifest['x64'])}; resume with the same precision (--precision "
            f"{_precision(store.manifest.get('x64'))}) or use a new --out folder")
    done = store.completed_ids() & set(table["scenario_id"].tolist())
    store.start_run(dict(device=_device_desc(devices), devices=devices, scheduler=scheduler,
                         chunk_size=chunk_size, resumed_with=len(done)))
    x64 = bool(jax.config.read("jax_enable_x64"))
    tasks = sweep_tasks(spec, table, done, chunk_size, devices if scheduler is None else 1, x64)
    bar = tqdm(total=len(table), initial=len(done), unit="scenario", file=sys.stderr,
               disable=not progress, smoothing=0.1, desc=spec.name, mininterval=1.0)
    completed = len(done)
    last = time.monotonic()
    try:
        results: Iterable[tuple[Task, pd.DataFrame]]
        if scheduler is None:
            results = _pipelined(tasks)
        else:
            results = cluster.run_tasks_dask(tasks, scheduler, run_task)
        # one line before each bucket's compile (in this process; Dask workers compile apart)
        notes = (compile_notes(len({t.bucket for t in tasks}), bar)
                 if progress and scheduler is None else contextlib.nullcontext())
        with notes:
            for task, df in results:
                store.write_part(df, task.bucket)
                completed += len(df)
                bar.update(len(df))
                if time.monotonic() - last > consolidate_every_s:
                    store.consolidate()
                    last = time.monotonic()
    finally:
        bar.close()
    df = store.consolidate()
    store.write_manifest(completed=int(len(df)))
    return dict(scenarios=int(len(table)), completed=int(len(df)),
                results=os.path.abspath(store.results_path))


def _precision(x64) -> str:
    return "float64" if x64 else "float32"


def scenario_table_for(spec) -> pd.DataFrame:
    """The spec's scenario table, each row resolved by its kind (``spec.scenario_table``)."""
    return scenario_table(spec, KINDS[spec.kind])
