"""Algorithm 2: selection of m waypoints from uniform samples of X_p (eq. 13).

Fixed shapes throughout (jit/vmap-able):

1. ``n_samples`` (MaxSampleNumber) candidates uniform in a box around the flock: the birds'
   bounding box grown by R_fear horizontally and by ``z_half`` vertically (``z_half = 0`` keeps
   the pursuer at the flock's mean altitude). Candidates outside X_p,
   R_min <= min_i ||x - x_i|| <= R_fear, are masked out: rejection sampling, so the accepted ones
   are uniform in X_p (intersected with the box, which contains all of X_p for z_half >= R_fear).
2. rho (eq. 17, signed towards the chosen locus, evaluated as if the pursuer arrives closing on the
   flock) at every candidate.
3. Greedy selection in descending rho: take the best eligible candidate (valid, rho > 0), drop every
   candidate within delta_w of it, repeat m times. (The paper's Alg. 2 filters by delta_w in sample
   order and then sorts; descending-rho greedy keeps the best candidates and still guarantees the
   delta_w separation of Definition 2.)

Output: (m, 3) waypoints *relative to x_cg* (the flock moves between planning and engagement),
sorted by descending rho, a (m,) validity mask (the valid ones come first) and their rho.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflock.herding import geometry

__all__ = ["sample_X_p", "select_waypoints"]


def sample_X_p(key, x, mask, R_min, R_fear, n_samples: int, z_half=0.0):
    """Uniform candidates in a box around the flock and their X_p membership (eq. 13).

    Args:
      key: PRNG key. x: (n_max, 3) bird positions (m); mask: (n_max,) bool.
      R_min, R_fear: the bounds of eq. (13), m. n_samples: static sample count.
      z_half: vertical half-extent of the box beyond the flock's altitude range, m.
    Returns:
      (samples (S, 3), in_X_p (S,) bool, d_min (S,) least distance to a bird in m).
    """
    big = jnp.asarray(1e9, x.dtype)
    lo = jnp.min(jnp.where(mask[:, None], x, big), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], x, -big), axis=0)
    grow = jnp.stack([jnp.asarray(R_fear, x.dtype), jnp.asarray(R_fear, x.dtype),
                      jnp.asarray(z_half, x.dtype)])
    z_mid = jnp.sum(jnp.where(mask, x[:, 2], 0.0)) / jnp.maximum(jnp.sum(mask), 1)
    lo = lo - grow
    hi = hi + grow
    # z_half = 0: the samples lie in the flock's mean-altitude plane
    lo = lo.at[2].set(jnp.where(z_half > 0, lo[2], z_mid))
    hi = hi.at[2].set(jnp.where(z_half > 0, hi[2], z_mid))
    u = jax.random.uniform(key, (n_samples, 3), dtype=x.dtype)
    s = lo[None, :] + u * (hi - lo)[None, :]
    d = s[:, None, :] - x[None, :, :]
    d2 = jnp.where(mask[None, :], jnp.sum(d * d, axis=-1), jnp.inf)
    dmin = jnp.sqrt(jnp.min(d2, axis=1))
    ok = (dmin >= R_min) & (dmin <= R_fear)
    return s, ok, dmin


def select_waypoints(key, x, mask, x_cg, side, sigma, p, hp, m: int, n_samples: int):
    """Algorithm 2 (see module docstring).

    Args:
      key: PRNG key; x: (n_max, 3); mask: (n_max,); x_cg: (3,) centroid (m).
      side: +-1 locus; sigma: +-1 sign of eq. (17) that deviates towards it.
      p: FlockParams; hp: HerdParams (R_min, R_PZ, s, delta_w, z_half).
      m, n_samples: static.
    Returns:
      (W_rel (m, 3) waypoints minus x_cg, valid (m,) bool, rho (m,) signed rho in m^2/s^2).
    """
    s, ok, _ = sample_X_p(key, x, mask, hp.R_min, p.R_fear, n_samples, hp.z_half)
    R_div = hp.R_PZ + hp.s
    r = sigma * geometry.rho(s, x, mask, x_cg, side, R_div, p.v_d, p.k_g, p.k_p, p.R_fear)
    score = jnp.where(ok & (r > 0.0), r, -jnp.inf)
    dw2 = hp.delta_w * hp.delta_w

    def pick(score, _):
        j = jnp.argmax(score)
        good = score[j] > -jnp.inf
        w = s[j]
        dd = s - w[None, :]
        near = jnp.sum(dd * dd, axis=-1) <= dw2
        score = jnp.where(near | ~good, -jnp.inf, score)
        return score, (w, good, jnp.where(good, r[j], 0.0))

    _, (W, valid, rv) = jax.lax.scan(pick, score, None, length=m)
    W_rel = jnp.where(valid[:, None], W - x_cg[None, :], 0.0)
    return W_rel, valid, rv
