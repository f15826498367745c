"""The compiled batch machinery of a sweep: one ``jit`` program per (kind, bucket config, lanes),
fixed-size chunks padded by repeating the last rollout, asynchronous dispatch over the local
devices of a 1-D mesh, and the gather of their results (``engine`` schedules tasks on top).

Invariances (tested): a scenario's numbers depend only on its own inputs and on its key
``fold_in(PRNGKey(root_seed), scenario_id)``; not on the chunk size, its neighbours in the chunk,
the padding of the last chunk, or the number of local devices the chunk is sharded over.
"""
from __future__ import annotations

import collections
import contextlib
import math
import sys
import time
from typing import Any, Callable, Iterator, Sequence

import jax
import numpy as np

from jaxflock.errors import ParameterError

__all__ = ["TRACE_COUNT", "compiled", "make_mesh", "round_chunk", "evaluate", "dispatch",
           "gather", "stack", "compile_notes"]

#: Traces of each compiled batch function, keyed by (kind, cfg): the retrace guard reads it.
TRACE_COUNT: collections.Counter = collections.Counter()
_COMPILED: dict = {}
#: the (program, shapes) already called in this process: a first call compiles (or loads the
#: program from the persistent cache); ``compile_notes`` says so on stderr
_CALLED: set = set()
_NOTES: dict[str, Any] = {"write": None, "total": 0, "count": 0, "bar": None}


@contextlib.contextmanager
def compile_notes(total: int, bar=None) -> Iterator[None]:
    """Inside the block, each first call of a compiled batch program writes one line to
    stderr, ``compiling herding, bucket 16 (1 of 3) ... 12.3 s``: the wait before the first
    results, named. ``total``: the programs the run expects (0: no count); ``bar``: a tqdm bar
    on stderr, cleared for the line and drawn again after it."""
    old = dict(_NOTES)
    _NOTES.update(write=_stderr, total=int(total), count=0, bar=bar)
    try:
        yield
    finally:
        _NOTES.update(old)


def _stderr(text: str) -> None:
    sys.stderr.write(text)
    sys.stderr.flush()


def _call(fn, key, root, ids, batch):
    """``fn(root, ids, batch)``, with a compile note the first time these shapes are seen."""
    sig = (key, ids.shape, str(jax.tree_util.tree_structure(batch)),
           tuple(np.shape(a) for a in jax.tree_util.tree_leaves(batch)))
    write = _NOTES["write"]
    if write is None or sig in _CALLED:
        _CALLED.add(sig)
        return fn(root, ids, batch)
    _CALLED.add(sig)
    _NOTES["count"] += 1
    kind, cfg, _ = key
    of = f" ({_NOTES['count']} of {_NOTES['total']})" if _NOTES["total"] else ""
    bucket = getattr(cfg, "n_max", None)
    bar = _NOTES["bar"]
    if bar is not None:
        bar.clear()
    write(f"compiling {kind}{f', bucket {bucket}' if bucket is not None else ''}{of} ...")
    t0 = time.perf_counter()
    try:
        out = fn(root, ids, batch)  # traces and compiles now; the run itself is asynchronous
    finally:
        write(f" {time.perf_counter() - t0:.1f} s\n")
        if bar is not None:
            bar.refresh()
    return out


def compiled(kind, cfg, lanes: int) -> Callable:
    """The one compiled batch program of a (kind, bucket config, lanes).

    Signature ``f(root_key, ids, inputs) -> {metric: (B,)}`` with B a multiple of ``lanes``:
    ``lax.map`` over groups of ``lanes`` scenarios, each group one ``vmap(kind.run)``; keys are
    derived inside, ``fold_in(root_key, id)`` per scenario. Every scenario is thus computed by
    the same vmap of the same width whatever B (the chunk size), its neighbours or the device:
    results are bit-identical across chunk sizes and device counts (tested). A plain vmap over
    B would let XLA pick a different program (and last-ulp roundings) for each B. One lane
    (``lanes = 1``) is computed as a vmap of two, the lane and its copy: XLA drops a batch
    dimension of one and compiles (and rounds) the herding program differently, so without the
    copy ``lanes = 1`` would not give the numbers of ``lanes = 4``.

    Not covered: a chunk of a single group (chunk size = lanes), whose loop XLA removes, and
    elementwise transcendental functions (``tan``, ``exp`` ...) applied across the lanes, which
    XLA:CPU computes with vector code in one width and scalar code in another; both can move a
    result by its last bit (measured on a test kind; the herding program gives the same bits
    at lanes 2, 3, 4, 6 and 12).
    """
    key = (kind.name, cfg, int(lanes))
    fn = _COMPILED.get(key)
    if fn is None:
        W = int(lanes)

        def lanes_of(root, ids, inputs):
            keys = jax.vmap(lambda i: jax.random.fold_in(root, i))(ids)
            return jax.vmap(lambda k, x: kind.run(k, x, cfg))(keys, inputs)

        def group(root, ids, inputs):
            if W == 1:  # one lane as a vmap of two, its copy dropped (see the docstring)
                twice = lambda a: jax.numpy.concatenate([a, a])  # noqa: E731
                out = lanes_of(root, twice(ids), jax.tree_util.tree_map(twice, inputs))
                return jax.tree_util.tree_map(lambda a: a[:1], out)
            return lanes_of(root, ids, inputs)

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
    avail = jax.local_devices()
    if devices > len(avail):
        raise ParameterError(f"--devices {devices}: only {len(avail)} local device(s) "
                             f"({avail[0].platform})")
    return jax.sharding.Mesh(np.asarray(avail[:max(devices, 1)]), ("scenarios",))


def stack(trees: Sequence[Any]):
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
            batch = stack(chunk[j * per:(j + 1) * per])
            id_arr = np.asarray(cid[j * per:(j + 1) * per], dtype=np.uint32)
            if d is not None:
                batch, id_arr = jax.device_put((batch, id_arr), d)
            parts.append(_call(fn, (kind.name, cfg, int(lanes)), roots[j], id_arr,
                               batch))  # asynchronous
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
