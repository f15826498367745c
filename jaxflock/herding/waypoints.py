"""Algorithm 2: selection of m waypoints from uniform samples of X_p (eq. 13).

Fixed shapes throughout (jit/vmap-able):

1. ``n_samples`` (MaxSampleNumber) candidates uniform in a box around the flock: the birds'
   bounding box grown by R_fear horizontally and by ``z_half`` vertically (``z_half = 0`` keeps
   the pursuer at the flock's mean altitude). Candidates outside X_p,
   R_min <= min_i ||x - x_i|| <= R_fear, are masked out: rejection sampling, so the accepted ones
   are uniform in X_p (intersected with the box, which contains all of X_p for z_half >= R_fear).
2. rho (eq. 17, signed towards the chosen locus, evaluated as if the pursuer arrives closing on the
   flock) at every candidate.
3. Selection (``MWaypointParams.selection``, docs/interpretations.md):
   ``greedy`` (0): in descending rho, take the best eligible candidate (valid, rho > 0), drop
   every candidate within delta_w of it, repeat m times.
   ``paper`` (1): Alg. 2 as printed: scan the candidates in sample order, accept one when
   rho > 0 and it is farther than delta_w from every one accepted before it, then sort the
   accepted ones by descending rho and keep the first m. Both satisfy Definition 2; greedy
   keeps the best candidate, the printed scan can lose it to a worse one that came first.

MaxSampleNumber (``MWaypointParams.sampling``): ``box`` (0) counts draws: the first ``n_samples``
box draws, rho at (up to) the first ``n_eval`` of them in X_p. ``paper`` (1) counts samples in
X_p: the first ``n_eval`` (or ``n_samples``) in-X_p samples of a pool of ``n_pool`` draws
(the static-shape stand-in for "draw until"; the pool can run short, then fewer are used).

Output: (m, 3) waypoints *relative to x_cg* (the flock moves between planning and engagement),
sorted by descending rho, a (m,) validity mask (the valid ones come first) and their rho.
"""
from __future__ import annotations

import jax
import jax.numpy as jnp

from jaxflock.herding import geometry

__all__ = ["sample_X_p", "select_waypoints"]


def _box(x, mask, R_fear, z_half):
    big = jnp.asarray(1e9, x.dtype)
    lo = jnp.min(jnp.where(mask[:, None], x, big), axis=0)
    hi = jnp.max(jnp.where(mask[:, None], x, -big), axis=0)
    grow = jnp.stack([jnp.asarray(R_fear, x.dtype), jnp.asarray(R_fear, x.dtype),
                      jnp.asarray(z_half, x.dtype)])
    return lo - grow, hi + grow


def _dist2(s, x, mask):
    """(S, n_max) squared distances from samples s (S, 3) to the birds, built from (S, n) planes
    (no (S, n, 3) temporary); padded birds are moved far away instead of masking the planes."""
    xf = jnp.where(mask[:, None], x, 1e4)
    d2 = jnp.zeros((s.shape[0], x.shape[0]), x.dtype)
    for c in range(3):
        dc = xf[None, :, c] - s[:, c:c + 1]
        d2 = d2 + dc * dc
    return d2


def sample_X_p(key, x, mask, R_min, R_fear, n_samples: int, z_half=0.0, sample_3d: bool = False,
               u=None):
    """Uniform candidates in a box around the flock and their X_p membership (eq. 13).

    Args:
      key: PRNG key. x: (n_max, 3) bird positions (m); mask: (n_max,) bool.
      R_min, R_fear: the bounds of eq. (13), m. n_samples: static sample count.
      z_half: vertical half-extent of the box beyond the flock's altitude range, m.
      sample_3d: static; False puts every sample at the flock's mean altitude (planar herding,
        2 random numbers per sample instead of 3).
      u: optional (n_samples, 2 or 3) uniforms in [0, 1) to use instead of drawing from ``key``.
    Returns:
      (samples (S, 3), in_X_p (S,) bool, d2 (S, n_max) squared distances to the birds (huge for
      padded birds)).
    """
    lo, hi = _box(x, mask, R_fear, z_half)
    if u is None:
        u = jax.random.uniform(key, (n_samples, 3 if sample_3d else 2), dtype=x.dtype)
    if sample_3d:
        s = lo[None, :] + u * (hi - lo)[None, :]
    else:
        z_mid = jnp.sum(jnp.where(mask, x[:, 2], 0.0)) / jnp.maximum(jnp.sum(mask), 1)
        s = jnp.concatenate([lo[None, :2] + u * (hi - lo)[None, :2],
                             jnp.broadcast_to(z_mid, (n_samples, 1))], axis=1)
    d2 = _dist2(s, x, mask)
    dmin2 = jnp.min(d2, axis=1)
    ok = (dmin2 >= R_min * R_min) & (dmin2 <= R_fear * R_fear)
    return s, ok, d2


