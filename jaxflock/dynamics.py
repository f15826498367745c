"""The flock model: neighbourhoods (eqs. 1-2), bird acceleration (eq. 4), evasion (eq. 5).

Public functions take positions and velocities as ``(n, 3)`` arrays (birds first).
Internally everything runs on the birds-last layout ``(3, n)`` (``*_T`` functions), which the
rollout keeps through its whole scan. For the default metric graph the pair sums of eq. (4) run
partner by partner (one elementwise pass over (3, n) per partner j, no (n, n) temporary); a
knn graph (directed or symmetrised) needs the ranks of all pairs and goes through the (n, n)
adjacency.
benchmarks/RESULTS.md records what each layout gave.

Gradient safety: pair and pursuer distances enter through ``rsqrt(max(d^2, d_floor^2))`` with
masked entries replaced before the division (the double-``where`` trick), so values and gradients
stay finite for coincident birds, a pursuer sitting on a bird, the diagonal and padded birds.
``d_floor = DISTANCE_FLOOR * R_safe`` changes the model only for birds closer than 1 % of R_safe
(docs/parameters.md).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflock.params import FlockParams, graph_spec

__all__ = [
    "acceleration",
    "acceleration_T",
    "neighbour_matrix_T",
    "evasion_T",
    "DISTANCE_FLOOR",
    "as_dtype",
    "prepare_inputs",
]

#: Distances below DISTANCE_FLOOR * R_safe are floored (keeps coincident birds finite).
DISTANCE_FLOOR = 1e-2


def _pair_geometry_T(xT: jnp.ndarray):
    """r_ij = x_j - x_i as three (n, n) planes and the squared distances (n, n)."""
    r = xT[:, None, :] - xT[:, :, None]  # (3, n, n): [c, i, j] = x_j[c] - x_i[c]
    d2 = jnp.sum(r * r, axis=0)
    return r, d2


def neighbour_matrix_T(xT, p: FlockParams, mask=None, graph: str = "undirected"):
    """Adjacency of eq. (2): ``A[i, j] = 1`` if j in J_i. Returns float (n, n) and d^2 (n, n).

    ``undirected``: J_i = N_i of eq. (1), j != i and ||r_ij|| <= R_com.
    ``knn:K``: J_i = the K nearest birds of N_i (directed; fewer if N_i has fewer than K).
    ``sknn:K``: j in J_i if j is in i's knn set or i in j's (undirected).
    Padded birds (mask False) are in no neighbourhood and have none.
    """
    n = xT.shape[-1]
    _, d2 = _pair_geometry_T(xT)
    not_self = ~jnp.eye(n, dtype=bool)
    valid = not_self & (d2 <= jnp.asarray(p.R_com) ** 2)
    if mask is not None:
        valid = valid & mask[:, None] & mask[None, :]
    k, symmetric = graph_spec(graph)
    if k is not None and k < n - 1:
        # Rank candidates by distance; keep the K nearest valid ones per row.
        big = jnp.where(valid, d2, jnp.inf)
        _, idx = jax.lax.top_k(-big, k)
        chosen = jnp.sum(jax.nn.one_hot(idx, n, dtype=bool), axis=-2) > 0
        if symmetric:
            chosen = chosen | chosen.T
        valid = valid & chosen
    return valid, d2


def evasion_T(xT, vT, x_p, v_p, p: FlockParams, mask=None):
    """Eq. (5), birds-last: H(r_pi) as (3, n). r_pi = x_i - x_p, rdot_pi = v_i - v_p.

    H = r_pi / ||r_pi||^3 where ||r_pi|| < R_fear and r_pi . rdot_pi < 0, else 0.
    x_p, v_p of shape (k, 3): k pursuers, the terms summed over them (superposition).
    """
    if jnp.ndim(x_p) == 2:
        return sum(evasion_T(xT, vT, x_p[i], v_p[i], p, mask) for i in range(x_p.shape[0]))
    r = xT - x_p[:, None]
    rdot = vT - v_p[:, None]
    d2 = jnp.sum(r * r, axis=0)
    on = (d2 < jnp.asarray(p.R_fear) ** 2) & (jnp.sum(r * rdot, axis=0) < 0)
    if mask is not None:
        on = on & mask
    floor2 = (DISTANCE_FLOOR * jnp.asarray(p.R_safe)) ** 2
    m = jnp.where(on, jnp.maximum(d2, floor2), 1.0)  # double where: finite gradients
    return jnp.where(on, jax.lax.rsqrt(m * m * m), 0.0)[None, :] * r


#: Flocks up to this size unroll the loop over partners j (one fused kernel per partner);
#: larger ones run it as a partially unrolled fori_loop (bounded compile time).
UNROLL_MAX = 32


def _metric_pair_sum_T(xT, vT, p: FlockParams, mask=None):
    """Sum over j in N_i of eq. (4)'s pair terms, metric undirected graph, birds-last.

    k_s (1 - R_safe^3/||r_ij||^3) r_ij + k_a (v_j - v_i), summed partner by partner so that no
    (n, n) or (3, n, n) temporary exists: each partner j is one elementwise pass over (3, n).
    """
    n = xT.shape[-1]
    idx = jnp.arange(n)
    R_safe = jnp.asarray(p.R_safe, xT.dtype)
    Rs3 = R_safe**3
    Rc2 = jnp.asarray(p.R_com, xT.dtype) ** 2
    floor2 = (DISTANCE_FLOOR * R_safe) ** 2
    k_s = jnp.asarray(p.k_s, xT.dtype)
    k_a = jnp.asarray(p.k_a, xT.dtype)

    def partner(j, xj, vj, mj):
        r = xj[:, None] - xT  # (3, n): r_ij = x_j - x_i
        d2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2]
        valid = (d2 <= Rc2) & (idx != j)
        if mask is not None:
            valid = valid & mask & mj
        m = jnp.where(valid, jnp.maximum(d2, floor2), 1.0)  # double where: finite gradients
        w = jnp.where(valid, k_s * (1.0 - Rs3 * jax.lax.rsqrt(m * m * m)), 0.0)
        a = jnp.where(valid, k_a, 0.0)
        return w[None, :] * r + a[None, :] * (vj[:, None] - vT)

    mask_j = jnp.ones(n, bool) if mask is None else mask
    if n <= UNROLL_MAX:
        acc = jnp.zeros_like(xT)
        for j in range(n):
            acc = acc + partner(j, xT[:, j], vT[:, j], mask_j[j])
        return acc

    def body(j, acc):
        xj = jax.lax.dynamic_index_in_dim(xT, j, axis=1, keepdims=False)
        vj = jax.lax.dynamic_index_in_dim(vT, j, axis=1, keepdims=False)
        return acc + partner(j, xj, vj, mask_j[j])

    return jax.lax.fori_loop(0, n, body, jnp.zeros_like(xT), unroll=8)


def _graph_pair_sum_T(xT, vT, p: FlockParams, mask, graph):
    """Pair terms of eq. (4) for any graph of eq. (2), through the (n, n) adjacency."""
    r, d2 = _pair_geometry_T(xT)
    valid, _ = neighbour_matrix_T(xT, p, mask, graph)
    R_safe = jnp.asarray(p.R_safe)
    floor2 = (DISTANCE_FLOOR * R_safe) ** 2
    m = jnp.where(valid, jnp.maximum(d2, floor2), 1.0)
    w = jnp.where(valid, p.k_s * (1.0 - R_safe**3 * jax.lax.rsqrt(m * m * m)), 0.0)
    spring = jnp.sum(w[None] * r, axis=-1)
    a_edge = valid.astype(xT.dtype)
    align = p.k_a * (jnp.einsum("ij,cj->ci", a_edge, vT) - jnp.sum(a_edge, axis=-1)[None] * vT)
    return spring + align


def acceleration_T(xT, vT, x_p, v_p, p: FlockParams, mask=None, graph: str = "undirected",
                   response=None):
    """Eq. (4) on the birds-last layout: xT, vT (3, n) -> (3, n). ``x_p=None``: no pursuer.

    ``response``: a ``jaxflock.response.Response`` (its evasion term replaces eq. 5's);
    None: eq. (5)."""
    if graph == "undirected":
        acc = _metric_pair_sum_T(xT, vT, p, mask)
    else:
        acc = _graph_pair_sum_T(xT, vT, p, mask, graph)
    v_d = jnp.asarray(p.v_d, dtype=xT.dtype)
    acc = acc + p.k_g * (v_d[:, None] - vT)
    if x_p is not None:
        x_p, v_p = jnp.asarray(x_p), jnp.asarray(v_p)
        if response is None:
            acc = acc + p.k_p * evasion_T(xT, vT, x_p, v_p, p, mask)
        else:
            acc = acc + response.acceleration(xT, vT, x_p, v_p, p, mask)
    if mask is not None:
        acc = jnp.where(mask[None, :], acc, 0.0)
    return acc


def acceleration(x, v, x_p, v_p, p: FlockParams, mask=None, graph: str = "undirected"):
    """Bird accelerations, eq. (4) with the evasion of eq. (5).

    Args:
      x, v: (n, 3) positions (m) and velocities (m/s).
      x_p, v_p: (3,) pursuer position and velocity, or ``None`` for no pursuer.
      p: FlockParams.
      mask: optional (n,) bool, True for real birds. Padded birds neither exert nor feel
        anything and their rows are 0.
      graph: ``"undirected"`` (metric, eq. 1), ``"knn:K"`` (directed K nearest within R_com) or
        ``"sknn:K"`` (knn made undirected).

    Returns:
      (n, 3) accelerations, m/s^2.
    """
    x, v, p, x_p, v_p, mask = prepare_inputs(x, v, p, x_p, v_p, mask)
    return _acceleration_jit(x.T, v.T, x_p, v_p, p, mask, graph).T


def as_dtype(p: FlockParams, dtype) -> FlockParams:
    """FlockParams with every leaf an array of ``dtype`` (avoids retraces on weak types)."""
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), p)


def prepare_inputs(x, v, p, x_p=None, v_p=None, mask=None):
    """The public API's coercions: float positions, v / pursuer / params in x's dtype, v_p = 0
    when only x_p is given, a bool mask. Returns (x, v, p, x_p, v_p, mask)."""
    x = jnp.asarray(x)
    if not jnp.issubdtype(x.dtype, jnp.floating):
        x = x.astype(jnp.result_type(float))
    v = jnp.asarray(v, dtype=x.dtype)
    if x_p is not None:
        x_p = jnp.asarray(x_p, dtype=x.dtype)
        v_p = jnp.zeros(3, x.dtype) if v_p is None else jnp.asarray(v_p, dtype=x.dtype)
    if mask is not None:
        mask = jnp.asarray(mask, dtype=bool)
    return x, v, as_dtype(p, x.dtype), x_p, v_p, mask


_acceleration_jit = jax.jit(acceleration_T, static_argnames=("graph",))
