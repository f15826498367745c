"""The compiled batch machinery of a sweep: one ``jit`` program per (kind, bucket config, lanes),
fixed-size chunks padded by repeating the last rollout, asynchronous dispatch over the local
devices of a 1-D mesh, and the gather of their results (``engine`` schedules tasks on top).

Invariances (tested): a scenario's numbers depend only on its own inputs and on its key
``fold_in(PRNGKey(root_seed), scenario_id)``; not on the chunk size, its neighbours in the chunk,
the padding of the last chunk, or the number of local devices the chunk is sharded over.
"""
from __future__ import annotations

import collections
import math
from typing import Any, Callable, Sequence

import jax
import numpy as np

from jaxflock.errors import ParameterError

__all__ = ["TRACE_COUNT", "compiled", "make_mesh", "round_chunk", "evaluate", "dispatch",
           "gather", "stack"]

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
