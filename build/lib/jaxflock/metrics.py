"""Flock metrics: centroid and radius (eq. 3), connected components of the R_com graph,
least pairwise distance, mean nearest-neighbour distance, least bird-pursuer distance. All mask-aware and jit-able; positions
are (n, 3) arrays (a leading batch axis works through vmap).
"""
from __future__ import annotations

import math

import jax
import jax.numpy as jnp

__all__ = [
    "centroid",
    "radius",
    "n_components",
    "least_pair_distance",
    "mean_nearest_distance",
    "least_distance_to",
]


def _mask(x, mask):
    return jnp.ones(x.shape[0], bool) if mask is None else jnp.asarray(mask, bool)


def centroid(x, mask=None):
    """Eq. (3): x_cg = mean of the real birds' positions. x (n, 3) -> (3,)."""
    m = _mask(x, mask)
    w = m.astype(x.dtype)
    return jnp.sum(x * w[:, None], axis=0) / jnp.maximum(jnp.sum(w), 1.0)


def radius(x, mask=None):
    """Eq. (3): R_F = max_i ||x_i - x_cg|| over the real birds (m)."""
    m = _mask(x, mask)
    d = x - centroid(x, m)[None, :]
    d2 = jnp.sum(d * d, axis=-1)
    r2 = jnp.max(jnp.where(m, d2, 0.0))
    return jnp.sqrt(jnp.where(r2 > 0, r2, 1.0)) * (r2 > 0)


def _pair_d2(x):
    diff = x[:, None, :] - x[None, :, :]
    return jnp.sum(diff * diff, axis=-1)


def n_components(x, R_com, mask=None):
    """Number of connected components of the undirected graph ||x_i - x_j|| <= R_com.

    Reachability by repeated squaring of (A + I): ceil(log2 n) boolean matrix products.
    """
    n = x.shape[0]
    m = _mask(x, mask)
    adj = (_pair_d2(x) <= jnp.asarray(R_com) ** 2) & m[:, None] & m[None, :]
    reach = adj | jnp.eye(n, dtype=bool)
    for _ in range(max(1, math.ceil(math.log2(max(n, 2))))):
        r = reach.astype(jnp.float32)
        reach = (r @ r) > 0
    # a component's representative is its lowest index: no reachable j < i
    lower = jnp.tril(jnp.ones((n, n), bool), k=-1)
    is_rep = m & ~jnp.any(reach & lower, axis=1)
    return jnp.sum(is_rep).astype(jnp.int32)


def least_pair_distance(x, mask=None):
    """Least distance between two different real birds (m); inf with fewer than two birds."""
    n = x.shape[0]
    m = _mask(x, mask)
    valid = m[:, None] & m[None, :] & ~jnp.eye(n, dtype=bool)
    d2 = jnp.where(valid, _pair_d2(x), jnp.inf)
    return jnp.sqrt(jnp.min(d2))


def mean_nearest_distance(x, mask=None):
    """Mean over the real birds of the distance to their nearest real neighbour (m): the flock's
    spacing (R_safe for adjacent birds, as the paper describes its flocks); nan with fewer than
    two birds."""
    n = x.shape[0]
    m = _mask(x, mask)
    valid = m[:, None] & m[None, :] & ~jnp.eye(n, dtype=bool)
    d2 = jnp.min(jnp.where(valid, _pair_d2(x), jnp.inf), axis=1)
    nearest = jnp.sqrt(jnp.where(m & jnp.isfinite(d2), d2, 1.0))
    k = jnp.sum(m)
    return jnp.where(k >= 2, jnp.sum(jnp.where(m, nearest, 0.0)) / jnp.maximum(k, 1), jnp.nan)


def least_distance_to(x, point, mask=None):
    """Least distance from ``point`` (3,) to any real bird (m)."""
    m = _mask(x, mask)
    d = x - point[None, :]
    return jnp.sqrt(jnp.min(jnp.where(m, jnp.sum(d * d, axis=-1), jnp.inf)))
