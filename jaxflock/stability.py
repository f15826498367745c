"""A stability certificate for flock equilibria (Section III): equilibrium, Jacobian, spectrum.

Steps, each a function of its own:

1. ``initial_flock`` builds a start shape (3-D lattice patch, planar hexagonal patch, line, or two
   separated clusters); ``find_equilibrium`` relaxes it with the project's own integrator
   (``flock_rollout`` as in ``flocks.relax``, eq. 4 with no pursuer), then polishes the result by Newton's method on the
   co-moving force of eq. (7) until the residual is at rounding level, and kicks it off any
   unstable equilibrium it lands on (a saddle) and repeats. Planar starts stay planar.
2. ``jacobian`` is ``jax.jacfwd`` of the co-moving dynamics (eq. 7) on the 6n state
   ``[x~, v~]`` in the paper's component-major order (all x_1 components, then x_2, then x_3:
   exactly the project's birds-last ``(3, n)`` layout flattened), i.e. G of eq. (9).
   ``closed_form_jacobian`` is the hand linearisation: eq. (10) where every edge sits at R_safe,
   and the full one (with the pre-stress term ``Q(e0) de``) elsewhere.
3. ``analyse`` reads G's spectrum: zero eigenvalues counted with a tolerance scaled to the
   spectrum, Assumption 1 (A has exactly six zero eigenvalues, its null space the rigid motions
   N_u of Lemma 1), Assumption 2 (nonpositive real parts, a semisimple zero eigenvalue, a null
   space ``[n; 0]`` with ``n`` in N(A)), the CG modes (eigenvalue -k_g, three times) and the
   slowest internal decay rate against k_g (the time-scale separation of Section III-C). For a
   planar equilibrium G splits into in-plane and out-of-plane blocks, reported apart.

Everything after the relaxation runs in NumPy float64 on small matrices (6n x 6n); call it with
``jax_enable_x64`` on (the CLI does) for a meaningful zero count. docs/theory.md has the
derivations and the findings for Table I.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import flocks
from jaxflock.integrate import as_dtype, flock_rollout
from jaxflock.dynamics import acceleration_T, neighbour_matrix_T
from jaxflock.params import FlockParams, ParameterError, parse_graph

__all__ = [
    "SHAPES",
    "initial_flock",
    "comoving_rhs",
    "comoving_force",
    "jacobian",
    "split_jacobian",
    "closed_form_jacobian",
    "rigid_modes",
    "Equilibrium",
    "find_equilibrium",
    "StabilityReport",
    "analyse",
    "certify",
    "plot_spectrum",
]

SHAPES = ("3d", "dense", "linear", "split")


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
# Start shapes
# ---------------------------------------------------------------------------------------------
def _fcc_patch(n: int, spacing: float) -> np.ndarray:
    """The n points of a face-centred-cubic lattice (nearest spacing ``spacing``) closest to a
    point slightly off the origin (a deterministic, compact 3-D patch), centred."""
    k = int(np.ceil(n ** (1.0 / 3.0))) + 2
    r = np.arange(-k, k + 1)
    grid = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    pts = grid[(grid.sum(1) % 2) == 0] * (spacing / np.sqrt(2.0))
    d = np.linalg.norm(pts - 1e-3 * np.array([1.0, 2.0, 3.0]), axis=1)
    pts = pts[np.argsort(d, kind="stable")[:n]].astype(float)
    return pts - pts.mean(0)


def initial_flock(shape: str, n: int, p: FlockParams, seed: int = 0) -> np.ndarray:
    """A start configuration (n, 3) in m, centred on the origin.

    Args:
      shape: ``"3d"`` (fcc patch, spacing R_safe, 3-D noise 0.06 R_safe), ``"dense"`` (planar
        hexagonal patch of ``flocks.dense``, in-plane noise 0.1 R_safe), ``"linear"``
        (``flocks.linear`` with spacing 8 m as in Fig. 18, in-plane noise 0.1 R_safe) or
        ``"split"`` (two 3-D patches of n//2 and n - n//2 birds, 3 R_com apart: disconnected).
      n: number of birds (>= 2).
      p: FlockParams (R_safe, R_com).
      seed: seed of the noise.
    """
    if shape not in SHAPES:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    n = int(n)
    if n < 2:
        raise ParameterError(f"n must be >= 2 birds for a stability analysis, got {n}")
    R_safe = float(p.R_safe)
    rng = np.random.default_rng(seed)
    if shape == "3d":
        return _fcc_patch(n, R_safe) + 0.06 * R_safe * rng.standard_normal((n, 3))
    if shape == "split":
        n1 = n // 2
        if n1 < 1:
            raise ParameterError("shape 'split' needs n >= 2")
        a = _fcc_patch(n1, R_safe)
        b = _fcc_patch(n - n1, R_safe)
        gap = np.array([0.0, 3.0 * float(p.R_com), 0.0])
        x = np.concatenate([a - gap / 2, b + gap / 2])
        x = x + 0.06 * R_safe * rng.standard_normal(x.shape)
        return x - x.mean(0)
    if shape == "dense":
        x, _ = flocks.dense(n, R_safe)
    else:
        x, _ = flocks.linear(n, 8.0)
    noise = 0.1 * R_safe * rng.standard_normal((n, 3))
    noise[:, 2] = 0.0
    x = np.asarray(x, float) + noise
    return x - x.mean(0)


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


# ---------------------------------------------------------------------------------------------
# Equilibrium search
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class Equilibrium:
    """An equilibrium x~0 of eq. (7).

    Attributes:
      x: (n, 3) positions, m, centroid at the origin.
      residual: max_i |force_i| after polishing, m/s^2 (0 at an exact equilibrium).
      residual_relax: the same straight after the (last) relaxation, m/s^2.
      converged: residual <= RESIDUAL_RTOL * k_s * R_safe.
      planar: all birds in one plane (to 1e-9 R_safe): the search kept it so.
      normal: (3,) unit normal of that plane (or of the best-fit plane).
      relax_time: total simulated relaxation time, s.
      newton_steps: Newton iterations in total.
      kicks: how often the search was kicked off an unstable equilibrium.
      drift: (3,) m/s, the uniform velocity of the shape relative to v_d, mean force / k_g
        (zero for an undirected graph; a directed one may settle drifting).
      motion: the rigid motion fitted to the velocities at the end of the last relaxation
        (``omega_rad_s``, ``cg_drift_m_s``, ``nonrigid_m_s``): all ~0 at a true equilibrium; a
        directed graph can settle rotating rigidly instead.
    """

    x: np.ndarray
    residual: float
    residual_relax: float
    converged: bool
    planar: bool
    normal: np.ndarray
    relax_time: float
    newton_steps: int
    kicks: int
    drift: np.ndarray
    motion: dict
    diverged: bool = False  # the relaxation blew up (dt too large): never converged


def _relaxation_diverged(x, R_com) -> bool:
    """True if relaxed positions are non-finite or some bird ended > 10 R_com from its nearest
    neighbour (the semi-implicit Euler relaxation was unstable at this dt)."""
    x = np.asarray(x, float)
    if not np.all(np.isfinite(x)):
        return True
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    np.fill_diagonal(d, np.inf)
    return bool(d.min(axis=1).max() > 10.0 * float(R_com))


def _plane(x, R_safe):
    xc = x - x.mean(0)
    _, s, vt = np.linalg.svd(xc, full_matrices=True)
    s = np.concatenate([s, np.zeros(3 - s.size)])
    planar = bool(s[2] <= 1e-9 * R_safe * np.sqrt(len(x)))
    collinear = bool(s[1] <= 1e-9 * R_safe * np.sqrt(len(x)))
    return planar, collinear, vt


def _polish(x, p, graph, normal, iters=60, cap=None):
    """Damped Newton on the co-moving force; saddle-free steps for a symmetric Jacobian
    (undirected graph: the force is minus the gradient of a pair potential), least squares
    otherwise; each step capped at ``cap`` m per coordinate and line-searched on ||force||."""
    cap = 0.1 * float(p.R_safe) if cap is None else cap
    xf = _flat(x)
    f = lambda y: _force(y, p, graph)  # noqa: E731
    r = f(xf)
    steps = 0
    target = RESIDUAL_RTOL * float(p.k_s) * float(p.R_safe)
    for _ in range(iters):
        if np.abs(r).max() <= 1e-3 * target:
            break
        K = _evaluate(xf, p, graph)["K"]
        candidates = []
        if np.allclose(K, K.T, rtol=0, atol=1e-10 * np.abs(K).max()):
            w, V = np.linalg.eigh(-0.5 * (K + K.T))  # Hessian of the pair potential
            cut = 1e-10 * np.abs(w).max()
            winv = np.where(np.abs(w) > cut, 1.0 / np.maximum(np.abs(w), cut), 0.0)
            candidates.append(V @ (winv * (V.T @ r)))
        candidates.append(np.linalg.lstsq(K, -r, rcond=1e-10)[0])
        norm0 = np.linalg.norm(r)
        accepted = False
        for step in candidates:
            if normal is not None:  # keep a planar flock planar
                n_b = x.shape[0]
                sT = step.reshape(3, n_b)
                sT = sT - np.outer(normal, normal @ sT)
                step = sT.reshape(-1)
            big = np.abs(step).max()
            if big > cap:
                step = step * (cap / big)
            a = 1.0
            while a > 1e-6:
                trial = xf + a * step
                r_trial = f(trial)
                if np.linalg.norm(r_trial) < norm0:
                    accepted = True
                    break
                a *= 0.5
            if accepted:
                xf, r = trial, r_trial
                steps += 1
                break
        if not accepted:
            break
    return _unflat(xf), float(np.abs(r).max()), steps


def _rigid_motion(x, v_rel) -> dict:
    """Fit v_rel_i = u + omega x (x_i - x_cg) to the co-moving velocities (m/s) at the end of a
    relaxation: a directed graph can settle into such a rigid motion instead of an equilibrium."""
    xc = x - x.mean(0)
    u = v_rel.mean(0)
    M = np.stack([_flat(np.cross(np.eye(3)[c][None, :], xc)) for c in range(3)], axis=1)
    w = np.linalg.lstsq(M, _flat(v_rel - u), rcond=None)[0]
    nonrigid = _flat(v_rel - u) - M @ w
    return dict(omega_rad_s=float(np.linalg.norm(w)), cg_drift_m_s=float(np.linalg.norm(u)),
                nonrigid_m_s=float(np.abs(nonrigid).max()))


@_float64
def find_equilibrium(x0, p: FlockParams, graph: str = "undirected", t_relax: float = 1000.0,
                     dt: float = 0.05, rounds: int = 3, max_kicks: int = 4) -> Equilibrium:
    """An equilibrium of eq. (7) near ``x0``, stable in the directions the start allows.

    Relaxes ``x0`` for ``t_relax`` s with ``integrate.flock_rollout`` (eq. 4, no pursuer, semi-
    implicit Euler at ``dt``, starting at v = v_d as ``flocks.relax`` does), polishes by damped Newton, and repeats the pair up to ``rounds`` times
    until the residual is at rounding level. If the result is unstable (an eigenvalue of G with
    positive real part; for a planar start only in-plane modes count, the plane is kept), the
    flock is kicked along the unstable mode by 0.1 R_safe and the search starts again (at most
    ``max_kicks`` times); what remains unstable is reported by ``analyse``.

    Args:
      x0: (n, 3) start positions, m.
      p: FlockParams.
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"``.
      t_relax, dt: relaxation time and step, s.
      rounds: relax-and-polish rounds per kick.
      max_kicks: kicks off unstable equilibria.

    Returns:
      Equilibrium.
    """
    parse_graph(graph)
    x = np.asarray(x0, float)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape[0] < 2:
        raise ParameterError(f"x0 must be (n, 3) with n >= 2, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ParameterError("x0 contains non-finite positions")
    R_safe = float(p.R_safe)
    planar0, _, vt = _plane(x, R_safe)
    normal = vt[2] if planar0 else None
    mask = np.ones(x.shape[0], bool)
    relax_time, newton, kicks, res_relax, res, motion = 0.0, 0, 0, np.inf, np.inf, {}
    diverged = False
    target = RESIDUAL_RTOL * float(p.k_s) * R_safe
    while True:
        for _ in range(rounds):
            v0 = np.broadcast_to(np.asarray(p.v_d, float), x.shape)
            xr, vr = flock_rollout(x, v0, p, steps=int(round(t_relax / dt)), dt=dt, mask=mask,
                                   graph=graph)
            xr = np.asarray(xr, float)
            xr = xr - xr.mean(0)
            motion = _rigid_motion(xr, np.asarray(vr, float) - np.asarray(p.v_d, float))
            relax_time += t_relax
            if _relaxation_diverged(xr, p.R_com):
                diverged = True
                break
            res_relax = float(np.abs(_evaluate(xr, p, graph)["force"]).max())
            x, res, k = _polish(xr, p, graph, normal)
            newton += k
            if res <= target:
                break
        x = x - x.mean(0)
        if kicks >= max_kicks or diverged:
            break
        G = jacobian(x, p, graph)
        ev, V = np.linalg.eig(G)
        scale = np.abs(ev).max()
        if normal is not None:  # only in-plane instabilities can be relaxed away in the plane
            m = x.shape[0]
            vx = V[: 3 * m].reshape(3, m, -1)
            out = np.linalg.norm(np.einsum("c,cnk->nk", normal, vx), axis=0)
            inplane = out < 1e-6 * np.linalg.norm(vx.reshape(3 * m, -1), axis=0)
            unstable = (ev.real > ZERO_RTOL * scale) & inplane
        else:
            unstable = ev.real > ZERO_RTOL * scale
        if not np.any(unstable):
            break
        k = int(np.argmax(np.where(unstable, ev.real, -np.inf)))
        dx = _unflat(np.real(V[: 3 * x.shape[0], k]))
        if normal is not None:
            dx = dx - np.outer(dx @ normal, normal)
        x = x + 0.1 * R_safe * dx / np.abs(dx).max()
        kicks += 1
    planar, _, vt = _plane(x, R_safe)
    drift = _evaluate(x, p, graph)["mean_force"] / float(p.k_g)
    return Equilibrium(x=x, residual=res, residual_relax=res_relax,
                       converged=bool(res <= target and not diverged),
                       planar=planar, normal=vt[2], relax_time=relax_time, newton_steps=newton,
                       kicks=kicks, drift=drift, motion=motion, diverged=diverged)


# ---------------------------------------------------------------------------------------------
# Spectral analysis
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass
class StabilityReport:
    """What ``analyse`` finds (see its docstring); ``as_dict()`` gives the CLI's JSON."""

    n: int
    graph: str
    k_g: float
    zero_eigenvalues: int
    max_real_nonzero: float
    slowest_rate: float
    assumption1: bool
    assumption2: bool
    zero_eigenvalues_A: int
    rigid_rank: int
    null_space_rigid: bool
    semisimple: bool
    null_space_form: bool
    stable: bool
    cg_modes: int
    modes_slower_than_k_g: int
    timescale_ratio: float
    timescale_separated: bool
    components: int
    strongly_connected: bool
    planar: bool
    collinear: bool
    zero_tol: float
    spectral_gap: float
    edges: int
    edges_compressed: int
    min_spacing: float
    max_spacing: float
    in_plane: dict | None
    out_of_plane: dict | None
    messages: list
    eigenvalues: np.ndarray
    equilibrium: Equilibrium | None = None

    def as_dict(self, spectrum: bool = False) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name not in ("eigenvalues", "equilibrium")}
        if self.equilibrium is not None:
            eq = self.equilibrium
            out.update(residual=eq.residual, residual_relax=eq.residual_relax,
                       converged=eq.converged, relax_time_s=eq.relax_time,
                       newton_steps=eq.newton_steps, kicks=eq.kicks,
                       drift_speed=float(np.linalg.norm(eq.drift)), steady_motion=eq.motion)
        if spectrum:
            out["eigenvalues"] = [[float(e.real), float(e.imag)] for e in self.eigenvalues]
        return out


