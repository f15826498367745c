"""Start shapes and the equilibrium search of eq. (7): relax with the project's integrator, polish by
Newton's method, kick off saddles (Section III, step 1 of ``jaxflock.stability``)."""
from __future__ import annotations

import dataclasses

import numpy as np

from jaxflock import flocks
from jaxflock.catalog import STABILITY_SHAPES
from jaxflock.integrate import flock_rollout
from jaxflock.params import FlockParams, ParameterError, parse_graph
from jaxflock.stability.jacobian import (RESIDUAL_RTOL, ZERO_RTOL, _evaluate, _flat, _float64,
                                         _force, _unflat, jacobian)

__all__ = ["SHAPES", "initial_flock", "Equilibrium", "find_equilibrium"]

SHAPES = STABILITY_SHAPES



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
                       converged=bool(res <= target and not diverged), diverged=diverged,
                       planar=planar, normal=vt[2], relax_time=relax_time, newton_steps=newton,
                       kicks=kicks, drift=drift, motion=motion)

