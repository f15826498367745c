"""The batched scenario engine: spec -> scenario table -> buckets -> fixed-size chunks -> one
compiled ``jit(vmap(kind.run))`` per bucket -> per-scenario metrics -> parts on disk.

Invariances (tested): a scenario's numbers depend only on its own row and on its key
``fold_in(PRNGKey(spec.seed), scenario_id)``; not on the chunk size, its neighbours in the chunk,
the padding of the last chunk (by repeating its last row; padded results are dropped), the number
of local devices the chunk is sharded over, or whether it ran in a Dask worker.
"""
from __future__ import annotations

import collections
import dataclasses
import math
import os
import sys
import time
from typing import Any, Callable, Iterable, Sequence

import numpy as np
import pandas as pd

from jaxflock.params import ParameterError
from jaxflock.sweep.kinds import FlockKind
from jaxflock.sweep.herding_kind import HerdingKind

__all__ = ["KINDS", "DEFAULT_KIND", "evaluate", "run_sweep", "Task", "run_task", "TRACE_COUNT",
           "make_mesh", "compiled", "sweep_tasks", "round_chunk", "dispatch", "gather",
           "start_task"]

#: Scenario kinds by name (spec ``[sweep] kind``).
KINDS: dict[str, Any] = {"herding": HerdingKind(), "flock": FlockKind()}
DEFAULT_KIND = "herding"

#: Traces of each compiled batch function, keyed by (kind, cfg): the retrace guard reads it.
TRACE_COUNT: collections.Counter = collections.Counter()
_COMPILED: dict = {}


def compiled(kind, cfg, lanes: int) -> Callable:
    """The one compiled batch program of a (kind, bucket config, lanes).

    Signature ``f(root_key, ids, inputs) -> {metric: (B,)}`` with B a multiple of ``lanes``:
    ``lax.map`` over groups of ``lanes`` scenarios, each group one ``vmap(kind.run)``; keys are
    derived inside, ``fold_in(root_key, id)`` per scenario. Every scenario is thus computed by
    the same vmap of the same width whatever B (the chunk size), its neighbours or the device:
    results are bit-identical across chunk sizes and device counts (tested). A plain vmap over
    B would let XLA pick a different program (and last-ulp roundings) for each B.
    """
    import jax

    key = (kind.name, cfg, int(lanes))
    fn = _COMPILED.get(key)
    if fn is None:
        W = int(lanes)

        def group(root, ids, inputs):
            keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(ids)
            return jax.vmap(lambda k, x: kind.run(k, x, cfg))(keys, inputs)

        def batched(root, ids, inputs):
            TRACE_COUNT[key] += 1
            g = ids.shape[0] // W
            split = lambda a: a.reshape((g, W) + a.shape[1:])  # noqa: E731
            out = jax.lax.map(lambda a: group(root, *a),
                              (split(ids), jax.tree_util.tree_map(split, inputs)))
            return jax.tree_util.tree_map(lambda a: a.reshape((g * W,) + a.shape[2:]), out)

        fn = _COMPILED[key] = jax.jit(batched)
    return fn


def make_mesh(devices: int):
    """A 1-D ``jax.sharding.Mesh`` (axis ``scenarios``) over the first ``devices`` local devices."""
    import jax

    avail = jax.local_devices()
    if devices > len(avail):
        raise ParameterError(f"--devices {devices}: only {len(avail)} local device(s) "
                             f"({avail[0].platform})")
    return jax.sharding.Mesh(np.asarray(avail[:max(devices, 1)]), ("scenarios",))


def _stack(trees: Sequence[Any]):
    import jax

    return jax.tree_util.tree_map(lambda *xs: np.stack([np.asarray(x) for x in xs]), *trees)


def round_chunk(chunk_size: int, lanes: int, devices: int) -> int:
    """The chunk size rounded up to a multiple of lanes * devices."""
    q = max(int(lanes), 1) * max(int(devices), 1)
    return int(math.ceil(int(chunk_size) / q) * q)


def evaluate(kind, cfg, inputs: Sequence[Any], ids: Sequence[int], root_seed: int,
             chunk_size: int, mesh=None, lanes: int = 4) -> dict[str, np.ndarray]:
    """Run ``kind.run`` for each (input, id) in fixed-size chunks; returns {metric: (len,)}.

    Args:
      kind, cfg: the scenario kind and one bucket's static config.
      inputs: built scenario inputs (``kind.build`` pytrees), one per rollout.
      ids: scenario id of each rollout (its key is ``fold_in(PRNGKey(root_seed), id)``).
      root_seed: the spec's root seed.
      chunk_size: rollouts per chunk (rounded up to a multiple of lanes x devices); the last
        chunk is padded by repeating its last rollout and the padding's results are dropped.
      mesh: optional 1-D Mesh: each chunk is split into one equal shard per mesh device, each
        shard placed on its device and run by the same compiled per-device program
        (dispatch is asynchronous, so the devices run concurrently). Not one SPMD-partitioned
        program: on XLA:CPU that one rounds differently from the single-device program
        (measured: last-ulp differences), and results must not depend on the device count.
      lanes: vmap width of the compiled program (see ``compiled``).
    """
    pending = dispatch(kind, cfg, inputs, ids, root_seed, chunk_size, mesh, lanes, depth=2)
    return gather(pending)


