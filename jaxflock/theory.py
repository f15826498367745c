"""Closed-form results of the paper: approach bounds (Section IV) and herding distances (Section VI).

Every function is a pure ``jax.numpy`` expression: it accepts Python floats, NumPy or JAX arrays
(broadcasting elementwise), and can be ``jit``-ed, ``vmap``-ed and differentiated. Concrete
(non-traced) arguments are validated and an invalid one raises ``ParameterError`` (a
``ValueError``) naming it; traced arguments cannot be checked, and an invalid value then gives NaN
rather than a silent wrong number (``c`` outside (0, 1), a negative gain, ...).

Summary (symbols as in the paper; units m, s, m/s):

* eq. (11) ``r_min_dense``: ``sqrt(c^2 k_p / ((1 - c^3) k_s R_safe))``, the pursuer distance at
  which the evasion force ``k_p / r^2`` on a boundary bird balances the repulsion
  ``k_s |c R_safe (1 - 1/c^3)|`` of a neighbour pushed to ``c R_safe`` (Fig. 4).
* eq. (12) ``r_min_sparse``: ``(k_p / (2 k_s (1 - R_safe^3 / R_com^3)))^(1/3)``, the distance at
  which a pursuer on the perpendicular bisector of a lone edge stretches it to ``R_com`` (Fig. 5).
* eq. (13) ``R_min``: ``max(R_agg, eq. 11 or eq. 12)``, the inner radius of the permissible set.
* eq. (18) ``dpmin_eq18``: ``R_div / tan(theta_max)``, ``theta_max = asin(rho_F / (k_g ||v_d||))``.
* below eq. (19) ``v_par_norm``, ``theta_from_force``: ``||v_d^par|| = sqrt(||v_d||^2 +
  ||F_p||^2 / k_g^2)``, ``theta = acos(||v_d|| / ||v_d^par||)`` (= ``atan(||F_p|| / (k_g ||v_d||))``).
* eq. (20), Theorem 2 ``dpmin_theorem2``: ``R_div cot(theta) (1 + tau_f / tau_e)``.

Two remarks that the docs (docs/theory.md) expand on: eq. (18) uses ``asin`` (the force cancels
the component of ``k_g v_d`` normal to ``r_dc``), eq. (20) uses the ``theta`` of a force normal to
``v_d`` (an ``atan``), so for the same force magnitude ``theta <= theta_max`` and the paper's
"we recover (18)" holds only after substituting ``theta = theta_max``. And when
``rho_F >= k_g ||v_d||`` the cone of eq. (18) closes (``theta_max = pi/2``): the pursuer can turn
the flock from any distance and ``dpmin_eq18`` returns 0 (asin's argument is clipped to 1).
"""
from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import paper
from jaxflock.params import FlockParams, ParameterError

__all__ = [
    "r_min_dense",
    "r_min_sparse",
    "R_min",
    "ApproachBounds",
    "approach_bounds",
    "theta_max",
    "dpmin_eq18",
    "v_par_norm",
    "theta_from_force",
    "dpmin_theorem2",
    "PAPER_R_MIN_DENSE",
    "PAPER_R_MIN_SPARSE",
]

#: The paper's own values for Table I (Section VIII): eq. (11) with c = 0.5 and eq. (12).
PAPER_R_MIN_DENSE = paper.EQ11_R_MIN_DENSE_M
PAPER_R_MIN_SPARSE = paper.EQ12_R_MIN_SPARSE_M


def _concrete(value) -> np.ndarray | None:
    """The value as a NumPy array, or None if it is traced (cannot be checked)."""
    leaves = jax.tree_util.tree_leaves(value)
    if any(isinstance(leaf, jax.core.Tracer) for leaf in leaves):
        return None
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:  # strings, None, ...
        raise ParameterError(f"expected a number, got {value!r}") from exc


def _check(name: str, value, ok, requirement: str) -> None:
    """Raise ParameterError if a concrete ``value`` fails ``ok`` (elementwise) or is not finite."""
    arr = _concrete(value)
    if arr is None:
        return
    if not np.all(np.isfinite(arr)):
        raise ParameterError(f"{name} must be finite, got {arr.tolist()}")
    if not np.all(ok(arr)):
        raise ParameterError(f"{name} must be {requirement}, got {arr.tolist()}")


def _positive(name, value):
    _check(name, value, lambda a: a > 0, "> 0")


def _nonnegative(name, value):
    _check(name, value, lambda a: a >= 0, ">= 0")


def _nan_unless(ok, value):
    """``value`` where ``ok`` holds, NaN elsewhere (the traced-input guard)."""
    return jnp.where(ok, value, jnp.nan)


