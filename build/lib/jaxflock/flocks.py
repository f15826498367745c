"""Initial flocks: a dense near-lattice, a sparse almost-linear line, keyed perturbations, and
relaxation to an equilibrium of eq. (4) with the pursuer absent.

Shapes are NumPy-side constructions (the geometry is not traced); ``relax`` runs the compiled
rollout. Every function returns positions padded to ``n_max`` rows with a bool mask.
"""
from __future__ import annotations

import numpy as np
import jax
import jax.numpy as jnp

from jaxflock.integrate import flock_rollout
from jaxflock.metrics import centroid
from jaxflock.params import FlockParams

__all__ = ["dense", "linear", "perturb", "relax", "pad", "place"]


def pad(x, n_max: int | None = None):
    """Pad (n, 3) positions to (n_max, 3) with zero rows; returns (x_padded, mask)."""
    x = np.asarray(x, dtype=float)
    n = x.shape[0]
    n_max = n if n_max is None else int(n_max)
    if n_max < n:
        raise ValueError(f"n_max={n_max} is smaller than the flock size n={n}")
    out = np.zeros((n_max, 3))
    out[:n] = x
    mask = np.zeros(n_max, bool)
    mask[:n] = True
    return out, mask


def dense(n: int, spacing: float = 5.0, altitude: float = 0.0, n_max: int | None = None):
    """A planar hexagonal patch of n birds, nearest-neighbour spacing ``spacing`` (m),
    centred on (0, 0, altitude): the n lattice points closest to the centre."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    k = int(np.ceil(np.sqrt(n))) + 2
    i, j = np.meshgrid(np.arange(-k, k + 1), np.arange(-k, k + 1), indexing="ij")
    pts = np.stack([i + 0.5 * j, j * np.sqrt(3) / 2], -1).reshape(-1, 2) * spacing
    # deterministic order: by distance, ties by angle
    order = np.lexsort((np.arctan2(pts[:, 1], pts[:, 0]), np.round(np.hypot(*pts.T), 9)))
    pts = pts[order[:n]]
    pts = pts - pts.mean(0)
    x = np.column_stack([pts, np.full(n, float(altitude))])
    return pad(x, n_max)


def linear(n: int, spacing: float = 8.0, direction=(0.0, 1.0, 0.0), altitude: float = 0.0,
           n_max: int | None = None):
    """n birds evenly spaced (m) along ``direction``, centred on (0, 0, altitude)."""
    if n < 1:
        raise ValueError(f"n must be >= 1, got {n}")
    d = np.asarray(direction, dtype=float)
    d = d / np.linalg.norm(d)
    s = (np.arange(n) - (n - 1) / 2) * spacing
    x = s[:, None] * d[None, :] + np.array([0.0, 0.0, altitude])
    return pad(x, n_max)


def perturb(key, x, mask, sigma: float = 0.5, planar: bool = True):
    """Add N(0, sigma^2) noise (m) to the real birds; ``planar`` keeps z unchanged."""
    x = jnp.asarray(x)
    noise = sigma * jax.random.normal(key, x.shape, dtype=x.dtype)
    if planar:
        noise = noise.at[:, 2].set(0.0)
    return jnp.where(jnp.asarray(mask)[:, None], x + noise, x)


def place(x, mask, cg):
    """Translate the real birds so that their centroid is ``cg`` (3,)."""
    x = jnp.asarray(x)
    shift = jnp.asarray(cg, dtype=x.dtype) - centroid(x, mask)
    return jnp.where(jnp.asarray(mask)[:, None], x + shift[None, :], x)


def relax(x, mask, p: FlockParams, t: float = 200.0, dt: float = 0.05, graph="undirected"):
    """Relax a flock to an equilibrium of eq. (4) with no pursuer.

    Starts from velocities v_d, integrates for ``t`` seconds, re-centres the centroid to the
    origin and synchronises velocities to v_d (the co-moving equilibrium of eq. 7).
    Returns (x, v), each (n_max, 3); padded rows are zero.
    """
    x = jnp.asarray(x)
    mask = jnp.asarray(mask, bool)
    v_d = jnp.asarray(p.v_d, dtype=x.dtype)
    v = jnp.where(mask[:, None], jnp.broadcast_to(v_d, x.shape), 0.0)
    x1, _ = flock_rollout(x, v, p, steps=int(round(t / dt)), dt=dt, mask=mask, graph=graph)
    x1 = place(x1, mask, jnp.zeros(3, x.dtype))
    x1 = jnp.where(mask[:, None], x1, 0.0)
    return x1, v
