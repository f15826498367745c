"""The co-moving dynamics of eq. (7), its Jacobian G of eq. (9) (by ``jax.jacfwd`` and in closed
form, eq. 10) and the rigid modes of Lemma 1 (Section III, step 2 of ``jaxflock.stability``)."""
from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock.dynamics import acceleration_T, neighbour_matrix_T
from jaxflock.integrate import as_dtype
from jaxflock.params import FlockParams, ParameterError

__all__ = ["comoving_rhs", "comoving_force", "jacobian", "split_jacobian",
           "closed_form_jacobian", "rigid_modes", "ZERO_RTOL", "RESIDUAL_RTOL"]


def _float64(fn):
    """Run ``fn`` with float64 enabled: counting zero eigenvalues needs it (a float32 Jacobian
    carries 1e-7 relative noise, the size of the slowest shape modes)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        with jax.enable_x64(True):
            return fn(*args, **kwargs)

    return wrapper

#: Relative tolerance for "zero": |lambda| <= ZERO_RTOL * max |lambda| (see ``analyse``).
ZERO_RTOL = 1e-8
#: Equilibrium accepted when max |force| <= RESIDUAL_RTOL * k_s * R_safe.
RESIDUAL_RTOL = 1e-10


# ---------------------------------------------------------------------------------------------
# Co-moving dynamics (eq. 7) and its Jacobian (eq. 9)
# ---------------------------------------------------------------------------------------------
def _comoving_params(p: FlockParams) -> FlockParams:
    # In the frame moving with v_d (x~ = x - v_d t, v~ = v - v_d), eq. (4) without a pursuer is
    # eq. (4) with v_d = 0: the alignment term only sees velocity differences.
    v_d = jnp.asarray(p.v_d)
    return p.replace(v_d=jnp.zeros_like(v_d))


def comoving_rhs(z, p: FlockParams, graph: str = "undirected"):
    """Eq. (7): d/dt [x~; v~] for the 6n state ``z`` in component-major order.

    Args:
      z: (6n,) ``[x~ (3n); v~ (3n)]``, x~ ordered (x_11..x_n1, x_12..x_n2, x_13..x_n3), m and m/s.
      p: FlockParams (v_d is irrelevant: the frame moves with it).
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"``.

    Returns:
      (6n,) ``[v~; a~]``.
    """
    n = z.shape[0] // 6
    xT = z[: 3 * n].reshape(3, n)
    vT = z[3 * n:].reshape(3, n)
    a = acceleration_T(xT, vT, None, None, _comoving_params(p), None, graph)
    return jnp.concatenate([vT.reshape(-1), a.reshape(-1)])


def comoving_force(xflat, p: FlockParams, graph: str = "undirected"):
    """The stiffness term of eq. (7) at v~ = 0, ``-k_s (I_3 (x) D_c Q B_c^T) x~``: (3n,) -> (3n,)
    in m/s^2. Its zeros are the equilibria x~0."""
    n = xflat.shape[0] // 3
    xT = xflat.reshape(3, n)
    return acceleration_T(xT, jnp.zeros_like(xT), None, None, _comoving_params(p), None,
                          graph).reshape(-1)


def _shape_force(xflat, p, graph):
    # The force less its bird average. An undirected graph's forces sum to zero (action =
    # reaction), so this is the force itself; a directed graph can settle with every bird feeling
    # the same net force k_g w: the rigid shape then drifts at w relative to v_d (see
    # ``Equilibrium.drift``), a steady state of eq. (7) up to a uniform translation.
    fT = comoving_force(xflat, p, graph).reshape(3, -1)
    return (fT - jnp.mean(fT, axis=1, keepdims=True)).reshape(-1)


@functools.partial(jax.jit, static_argnames=("graph",))
def _evaluate_jit(xflat, p, graph):
    # One compiled program per (n, graph) for everything the search and the analysis need:
    # compile time, not arithmetic, dominates at these sizes.
    n = xflat.shape[0] // 3
    r = _shape_force(xflat, p, graph)
    K = jax.jacfwd(_shape_force)(xflat, p, graph)
    mean = jnp.mean(comoving_force(xflat, p, graph).reshape(3, n), axis=1)
    G = jax.jacfwd(comoving_rhs)(jnp.concatenate([xflat, jnp.zeros_like(xflat)]), p, graph)
    adj, d2 = neighbour_matrix_T(xflat.reshape(3, n), p, None, graph)
    return dict(force=r, K=K, mean_force=mean, G=G, adj=adj, d2=d2)


@functools.partial(jax.jit, static_argnames=("graph",))
def _force_jit(xflat, p, graph):
    return _shape_force(xflat, p, graph)


def _force(xflat, p, graph) -> np.ndarray:
    return np.asarray(_force_jit(jnp.asarray(xflat), as_dtype(p, jnp.float64), graph), float)


def _evaluate(x_or_flat, p, graph) -> dict:
    xflat = np.asarray(x_or_flat, float)
    if xflat.ndim == 2:
        xflat = _flat(xflat)
    out = _evaluate_jit(jnp.asarray(xflat), as_dtype(p, jnp.float64), graph)
    return {k: np.asarray(v) for k, v in out.items()}


def _flat(x) -> np.ndarray:
    """(n, 3) -> (3n,) component-major."""
    return np.ascontiguousarray(np.asarray(x, float).T).reshape(-1)


def _unflat(xflat) -> np.ndarray:
    return np.asarray(xflat, float).reshape(3, -1).T.copy()


@_float64
def jacobian(x, p: FlockParams, graph: str = "undirected") -> np.ndarray:
    """G of eq. (9) by ``jax.jacfwd`` of eq. (7) at ``[x~0, 0]``.

    Args:
      x: (n, 3) equilibrium positions x~0, m.
      p: FlockParams.
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"`` (the neighbour sets are piecewise
        constant in x, so autodiff differentiates with the graph frozen, as eq. 9 does).

    Returns:
      (6n, 6n) float NumPy array ``[[0, I], [-k_s A, -B]]``.
    """
    return np.asarray(_evaluate(np.asarray(x, float), p, graph)["G"], dtype=float)


def split_jacobian(G: np.ndarray, k_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of eq. (9)-(10) from G: ``A = -G_vx / k_s`` and ``B = -G_vv``."""
    m = G.shape[0] // 2
    return -G[m:, :m] / float(k_s), -G[m:, m:]