def r_min_dense(k_p, k_s, R_safe, c=0.5):
    """Eq. (11): minimum pursuer-bird distance in a dense flock (m).

    Balances the evasion force ``k_p / r^2`` pushing bird 1 towards its neighbour 2 against the
    repulsion of 2 when the pair is at ``c R_safe`` (Fig. 4):
    ``k_p / r^2 = k_s |c R_safe (1 - 1/c^3)|``, so ``r = sqrt(c^2 k_p / ((1 - c^3) k_s R_safe))``.

    Args:
      k_p: evasion gain, m^3/s^2 (>= 0).
      k_s: separation/cohesion gain, 1/s^2 (> 0).
      R_safe: equilibrium spacing, m (> 0).
      c: least permissible spacing as a fraction of R_safe, in (0, 1).

    Returns:
      The distance in m (array of the broadcast shape).
    """
    _nonnegative("k_p", k_p)
    _positive("k_s", k_s)
    _positive("R_safe", R_safe)
    _check("c", c, lambda a: (a > 0) & (a < 1), "in (0, 1) (a fraction of R_safe)")
    k_p, k_s, R_safe, c = (jnp.asarray(a) for a in (k_p, k_s, R_safe, c))
    ok = (c > 0) & (c < 1) & (k_s > 0) & (R_safe > 0) & (k_p >= 0)
    c_safe = jnp.where(ok, c, 0.5)
    den = jnp.where(ok, (1.0 - c_safe**3) * k_s * R_safe, 1.0)
    return _nan_unless(ok, jnp.sqrt(c_safe**2 * jnp.where(ok, k_p, 0.0) / den))


def r_min_sparse(k_p, k_s, R_safe, R_com):
    """Eq. (12): minimum pursuer-bird distance that keeps a lone edge within R_com (m).

    The pursuer sits on the perpendicular bisector of an edge (Fig. 5); the component of the
    evasion force along the edge, ``(k_p / r^2) (R_com / (2 r))``, balances the cohesion
    ``k_s (1 - R_safe^3 / R_com^3) R_com`` of the edge stretched to R_com:
    ``r = (k_p / (2 k_s (1 - R_safe^3 / R_com^3)))^(1/3)``.

    Args:
      k_p: evasion gain, m^3/s^2 (>= 0).
      k_s: gain, 1/s^2 (> 0).
      R_safe, R_com: spacing and communication radius, m, with 0 < R_safe < R_com.

    Returns:
      The distance in m.
    """
    _nonnegative("k_p", k_p)
    _positive("k_s", k_s)
    _positive("R_safe", R_safe)
    _check("R_com", jnp.asarray(R_com) - jnp.asarray(R_safe), lambda a: a > 0,
           "> R_safe (R_com - R_safe > 0)")
    k_p, k_s, R_safe, R_com = (jnp.asarray(a) for a in (k_p, k_s, R_safe, R_com))
    ok = (k_s > 0) & (R_safe > 0) & (R_com > R_safe) & (k_p >= 0)
    q = jnp.where(ok, 1.0 - (R_safe / jnp.where(ok, R_com, 1.0)) ** 3, 1.0)
    return _nan_unless(ok, jnp.cbrt(jnp.where(ok, k_p, 0.0) / (2.0 * jnp.where(ok, k_s, 1.0) * q)))


def R_min(R_agg, r_min):
    """Eq. (13): inner radius of the permissible pursuer set, ``max(R_agg, r_min)`` (m).

    Args:
      R_agg: aggressive-manoeuvre radius, m (> 0).
      r_min: eq. (11) or eq. (12), m.
    """
    _positive("R_agg", R_agg)
    return jnp.maximum(jnp.asarray(R_agg), jnp.asarray(r_min))


class ApproachBounds(NamedTuple):
    """Eqs. (11)-(13) for one FlockParams (each a scalar array, m)."""

    r_min_dense: Any
    r_min_sparse: Any
    R_min_dense: Any
    R_min_sparse: Any


def approach_bounds(p: FlockParams, c=0.5) -> ApproachBounds:
    """Eqs. (11), (12) and (13) for a FlockParams; differentiable in ``p`` and ``c``.

    Example: ``approach_bounds(FlockParams.paper(), 0.5)`` gives 5.345 m, 6.379 m, and the same
    two values for eq. (13) (both exceed R_agg = 5 m); the paper prints 5.34 m and 6.4 m.
    """
    dense = r_min_dense(p.k_p, p.k_s, p.R_safe, c)
    sparse = r_min_sparse(p.k_p, p.k_s, p.R_safe, p.R_com)
    return ApproachBounds(dense, sparse, R_min(p.R_agg, dense), R_min(p.R_agg, sparse))


def theta_max(rho_F, k_g, v_d_norm):
    """Eq. (18): half-angle of the cone outside which herding must start (rad).

    ``theta_max = asin(rho_F / (k_g ||v_d||))``. If ``rho_F >= k_g ||v_d||`` the argument is
    clipped to 1 (``theta_max = pi / 2``): the pursuer can then cancel the whole normal
    component of ``k_g v_d`` and the cone closes.

    Args:
      rho_F: upper bound on ||F_p||, m/s^2 (>= 0).
      k_g: gain, 1/s (> 0).
      v_d_norm: ||v_d||, m/s (> 0).
    """
    _nonnegative("rho_F", rho_F)
    _positive("k_g", k_g)
    _positive("v_d_norm", v_d_norm)
    rho_F, k_g, v_d_norm = (jnp.asarray(a) for a in (rho_F, k_g, v_d_norm))
    ok = (rho_F >= 0) & (k_g > 0) & (v_d_norm > 0)
    ratio = jnp.where(ok, rho_F / jnp.where(ok, k_g * v_d_norm, 1.0), 0.0)
    return _nan_unless(ok, jnp.arcsin(jnp.clip(ratio, 0.0, 1.0)))


