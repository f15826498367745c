"""The benchmark scenario batch shared by bench_herding, bench_large_n and bench_policy.

B copies of one dense Table I flock (float32, approach bound 5 m, 500 m out), each translated by
a lateral offset in [-100, 100] m and an along-track offset in [-10, 10] m drawn from seed 0, so
that the B scenarios differ but cost the same.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import FlockParams
from jaxflock.herding import HerdParams, MWaypointParams, make_scenario


def _f32(a):
    a = jnp.asarray(a)
    return a.astype(jnp.float32) if jnp.issubdtype(a.dtype, jnp.floating) else a


def herding_batch(cfg, B: int, n: int | None = None):
    """(fp, batch, keys): FlockParams, a (B,)-stacked Scenario and (B,) PRNG keys for ``cfg``."""
    fp = FlockParams.paper()
    hp = HerdParams.calibrated(R_min=5.0)
    n = cfg.n_max if n is None else n
    sc = make_scenario(fp, hp, n=n, shape="dense", start_distance=500.0, seed=0, cfg=cfg)
    sc = sc.replace(policy_params=MWaypointParams.calibrated())
    sc = jax.tree_util.tree_map(_f32, sc)
    rng = np.random.default_rng(0)
    shift = np.zeros((B, 3), np.float32)
    shift[:, 0] = rng.uniform(-100, 100, B)
    shift[:, 1] = rng.uniform(-10, 10, B)
    batch = jax.tree_util.tree_map(lambda a: jnp.broadcast_to(a, (B,) + jnp.shape(a)), sc)
    m = jnp.asarray(sc.mask)[None, :, None]
    batch = batch.replace(x0=jnp.where(m, batch.x0 + shift[:, None, :], 0.0),
                          x_p0=batch.x_p0 + shift)
    keys = jax.vmap(jax.random.PRNGKey)(jnp.arange(B))
    return fp, batch, keys
