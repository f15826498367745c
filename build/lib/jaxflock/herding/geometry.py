"""Objective geometry of Section II-C and the CG-level quantities of Section V-A.

Frame: origin at the PZ centre, axes north, east, up (k = +z). v_d is horizontal.

* ``v_perp`` = k x v_d / |v_d| (for v_d north this is east).
* The two loci are the vertical lines +-R_div v_perp (R_div = R_PZ + s); ``side`` (+1 / -1) picks
  the one nearest x_cg at t = 0 (ties -> +1) and is kept for the whole run.
* x_div = side R_div v_perp + h(t) k with h(t) the flock's altitude (so r_dc is horizontal).

Sign convention (Fig. 6, eq. 17): with q_k = k . (r_dc x v_cg), the undisturbed flock (v_cg = v_d)
has q_k = -k . (v_d x r_dc). The paper assumes sign(k . (v_d x r_dc)) > 0 at the start and
maximises rho >= 0 (Fig. 6a, q_k driven up). That sign equals ``side`` whenever the CG is between
the two loci, so for the other locus (Fig. 6b) the objective is mirrored: we maximise
``sigma * rho`` with ``sigma = sign(k . (v_d x r_dc(0)))``. ``signed_rho`` returns that product, so
"rho > 0" below always means "deviates the flock towards the chosen locus".
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

__all__ = [
    "unit_axes",
    "horizontal_speed",
    "choose_side",
    "x_div",
    "r_dc",
    "q_k",
    "lateral_to_line",
    "F_p",
    "rho",
    "sigma0",
    "push_bound",
]

_K = (0.0, 0.0, 1.0)


def _k(dtype):
    return jnp.asarray(_K, dtype=dtype)


def horizontal_speed(v_d):
    """|v_d| in the horizontal plane, m/s (the flock's preferred ground speed without wind)."""
    v_d = jnp.asarray(v_d)
    return jnp.sqrt(v_d[0] * v_d[0] + v_d[1] * v_d[1])


def unit_axes(v_d):
    """(v_hat, v_perp), each (3,): v_hat = v_d/|v_d|, v_perp = k x v_hat (horizontal)."""
    v_d = jnp.asarray(v_d)
    vh = v_d.at[2].set(0.0)
    vh = vh / jnp.sqrt(jnp.maximum(jnp.sum(vh * vh), 1e-30))
    vp = jnp.cross(_k(vh.dtype), vh)
    return vh, vp


def choose_side(x_cg0, v_d):
    """Section II-C: +1 or -1, the locus nearest x_cg at t = 0.

    Ties (|lateral offset| < 1 mm, which absorbs float32 round-off of a centred flock) -> +1.
    """
    _, vp = unit_axes(v_d)
    return jnp.where(jnp.dot(x_cg0, vp) >= -1e-3, 1.0, -1.0).astype(vp.dtype)


def x_div(side, R_div, v_d, h):
    """The target point on the chosen locus at altitude h (m): (3,)."""
    _, vp = unit_axes(v_d)
    return side * R_div * vp + h * _k(vp.dtype)


def r_dc(x_cg, side, R_div, v_d):
    """Eq. (15): r_dc = x_div - x_cg, with x_div at the flock's altitude (horizontal vector)."""
    return x_div(side, R_div, v_d, x_cg[2]) - x_cg


def q_k(x_cg, v_cg, side, R_div, v_d):
    """q_k = k . (r_dc x v_cg) (eq. 15-16), m^2/s."""
    return jnp.cross(r_dc(x_cg, side, R_div, v_d), v_cg)[2]


def sigma0(x_cg0, side, R_div, v_d):
    """sign(k . (v_d x r_dc)) at t = 0 (the paper's WLOG sign; equals ``side`` in practice)."""
    r = r_dc(x_cg0, side, R_div, v_d)
    s = jnp.cross(jnp.asarray(v_d, r.dtype), r)[2]
    return jnp.where(s >= 0.0, 1.0, -1.0).astype(r.dtype)


def lateral_to_line(x_cg, side, R_div, v_d):
    """Signed lateral distance (m) from the CG to the line through x_div parallel to v_d,
    positive while the CG has not yet reached it (Alg. 1 line 3: k.(v_d x r_dc) / |v_d| * side)."""
    _, vp = unit_axes(v_d)
    return side * (side * R_div - jnp.dot(x_cg, vp))


def F_p(x_p, x, mask, k_p, R_fear, n=None, assume_closing=True, v=None, v_p=None):
    """Eq. (14): F_p = (k_p / n) sum_{i in N_p} H(r_pi), r_pi = x_i - x_p, N_p: ||r_pi|| < R_fear.

    Args:
      x_p: (3,) pursuer position (m); x: (n_max, 3) bird positions; mask: (n_max,) bool.
      k_p, R_fear: FlockParams gains (per-bird k_p; the CG feels the average, hence 1/n).
      assume_closing: True evaluates H as if every bird in N_p were closing on the pursuer
        (r.rdot < 0), which is how Alg. 2 rates a candidate waypoint it has not reached yet;
        False applies eq. (5)'s closing condition with velocities ``v`` (n_max, 3), ``v_p`` (3,).
    Returns:
      (3,) m/s^2.
    """
    r = x - x_p[None, :]
    d2 = jnp.sum(r * r, axis=-1)
    on = mask & (d2 < R_fear * R_fear)
    if not assume_closing:
        on = on & (jnp.sum(r * (v - v_p[None, :]), axis=-1) < 0.0)
    inv = jax.lax.rsqrt(jnp.where(on, jnp.maximum(d2, 1e-6), 1.0))
    w = jnp.where(on, inv * inv * inv, 0.0)
    if n is None:
        n = jnp.maximum(jnp.sum(mask), 1)
    return k_p / n * jnp.sum(w[:, None] * r, axis=0)


def rho(x_p, x, mask, x_cg, side, R_div, v_d, k_g, k_p, R_fear, n=None):
    """Eq. (17) with f = 0: rho = k . (r_dc x (k_g v_d + F_p(x_p))), m^2/s^2 (unsigned).

    F_p is evaluated as if the pursuer arrives at x_p closing on the flock (see ``F_p``).
    Vectorised over leading axes of ``x_p`` ((S, 3) -> (S,)).
    """
    rd = r_dc(x_cg, side, R_div, v_d)
    fp = jnp.vectorize(lambda xp: F_p(xp, x, mask, k_p, R_fear, n), signature="(3)->(3)")(x_p)
    g = jnp.broadcast_to(k_g * jnp.asarray(v_d, fp.dtype), fp.shape) + fp
    return rd[0] * g[..., 1] - rd[1] * g[..., 0]


@jax.jit
def _push_on_points(pts, x, mask, k_p, R_fear, R_min):
    """|F_p| at each of pts (S, 3), 0 where the point is outside X_p (eq. 13)."""
    d2 = jnp.sum((pts[:, None, :] - x[None, :, :]) ** 2, axis=-1)
    dmin2 = jnp.min(jnp.where(mask[None, :], d2, jnp.inf), axis=-1)
    inside = (dmin2 >= R_min * R_min) & (dmin2 <= R_fear * R_fear)
    f = jax.vmap(lambda q: F_p(q, x, mask, k_p, R_fear))(pts)
    return jnp.where(inside, jnp.sqrt(jnp.sum(f * f, axis=-1)), 0.0)


def push_bound(x, mask, k_p, R_fear, R_min, h: float = 0.05, chunk: int = 1 << 15):
    """rho_F of eq. (18) for one flock: the largest ||F_p|| (eq. 14, every bird within R_fear
    counted as closing, as Alg. 2 rates a waypoint) over the permissible set X_p of eq. (13).

    The search is a grid of spacing ``h`` (m) over the horizontal plane at the flock's mean
    altitude (where Alg. 2 samples, ``HerdConfig.sample_3d=False``), over the birds' bounding
    box grown by R_fear; the grid's error in rho_F is O(h / R_min). Host-side (NumPy in and out).

    Args:
      x: (n, 3) bird positions, m; mask: (n,) bool or None.
      k_p, R_fear: FlockParams gains; R_min: inner radius of X_p, m (< R_fear).
    Returns:
      (rho_F in m/s^2, the arg-max pursuer position (3,)). rho_F = 0 when X_p is empty.
    """
    x = np.asarray(x, float)
    mask = np.ones(len(x), bool) if mask is None else np.asarray(mask, bool)
    if not mask.any():
        raise ValueError("push_bound needs at least one bird")
    if not (0 < R_min < R_fear):
        raise ValueError(f"need 0 < R_min < R_fear, got R_min={R_min}, R_fear={R_fear}")
    xs = x[mask]
    lo = xs[:, :2].min(0) - R_fear
    hi = xs[:, :2].max(0) + R_fear
    gx = np.arange(lo[0], hi[0] + h, h)
    gy = np.arange(lo[1], hi[1] + h, h)
    X, Y = np.meshgrid(gx, gy, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), np.full(X.size, xs[:, 2].mean())], axis=1)
    n_pad = -len(pts) % chunk
    pts_p = np.concatenate([pts, np.repeat(pts[:1], n_pad, axis=0)]) if n_pad else pts
    dt = jnp.asarray(x).dtype
    xj, mj = jnp.asarray(x, dt), jnp.asarray(mask)
    best, arg = 0.0, pts[0]
    for s in range(0, len(pts_p), chunk):
        v = np.asarray(_push_on_points(jnp.asarray(pts_p[s:s + chunk], dt), xj, mj,
                                       jnp.asarray(k_p, dt), jnp.asarray(R_fear, dt),
                                       jnp.asarray(R_min, dt)))
        i = int(np.argmax(v))
        if v[i] > best:
            best, arg = float(v[i]), pts_p[s + i]
    return best, np.asarray(arg, float)