def _components(adj: np.ndarray) -> tuple[int, bool]:
    from scipy.sparse.csgraph import connected_components

    weak, _ = connected_components(adj, directed=True, connection="weak")
    strong, _ = connected_components(adj, directed=True, connection="strong")
    return int(weak), bool(strong == 1)


def _nullity(M: np.ndarray, rtol: float) -> tuple[int, np.ndarray]:
    """Numerical nullity and a null-space basis (columns) of M by SVD."""
    _, s, vh = np.linalg.svd(M)
    tol = rtol * (s[0] if s.size and s[0] > 0 else 1.0)
    k = int(np.sum(s <= tol))
    return k, vh[M.shape[0] - k:].conj().T if k else np.zeros((M.shape[1], 0))


def _block_summary(G_block, tol):
    ev = np.linalg.eigvals(G_block)
    zero = np.abs(ev) <= tol
    nz = ev[~zero]
    return dict(
        zero_eigenvalues=int(zero.sum()),
        max_real_nonzero=float(nz.real.max()) if nz.size else float("nan"),
        unstable=int(np.sum(nz.real > tol)),
        slowest_rate=float((-nz.real).min()) if nz.size else float("nan"),
    )


@_float64
def analyse(x, p: FlockParams, graph: str = "undirected",
            equilibrium: Equilibrium | None = None) -> StabilityReport:
    """Spectral certificate of Section III at the equilibrium ``x``.

    Zero test: an eigenvalue is zero when ``|lambda| <= ZERO_RTOL * max |lambda(G)|`` (the
    rounding scale of a 6n x 6n eigenproblem is ~1e-15 of that; ``spectral_gap`` reports the
    least non-zero |lambda| over the tolerance, so a count that hinges on the tolerance shows).

    * Assumption 1: A (= -G_vx / k_s) has exactly six zero eigenvalues; ``null_space_rigid``:
      N(A) equals N_u (Lemma 1's rigid motions). A flock whose interaction graph has several
      components has six per component and fails, with a message.
    * Assumption 2: (1) every eigenvalue of G has real part <= tol; (2) the zero eigenvalue is
      semisimple (nullity(G^2) == nullity(G)); (3) N(G) = {[n; 0] : n in N(A)}.
    * Time-scale separation: the 6-dimensional CG subspace (translations of x~ and of v~) is
      invariant with eigenvalues 0 (x3) and -k_g (x3); the internal spectrum is G on the
      quotient. ``slowest_rate`` = least decay rate -Re(lambda) over its non-zero eigenvalues
      (1/s); ``timescale_ratio`` = slowest_rate / k_g, ``timescale_separated`` = ratio > 1 (the
      flock re-synchronises faster than its CG relaxes to v_d); ``modes_slower_than_k_g``
      counts the internal non-zero modes that decay slower than the CG.
    * A planar equilibrium: G is rotated to (in-plane 1, in-plane 2, normal) coordinates, where
      it is block diagonal; ``in_plane`` and ``out_of_plane`` summarise the two blocks.

    Args:
      x: (n, 3) equilibrium positions, m.
      p: FlockParams.
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"``.
      equilibrium: optional, attached to the report (its residual is reported).

    Returns:
      StabilityReport.
    """
    x = np.asarray(x, float)
    n = x.shape[0]
    k_s, k_g, R_safe = float(p.k_s), float(p.k_g), float(p.R_safe)
    ev_all = _evaluate(x, p, graph)
    G = np.asarray(ev_all["G"], float)
    A, B = split_jacobian(G, k_s)
    ev = np.linalg.eigvals(G)
    scale = float(np.abs(ev).max())
    tol = ZERO_RTOL * scale
    zero = np.abs(ev) <= tol
    nonzero = ev[~zero]
    messages: list[str] = []

    # graph facts
    adj = np.asarray(ev_all["adj"], bool)
    dist = np.sqrt(np.asarray(ev_all["d2"], float))
    components, strong = _components(adj)
    iu = np.triu_indices(n, 1)
    edges = int(adj.sum())
    compressed = int(np.sum(adj & (dist < R_safe)))

    # Assumption 1
    evA = np.linalg.eigvals(A)
    tolA = ZERO_RTOL * max(float(np.abs(evA).max()), 1e-300)
    zA = int(np.sum(np.abs(evA) <= tolA))
    U = rigid_modes(x)
    su = np.linalg.svd(U, compute_uv=False)
    rigid_rank = int(np.sum(su > 1e-9 * su[0]))
    nullA, NA = _nullity(A, ZERO_RTOL)
    Uq = np.linalg.svd(U, full_matrices=False)[0][:, :rigid_rank]  # orthonormal basis of N_u
    resid = NA - Uq @ (Uq.T @ NA) if NA.size else np.zeros((3 * n, 0))
    null_space_rigid = bool(nullA == rigid_rank and (resid.size == 0 or np.abs(resid).max() < 1e-6))
    assumption1 = bool(zA == 6 and null_space_rigid)
    if components > 1:
        messages.append(
            f"the flock is disconnected: its interaction graph has {components} components, so "
            f"A has {zA} zero eigenvalues (six rigid motions per component), not six; "
            f"Assumption 1 fails")
    elif not strong and graph != "undirected":
        messages.append("the directed graph is not strongly connected (Assumption 1 is only "
                        "guaranteed for strongly connected, balanced digraphs)")
    if components == 1 and zA != 6:
        if rigid_rank < 6:
            messages.append(f"the equilibrium is collinear or degenerate: only {rigid_rank} rigid "
                            f"modes exist, A has {zA} zero eigenvalues")
        elif zA > 6:
            messages.append(f"A has {zA} zero eigenvalues, not six: the equilibrium has "
                            f"{zA - 6} non-rigid zero-stiffness (mechanism) modes")
        else:
            messages.append(f"A has only {zA} zero eigenvalues: rigid rotations are not in N(A), "
                            f"so the birds' forces do not vanish (a drifting steady state of a "
                            f"directed graph, or no equilibrium)")
    if equilibrium is not None and float(np.linalg.norm(equilibrium.drift)) > 1e-9:
        messages.append(f"the steady state drifts at {np.linalg.norm(equilibrium.drift):.3g} m/s "
                        f"relative to v_d (every bird feels the same net force, f(x, v) != 0 in "
                        f"eq. 14): not an equilibrium of eq. (7) in the strict sense")

    # Assumption 2
    stable = bool(nonzero.size == 0 or nonzero.real.max() <= tol)
    null_G, NG = _nullity(G, ZERO_RTOL)
    null_GT, MG = _nullity(G.T, ZERO_RTOL)
    # Semisimple zero eigenvalue <=> no Jordan chain <=> the left and right null spaces pair
    # non-degenerately: M^T N (cosines of their principal angles) is nonsingular. Unlike
    # nullity(G^2), this does not square the small non-zero eigenvalues into the tolerance.
    if null_G and null_G == null_GT:
        pairing = float(np.linalg.svd(MG.conj().T @ NG, compute_uv=False).min())
    else:
        pairing = 0.0
    semisimple = bool(null_G == int(zero.sum()) and pairing > 1e-6)
    if NG.size:
        v_part = np.abs(NG[3 * n:]).max()
        nx = NG[: 3 * n]
        if nullA:
            nx_res = nx - NA @ np.linalg.lstsq(NA, nx, rcond=None)[0]
            in_nullA = np.abs(nx_res).max() < 1e-6
        else:
            in_nullA = False
        null_space_form = bool(v_part < 1e-6 and in_nullA and null_G == nullA)
    else:
        null_space_form = False
    assumption2 = bool(stable and semisimple and null_space_form)
    if not stable:
        messages.append(f"G has {int(np.sum(nonzero.real > tol))} eigenvalue(s) with positive "
                        f"real part (largest {nonzero.real.max():.3g} 1/s): the equilibrium is "
                        f"unstable; Assumption 2 fails")
    if not semisimple:
        messages.append(f"the zero eigenvalue is not semisimple (algebraic {int(zero.sum())}, "
                        f"geometric {null_G}, least left/right null-space cosine {pairing:.3g})")

    # CG subspace and the internal (quotient) spectrum
    T = np.zeros((6 * n, 6))
    for c in range(3):
        T[c * n:(c + 1) * n, c] = 1.0
        T[3 * n + c * n: 3 * n + (c + 1) * n, 3 + c] = 1.0
    T /= np.sqrt(n)
    full_q, _ = np.linalg.qr(np.concatenate([T, np.eye(6 * n)], axis=1))
    W = full_q[:, 6:6 * n]
    ev_int = np.linalg.eigvals(W.T @ G @ W)
    int_nz = ev_int[np.abs(ev_int) > tol]
    slowest = float((-int_nz.real).min()) if int_nz.size else float("nan")
    slower = int(np.sum(-int_nz.real < k_g))
    cg_modes = int(np.sum(np.abs(ev + k_g) <= 1e-6 * max(k_g, scale * 1e-8)))
    ratio = slowest / k_g

    # spacing and plane
    d_pairs = dist[iu]
    planar, collinear, vt = _plane(x, R_safe)
    in_plane = out_of_plane = None
    if planar and not collinear:
        Rm = vt  # rows: in-plane 1, in-plane 2, normal
        T3 = np.kron(Rm, np.eye(n))
        T6 = np.kron(np.eye(2), T3)
        Gr = T6 @ G @ T6.T
        idx_in = np.concatenate([np.arange(0, 2 * n), 3 * n + np.arange(0, 2 * n)])
        idx_out = np.concatenate([np.arange(2 * n, 3 * n), 3 * n + np.arange(2 * n, 3 * n)])
        coupling = max(np.abs(Gr[np.ix_(idx_in, idx_out)]).max(),
                       np.abs(Gr[np.ix_(idx_out, idx_in)]).max())
        in_plane = _block_summary(Gr[np.ix_(idx_in, idx_in)], tol)
        out_of_plane = _block_summary(Gr[np.ix_(idx_out, idx_out)], tol)
        out_of_plane["coupling_to_in_plane"] = float(coupling)
        if out_of_plane["unstable"]:
            messages.append(
                f"planar equilibrium: stable in its plane ({in_plane['unstable']} unstable "
                f"in-plane modes) but {out_of_plane['unstable']} out-of-plane mode(s) grow "
                f"(largest rate {out_of_plane['max_real_nonzero']:.3g} 1/s): compressed edges "
                f"({compressed} of {edges} directed edges shorter than R_safe) buckle the "
                f"sheet; see docs/theory.md")
    nz_abs = np.abs(nonzero)
    gap = float(nz_abs.min() / tol) if nz_abs.size else float("inf")
    if gap < 100:
        messages.append(f"small spectral gap: the least non-zero |eigenvalue| is only {gap:.3g} "
                        f"times the zero tolerance")
    if equilibrium is not None and equilibrium.motion.get("omega_rad_s", 0.0) > 1e-7:
        mo = equilibrium.motion
        messages.append(f"after relaxation the flock moves rigidly: it rotates at "
                        f"{mo['omega_rad_s']:.3g} rad/s and drifts at {mo['cg_drift_m_s']:.3g} m/s "
                        f"relative to v_d (non-rigid part {mo['nonrigid_m_s']:.2g} m/s)")
    if equilibrium is not None and equilibrium.diverged:
        messages.append("the relaxation diverged (dt too large for semi-implicit Euler on this "
                        "flock): no equilibrium was found; lower --dt")
    if equilibrium is not None and not equilibrium.converged:
        messages.append(f"the equilibrium search did not converge (residual "
                        f"{equilibrium.residual:.3g} m/s^2): the spectrum is of a near-equilibrium "
                        f"and Assumptions 1-2, which are statements about an equilibrium, are "
                        f"reported false")
        assumption1 = assumption2 = False
    if stable and not ratio > 1:
        messages.append(f"no time-scale separation: the slowest internal mode decays at "
                        f"{slowest:.3g} 1/s, {ratio:.3g} times k_g = {k_g:g} 1/s")

    return StabilityReport(
        n=n, graph=graph, k_g=k_g, zero_eigenvalues=int(zero.sum()),
        max_real_nonzero=float(nonzero.real.max()) if nonzero.size else float("nan"),
        slowest_rate=slowest, assumption1=assumption1, assumption2=assumption2,
        zero_eigenvalues_A=zA, rigid_rank=rigid_rank, null_space_rigid=null_space_rigid,
        semisimple=semisimple, null_space_form=null_space_form, stable=stable, cg_modes=cg_modes,
        modes_slower_than_k_g=slower,
        timescale_ratio=float(ratio), timescale_separated=bool(ratio > 1),
        components=components, strongly_connected=strong, planar=planar, collinear=collinear,
        zero_tol=float(tol), spectral_gap=gap, edges=edges, edges_compressed=compressed,
        min_spacing=float(d_pairs.min()), max_spacing=float(d_pairs.max()),
        in_plane=in_plane, out_of_plane=out_of_plane, messages=messages, eigenvalues=ev,
        equilibrium=equilibrium,
    )