def _cot(theta):
    """cot(theta) with cot(0) = inf and cot(pi/2) = 0 exactly enough (cos/sin)."""
    return jnp.cos(theta) / jnp.sin(theta)


def dpmin_eq18(R_div, rho_F, k_g, v_d_norm):
    """Eq. (18): least start distance ``D_p,min = R_div / tan(theta_max)`` (m).

    Args:
      R_div: lateral distance of the herding target, R_PZ + s, m (> 0).
      rho_F, k_g, v_d_norm: see ``theta_max``. ``rho_F = 0`` gives inf (no force, no herding).

    Returns:
      D_p,min in m (0 when the cone closes, ``rho_F >= k_g ||v_d||``).
    """
    _positive("R_div", R_div)
    th = theta_max(rho_F, k_g, v_d_norm)
    return jnp.asarray(R_div) * jnp.maximum(_cot(th), 0.0)


def v_par_norm(v_d_norm, F_p_norm, k_g):
    """Below eq. (19): ``||v_d^par|| = sqrt(||v_d||^2 + ||F_p||^2 / k_g^2)`` (m/s).

    The speed the flock's CG settles to while the pursuer pushes with an average force F_p
    normal to v_d (Fig. 9).

    Args:
      v_d_norm: ||v_d||, m/s (>= 0).
      F_p_norm: ||F_p||, m/s^2 (>= 0).
      k_g: gain, 1/s (> 0).
    """
    _nonnegative("v_d_norm", v_d_norm)
    _nonnegative("F_p_norm", F_p_norm)
    _positive("k_g", k_g)
    v_d_norm, F_p_norm, k_g = (jnp.asarray(a) for a in (v_d_norm, F_p_norm, k_g))
    ok = (v_d_norm >= 0) & (F_p_norm >= 0) & (k_g > 0)
    f = F_p_norm / jnp.where(ok, k_g, 1.0)
    return _nan_unless(ok, jnp.sqrt(v_d_norm**2 + f**2))


def theta_from_force(v_d_norm, F_p_norm, k_g):
    """Below eq. (19): ``theta = acos(||v_d|| / ||v_d^par||)`` (rad), the deflection of the CG
    velocity during an engagement with a force normal to v_d; computed as the equivalent
    ``atan2(||F_p|| / k_g, ||v_d||)`` (accurate at small angles, finite gradient).

    Args:
      v_d_norm: ||v_d||, m/s (> 0).
      F_p_norm: ||F_p||, m/s^2 (>= 0).
      k_g: gain, 1/s (> 0).
    """
    _positive("v_d_norm", v_d_norm)
    _nonnegative("F_p_norm", F_p_norm)
    _positive("k_g", k_g)
    v_d_norm, F_p_norm, k_g = (jnp.asarray(a) for a in (v_d_norm, F_p_norm, k_g))
    ok = (v_d_norm > 0) & (F_p_norm >= 0) & (k_g > 0)
    return _nan_unless(ok, jnp.arctan2(F_p_norm / jnp.where(ok, k_g, 1.0), v_d_norm))


def dpmin_theorem2(R_div, theta, tau_e, tau_f):
    """Eq. (20), Theorem 2: ``D_p,min = R_div cot(theta) (1 + tau_f / tau_e)`` (m).

    Pulsed engagement, eq. (19): for ``tau_e`` the CG moves at angle ``theta`` to v_d with speed
    ``||v_d^par||``, then for ``tau_f`` (flying between waypoints) straight along v_d; switching is
    assumed instantaneous (which can make it conservative when tau_f is short against 1/k_g).

    Args:
      R_div: lateral distance of the herding target, m (> 0).
      theta: deflection angle during engagement, rad, in (0, pi/2].
      tau_e: engagement duration, s (> 0).
      tau_f: flight time between waypoints, s (>= 0).
    """
    _positive("R_div", R_div)
    _check("theta", theta, lambda a: (a > 0) & (a <= np.pi / 2), "in (0, pi/2] rad")
    _positive("tau_e", tau_e)
    _nonnegative("tau_f", tau_f)
    R_div, theta, tau_e, tau_f = (jnp.asarray(a) for a in (R_div, theta, tau_e, tau_f))
    ok = (R_div > 0) & (theta > 0) & (theta <= jnp.pi / 2) & (tau_e > 0) & (tau_f >= 0)
    th = jnp.where(ok, theta, 1.0)
    value = R_div * jnp.maximum(_cot(th), 0.0) * (1.0 + tau_f / jnp.where(ok, tau_e, 1.0))
    return _nan_unless(ok, value)