def _rho_weights(d2, p, model: str, rp):
    """(S, n) weights w with F_p = (k_p / n) sum_i w_i (x_i - x_s): ||H|| / d under ``model``."""
    inv = jax.lax.rsqrt(jnp.maximum(d2, 1e-6))
    if model == "smooth":
        d = jnp.maximum(d2, 1e-6) * inv
        return inv * inv * inv * jax.nn.sigmoid((p.R_fear - d) / rp.width)
    on = d2 < p.R_fear * p.R_fear
    w = jnp.where(on, inv * inv * inv, 0.0)
    if model == "saturated":  # k_p ||H|| = k_p / d^2 clipped to a_max
        mag = p.k_p * inv * inv
        w = w * jnp.where(mag > rp.a_max, rp.a_max / jnp.maximum(mag, 1e-30), 1.0)
    elif model in ("escape", "escape+stress"):  # the push fades inside R_esc (a planned node: no approach speed)
        d = jnp.maximum(d2, 1e-6) * inv
        w = w * (1.0 - jnp.clip((rp.R_esc - d) / rp.esc_width, 0.0, 1.0))
    elif model not in ("paper", "delayed", "heterogeneous", "stress"):
        raise ValueError(f"unknown response model {model!r}")
    return w


def select_waypoints(key, x, mask, x_cg, side, sigma, p, hp, wp, m: int, n_samples: int,
                     sample_3d: bool = False, u=None, n_eval: int | None = None,
                     n_pool: int | None = None, model: str = "paper", rp=None):
    """Algorithm 2 (see module docstring).

    Args:
      key: PRNG key; x: (n_max, 3); mask: (n_max,); x_cg: (3,) centroid (m).
      side: +-1 locus; sigma: +-1 sign of eq. (17) that deviates towards it.
      p: FlockParams; hp: the world's HerdParams (R_min, R_PZ, s); wp: m-waypoint's
        MWaypointParams (delta_w, z_half, sampling, selection).
      m, n_samples, sample_3d: static.
      u: optional uniforms replacing the draw from ``key`` (see ``sample_X_p``).
      n_eval: static; evaluate rho only at the first ``n_eval`` samples that lie in X_p
        (None: at all of them).
      n_pool: static; box draws (None: n_samples). ``wp.sampling`` = box uses the first
        n_samples of them, = paper all of them (see the module docstring).
      wp.selection: 0 greedy, 1 paper (module docstring).
      model: static; the response model F_p (eq. 14) is evaluated with, the herder's belief
        (``HerdConfig.planning_response``): ``paper``, ``delayed`` and ``heterogeneous`` use
        eq. (5) (a delay does not change a static evaluation; the herder cannot know which bird
        is bold, so it plans with the median gains); ``saturated`` clips each bird's k_p ||H||
        to ``rp.a_max``; ``smooth`` replaces the R_fear switch by sigmoid((R_fear - d) /
        rp.width) (the approach factor taken as 1: the pursuer arrives closing).
      rp: ``ResponseParams`` of ``model`` (read by saturated / smooth only).
      ``p`` is the herder's belief of the gains (k_p, k_g, R_fear): ``Scenario.belief``.
    Returns:
      (W_rel (m, 3) waypoints minus x_cg, valid (m,) bool, rho (m,) signed rho in m^2/s^2).
    """
    P = int(n_samples if n_pool is None else n_pool)
    s, ok, d2 = sample_X_p(key, x, mask, hp.R_min, p.R_fear, P, wp.z_half, sample_3d, u)
    R_div = hp.R_PZ + hp.s
    if P > n_samples:  # sampling = box counts the first n_samples draws only
        ok = ok & ((wp.sampling > 0.5) | (jnp.arange(P) < n_samples))
    if not n_eval:
        n_eval = n_samples
    if n_eval < P:
        # keep the first n_eval samples that lie in X_p (a uniform subset of the accepted
        # ones): rho, the expensive part, is then evaluated n_eval times instead of n_samples
        # compaction by a scatter of the accepted samples to their rank (a vmapped top_k and
        # gather cost about twice the rest of Alg. 2 on CPU); distances are recomputed for the
        # kept samples only. Slots beyond the accepted count stay invalid.
        # (an associative scan: XLA's CPU cumsum is a quadratic reduce-window)
        rank = jax.lax.associative_scan(jnp.add, ok.astype(jnp.int32)) - 1
        pos = jnp.where(ok & (rank < n_eval), rank, n_eval)
        s = jnp.zeros((n_eval + 1, 3), s.dtype).at[pos].set(s, mode="drop")[:n_eval]
        ok = jnp.arange(n_eval) < jnp.sum(ok)
        d2 = _dist2(s, x, mask)
    # eq. (14) at every sample, as if the pursuer arrives closing on the flock
    w = _rho_weights(d2, p, model, rp)
    n = jnp.maximum(jnp.sum(mask), 1).astype(x.dtype)
    gain = p.k_p / n
    v_d = jnp.asarray(p.v_d, x.dtype)
    F_x = gain * jnp.sum(w * (x[None, :, 0] - s[:, 0:1]), axis=1)
    F_y = gain * jnp.sum(w * (x[None, :, 1] - s[:, 1:2]), axis=1)
    rd = geometry.r_dc(x_cg, side, R_div, v_d)
    # eq. (17), f = 0: k . (r_dc x (k_g v_d + F_p)), signed towards the chosen locus
    r = sigma * (rd[0] * (p.k_g * v_d[1] + F_y) - rd[1] * (p.k_g * v_d[0] + F_x))
    score = jnp.where(ok & (r > 0.0), r, -jnp.inf)
    dw2 = wp.delta_w * wp.delta_w

    planes = [s[:, c] for c in range(3)]  # (S,) each: no trailing axis of 3 under vmap
    idx = jnp.arange(score.shape[0])

    def picks(score, drop_near):
        def pick(score, _):
            # the best remaining candidate (the first of equal ones), selected by a one-hot mask
            # (vectorises under vmap, where an indexed gather would not)
            best = jnp.max(score)
            good = best > -jnp.inf
            hot = idx == jnp.argmax(score)
            w = [jnp.sum(jnp.where(hot, a, 0.0)) for a in planes]
            if drop_near:
                gone = ((planes[0] - w[0]) ** 2 + (planes[1] - w[1]) ** 2
                        + (planes[2] - w[2]) ** 2) <= dw2
            else:
                gone = hot
            score = jnp.where(gone | ~good, -jnp.inf, score)
            return score, (jnp.stack(w), good, jnp.where(good, best, 0.0))

        _, out = jax.lax.scan(pick, score, None, length=m)
        return out

    def greedy(score):
        return picks(score, True)

    def printed(score):
        # lines 3-10: accept in sample order (rho > 0, farther than delta_w from every accepted
        # sample); lines 11-14: the m accepted ones of largest rho
        near = sum((a[:, None] - a[None, :]) ** 2 for a in planes) <= dw2  # (S, S)
        elig = score > -jnp.inf

        def scan_one(acc, xs):
            row, e, i = xs
            take = e & ~jnp.any(row & acc)
            return jnp.where(idx == i, take, acc), None

        acc, _ = jax.lax.scan(scan_one, jnp.zeros_like(elig), (near, elig, idx))
        return picks(jnp.where(acc, score, -jnp.inf), False)

    W, valid, rv = jax.lax.cond(wp.selection > 0.5, printed, greedy, score)
    W_rel = jnp.where(valid[:, None], W - x_cg[None, :], 0.0)
    return W_rel, valid, rv