@_float64
def certify(n: int, p: FlockParams, graph: str = "undirected", shape: str = "3d", seed: int = 0,
            t_relax: float = 1000.0, dt: float = 0.05) -> StabilityReport:
    """``initial_flock`` -> ``find_equilibrium`` -> ``analyse`` for n birds (the CLI's path)."""
    parse_graph(graph)
    x0 = initial_flock(shape, n, p, seed)
    eq = find_equilibrium(x0, p, graph, t_relax=t_relax, dt=dt)
    return analyse(eq.x, p, graph, equilibrium=eq)


def plot_spectrum(report: StabilityReport, path: str, title: str | None = None) -> str:
    """The eigenvalues of G in the complex plane (symlog real axis: the shape modes sit at
    1e-4 - 1e-2 1/s, the velocity modes near -k_a n), zero eigenvalues and -k_g marked; PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ev = np.asarray(report.eigenvalues)
    zero = np.abs(ev) <= report.zero_tol
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    ax.scatter(ev[~zero].real, ev[~zero].imag, s=12, color="C0", label="non-zero")
    ax.scatter(np.zeros(int(zero.sum())), np.zeros(int(zero.sum())), s=40, marker="x",
               color="C3", label=f"zero ({int(zero.sum())})")
    ax.axvline(-report.k_g, color="0.5", ls="--", lw=0.8, label=f"-k_g = {-report.k_g:g} 1/s")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xscale("symlog", linthresh=1e-4)
    re_max = float(np.abs(ev.real).max()) if ev.size else 1.0
    ax.set_xlim(-2.0 * re_max, max(2.0 * float(ev.real.max()), 1e-3))
    im_max = max(float(np.abs(ev.imag).max()) if ev.size else 0.0, 1e-3 * re_max)
    ax.set_ylim(-1.2 * im_max, 1.2 * im_max)
    ax.set_xlabel("Re lambda (1/s)")
    ax.set_ylabel("Im lambda (1/s)")
    shape = "planar" if report.planar else "3-D"
    ax.set_title(title or f"Spectrum of G (eq. 9): {report.n} birds, {shape}, {report.graph}")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path