def dispatch(kind, cfg, inputs: Sequence[Any], ids: Sequence[int], root_seed: int,
             chunk_size: int, mesh=None, lanes: int = 4, depth: int | None = None) -> list:
    """Dispatch the chunks of ``evaluate`` asynchronously; ``gather`` fetches the results.

    With ``depth`` set, at most ``depth`` chunks are in flight: the oldest is fetched (to the
    host, as NumPy) before the next is dispatched, which bounds device memory; None dispatches
    every chunk at once (a task of one chunk, pipelined by ``run_sweep``).
    """
    import jax

    fn = compiled(kind, cfg, lanes)
    devices = list(mesh.devices.flat) if mesh is not None else [None]
    D = len(devices)
    chunk_size = round_chunk(chunk_size, lanes, D)
    per = chunk_size // D
    roots = [jax.random.PRNGKey(int(root_seed)) if d is None
             else jax.device_put(jax.random.PRNGKey(int(root_seed)), d) for d in devices]
    pending: list = []
    for start in range(0, len(inputs), chunk_size):
        chunk = list(inputs[start:start + chunk_size])
        cid = list(ids[start:start + chunk_size])
        real = len(chunk)
        chunk += [chunk[-1]] * (chunk_size - real)
        cid += [cid[-1]] * (chunk_size - real)
        parts = []
        for j, d in enumerate(devices):
            batch = _stack(chunk[j * per:(j + 1) * per])
            id_arr = np.asarray(cid[j * per:(j + 1) * per], dtype=np.uint32)
            if d is not None:
                batch, id_arr = jax.device_put((batch, id_arr), d)
            parts.append(fn(roots[j], id_arr, batch))  # asynchronous
        pending.append((real, parts))
        if depth is not None:
            in_flight = [i for i, p in enumerate(pending) if not isinstance(p, dict)]
            if len(in_flight) > depth:
                i = in_flight[0]
                pending[i] = _fetch(*pending[i])
    return pending


def _fetch(real: int, parts: list) -> dict[str, np.ndarray]:
    return {k: np.concatenate([np.asarray(p[k]) for p in parts])[:real] for k in parts[0]}


def gather(pending: list) -> dict[str, np.ndarray]:
    """The results of ``dispatch``: {metric: (rollouts,)} in input order."""
    done = [p if isinstance(p, dict) else _fetch(*p) for p in pending]
    if not done:
        return {}
    return {k: np.concatenate([d[k] for d in done]) for k in done[0]}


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
    import jax

    if task.x64 is not None and bool(jax.config.read("jax_enable_x64")) != task.x64:
        jax.config.update("jax_enable_x64", task.x64)  # a worker matches its client
    kind = KINDS[task.kind]
    cfg = kind.make_config(task.config, task.bucket)
    mesh = make_mesh(task.devices) if task.devices > 1 else None
    chunk = round_chunk(task.chunk_size, task.lanes, task.devices)
    ids = [int(r["scenario_id"]) for r in task.rows]
    if task.mode == "dpmin":
        from jaxflock.sweep.dpmin import dpmin_search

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
    import jax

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
    import jax

    import jaxflock
    from jaxflock.sweep.store import ResultStore

    chunk_size = int(chunk_size or spec.chunk_size)
    if chunk_size < 1:
        raise ParameterError(f"--chunk-size must be >= 1, got {chunk_size}")
    if devices < 1:
        raise ParameterError(f"--devices must be >= 1, got {devices}")
    if scheduler is None:
        make_mesh(devices)  # fail early with one line if there are too few devices
    else:
        from jaxflock.sweep.cluster import check_scheduler

        check_scheduler(scheduler)  # before the manifest is touched
    from jaxflock.validate import check_out_dir

    check_out_dir(out)
    rounded = round_chunk(chunk_size, spec.lanes, devices if scheduler is None else 1)
    if rounded != chunk_size and progress:
        print(f"jaxflock sweep: chunk size {chunk_size} rounded up to {rounded} "
              f"(a multiple of lanes={spec.lanes} x devices)", file=sys.stderr)
    table = scenario_table_for(spec)
    manifest = dict(spec_hash=spec.hash(), spec_source=os.path.abspath(spec.source),
                    spec=spec.canonical(), scenarios=int(len(table)),
                    jaxflock_version=jaxflock.__version__, jax_version=jax.__version__,
                    x64=bool(jax.config.read("jax_enable_x64")))
    with ResultStore(out, manifest) as store:
        return _run_in_store(store, spec, table, manifest, out, chunk_size, devices, scheduler,
                             progress, consolidate_every_s)


def _run_in_store(store, spec, table, manifest, out, chunk_size, devices, scheduler, progress,
                  consolidate_every_s):
    import jax
    from tqdm import tqdm

    if store.manifest.get("x64", manifest["x64"]) != manifest["x64"]:
        raise ParameterError(
            f"{out} was written with jax_enable_x64={store.manifest.get('x64')}, this run has "
            f"{manifest['x64']}; resume with the same precision or use a new --out folder")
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
            from jaxflock.sweep.cluster import run_tasks_dask

            results = run_tasks_dask(tasks, scheduler)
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


def scenario_table_for(spec) -> pd.DataFrame:
    from jaxflock.sweep.spec import scenario_table

    return scenario_table(spec, KINDS[spec.kind])