@_float64
def closed_form_jacobian(x, p: FlockParams, graph: str = "undirected",
                         form: str = "full") -> np.ndarray:
    """G of eq. (9) by hand (NumPy), with the edges of the graph at ``x`` frozen.

    For an edge j in J_i with e = x_j - x_i, the stiffness term of eq. (4) is ``k_s Q(e) e`` with
    ``Q(e) = 1 - R_safe^3 / ||e||^3``; its differential is
    ``k_s [Q(e) I + 3 R_safe^3 e e^T / ||e||^5] de`` (``dQ = 3 R_safe^3 e^T de / ||e||^5``).

    Args:
      x: (n, 3) positions, m.
      p: FlockParams.
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"``.
      form: ``"full"`` (the linearisation above, any equilibrium) or ``"eq10"`` (the paper's
        eq. 10: ``(3 / R_safe^2) e e^T`` only, exact when every edge has ||e|| = R_safe, i.e.
        Q(e0) = 0; elsewhere it drops the pre-stress term ``Q(e0) de``).

    Returns:
      (6n, 6n) array.
    """
    if form not in ("full", "eq10"):
        raise ParameterError(f"form must be 'full' or 'eq10', got {form!r}")
    x = np.asarray(x, float)
    n = x.shape[0]
    adj = np.asarray(_evaluate(x, p, graph)["adj"], bool)
    k_s, k_a, k_g, R = (float(p.k_s), float(p.k_a), float(p.k_g), float(p.R_safe))
    K = np.zeros((3, n, 3, n))  # d a_i[c] / d x_j[c'] as K[c, i, c', j]
    L = np.zeros((n, n))
    for i in range(n):
        for j in np.flatnonzero(adj[i]):
            e = x[j] - x[i]
            d = np.linalg.norm(e)
            if form == "eq10":
                M = 3.0 / R**2 * np.outer(e, e)
            else:
                M = (1.0 - R**3 / d**3) * np.eye(3) + 3.0 * R**3 / d**5 * np.outer(e, e)
            K[:, i, :, j] += k_s * M
            K[:, i, :, i] -= k_s * M
            L[i, j] -= 1.0
            L[i, i] += 1.0
    B = np.kron(np.eye(3), k_a * L) + k_g * np.eye(3 * n)
    G = np.zeros((6 * n, 6 * n))
    G[: 3 * n, 3 * n:] = np.eye(3 * n)
    G[3 * n:, : 3 * n] = K.reshape(3 * n, 3 * n)
    G[3 * n:, 3 * n:] = -B
    return G


def rigid_modes(x) -> np.ndarray:
    """Basis of N_u (Lemma 1): three translations and three rotations ``J_k x~0``, as (3n, 6)
    columns in component-major order, rotations about the centroid. A collinear flock's
    rotation about its own axis is the zero vector (rank 5)."""
    x = np.asarray(x, float)
    n = x.shape[0]
    xc = x - x.mean(0)
    cols = []
    for c in range(3):
        t = np.zeros((n, 3))
        t[:, c] = 1.0
        cols.append(_flat(t))
    for c in range(3):
        w = np.zeros(3)
        w[c] = 1.0
        cols.append(_flat(np.cross(w[None, :], xc)))
    return np.stack(cols, axis=1)

