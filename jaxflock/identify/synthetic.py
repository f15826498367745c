"""Synthetic tracks with known gains, for testing and demonstrating the identification methods.

Independent of the fitting code: it shares nothing with ``lstsq.py`` / ``gradient.py`` /
``step_response.py`` except the simulator itself (``jaxflock.integrate.step_T``).

* ``flock_tracks``: a perturbed flock (not at equilibrium, so that k_s and k_a are excited,
  started off v_d so that k_g is) integrated with RK4 at a fine step, a scripted pursuer that
  sweeps in from the side, holds station beside the flock (so that the approach condition of
  eq. 5 switches on and off) and withdraws, twice. Recorded every ``sample_every`` steps.
* ``egret_cg_track``: the centroid track of Section VII-A: v_cg = v_d = [-9, 2.5, 0] m/s until
  the engagement at t0 = 2.5 s, then the first-order response of eq. (19) towards
  v_d^par = [-7.5, 7.5, 0] m/s with a known k_g (default ln 2 / 1 s, the value that the paper's
  own reading of Fig. 13 -- 50 % of the step in about 1 s -- implies).
"""
from __future__ import annotations

import dataclasses
import functools
import math

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock.identify.tracks import birds_to_frame, point_to_frame
from jaxflock.integrate import step_T
from jaxflock.params import FlockParams
from jaxflock import flocks, paper

__all__ = ["SyntheticFlock", "TRUE_PARAMS", "true_params", "pursuer_profile", "flock_tracks",
           "egret_cg_track", "EGRET", "add_noise"]

#: The gains used for the synthetic tests: deliberately NOT Table I (k_s 0.02, k_a 0.4,
#: k_g 0.2, k_p 10, v_d 1 m/s north).
TRUE_PARAMS = dict(k_s=0.035, k_a=0.25, k_g=0.45, k_p=30.0, v_d=(1.6, 0.7, 0.0))

#: Section VII-A, the egret case: v_d before engagement, v_d^par during it, D, engaged fraction.
#: (jaxflock.paper.EGRET_STEP), and the paper's identified values (jaxflock.paper.EGRET).
EGRET = dict(v_d=paper.EGRET_STEP["v_d"], v_par=paper.EGRET_STEP["v_par"],
             t_engage=paper.EGRET_STEP["t_engage"], distance=paper.EGRET_STEP["distance"],
             engaged_fraction=paper.EGRET_STEP["engaged_fraction"],
             **{f"{k}_paper": v for k, v in paper.EGRET.items()})


def true_params(**overrides) -> FlockParams:
    """FlockParams of the synthetic flock (Table I radii, TRUE_PARAMS gains)."""
    kw = dict(TRUE_PARAMS)
    kw.update(overrides)
    v_d = kw.pop("v_d")
    return FlockParams.paper(v_d=v_d, **kw)


@dataclasses.dataclass(frozen=True)
class SyntheticFlock:
    """Recorded synthetic tracks: t (T,), x, v (T, n, 3), x_p, v_p (T, 3), the true params."""

    t: np.ndarray
    x: np.ndarray
    v: np.ndarray
    x_p: np.ndarray
    v_p: np.ndarray
    params: FlockParams
    engaged: np.ndarray  # (T, n) bool, H of eq. (5) active

    def frames(self):
        """(birds DataFrame, pursuer DataFrame) in the long form of docs/identification.md."""

        return birds_to_frame(self.t, self.x), point_to_frame(self.t, self.x_p)


def pursuer_profile(t, d_far=40.0, d_near=9.0, period=30.0, t_start=5.0, pump=2.0,
                    pump_period=4.0):
    """Scripted distance d(t) (m) of the pursuer from the flock's centroid, and d'(t) (m/s).

    Every ``period`` s after ``t_start`` the pursuer sweeps in from ``d_far`` to ``d_near``
    (raised cosine over a third of the period), holds there for a third while pumping in and
    out by +-``pump`` m (period ``pump_period`` s, so that the approach condition of eq. 5
    switches on and off), and withdraws over the last third.
    Returns d, dd, each (S,).
    """
    t = np.asarray(t, float)
    on = t >= t_start
    ph = np.where(on, ((t - t_start) % period) / period, 0.0)
    up = np.clip(3 * ph, 0, 1)
    down = np.clip(3 * ph - 2, 0, 1)
    bump = 0.5 * (1 - np.cos(np.pi * up)) - 0.5 * (1 - np.cos(np.pi * down))
    dbump = (3 / period) * 0.5 * np.pi * (np.sin(np.pi * up) * (ph < 1 / 3)
                                          - np.sin(np.pi * down) * (ph > 2 / 3)) * on
    hold = on & (ph >= 1 / 3) & (ph <= 2 / 3)
    w = 2 * np.pi / pump_period
    th = (t - t_start) - period / 3
    d = d_far - (d_far - d_near) * bump + np.where(hold, pump * np.sin(w * th), 0.0)
    dd = -(d_far - d_near) * dbump + np.where(hold, pump * w * np.cos(w * th), 0.0)
    return d, dd


@functools.partial(jax.jit, static_argnames=("sample_every", "dt", "integrator", "graph"))
def _simulate(x0, v0, xp0, ds, dds, side, p, *, sample_every, dt, integrator, graph):
    """RK4/Euler run of eq. (4)-(5) with a pursuer that tracks the live centroid.

    ds, dds: (R, sample_every) scripted distance from the centroid and its rate. The pursuer's
    command is v_p = v_cg + d' side + 2 (x_cg + d side - x_p) (a tracking loop), held constant
    over each fine step (step_T moves it at v_p).
    """

    def inner(carry, dv):
        xT, vT, xp = carry
        d, dd = dv
        cg = jnp.mean(xT, axis=1)
        vcg = jnp.mean(vT, axis=1)
        vp = vcg + dd * side + 2.0 * (cg + d * side - xp)
        xT, vT, xp = step_T(xT, vT, xp, vp, p, dt, None, graph, integrator)
        return (xT, vT, xp), vp

    def outer(carry, dv):
        carry, vps = jax.lax.scan(inner, carry, dv)
        return carry, (carry, vps[-1])

    _, ((xs, vs, xps), vps) = jax.lax.scan(outer, (x0.T, v0.T, xp0), (ds, dds))
    return jnp.swapaxes(xs, 1, 2), jnp.swapaxes(vs, 1, 2), xps, vps


def flock_tracks(seed: int = 0, n: int = 16, duration: float = 60.0, sample_dt: float = 0.1,
                 sample_every: int = 10, params: FlockParams | None = None,
                 pursuer: bool = True, integrator: str = "rk4", graph: str = "undirected",
                 pos_sigma: float = 1.5, vel_sigma: float = 0.3, d_near: float = 9.0,
                 period: float = 30.0) -> SyntheticFlock:
    """Simulate a flock of n birds with known params and (optionally) a scripted pursuer.

    Args:
      seed: random seed of the initial perturbation.
      n: birds (a hexagonal patch at Table I spacing R_safe, perturbed by ``pos_sigma`` m in
        x, y and z, velocities v_d + [0.6, -0.6, 0] m/s + N(0, vel_sigma^2)).
      duration: simulated time, s. sample_dt: recording interval, s.
      sample_every: fine steps per recorded sample (dt = sample_dt / sample_every).
      params: FlockParams (default ``true_params()``).
      pursuer: False for a flock that is never engaged (the pursuer stays 200 m away).
      d_near, period: the pursuer's closest distance to the centroid (m) and sweep period (s).

    Returns:
      SyntheticFlock with samples at t = 0, sample_dt, ..., duration. ``v_p`` is the pursuer's
      velocity command over the step that ends at each sample (the first repeats the second).
    """

    p = true_params() if params is None else params
    rng = np.random.default_rng(seed)
    x, _ = flocks.dense(n, float(p.R_safe))
    x = x + rng.normal(0.0, pos_sigma, x.shape)
    v_d = np.asarray(p.v_d, float)
    v = v_d[None] + np.array([0.6, -0.6, 0.0])[None] + rng.normal(0.0, vel_sigma, (n, 3))
    v[:, 2] *= 0.3
    R = int(round(duration / sample_dt))
    dt = sample_dt / sample_every
    tf = np.arange(R * sample_every) * dt  # time at the start of each fine step
    side = np.array([-v_d[1], v_d[0], 0.0]) / max(np.hypot(v_d[0], v_d[1]), 1e-9)
    if pursuer:
        d, dd = pursuer_profile(tf, d_near=d_near, period=period)
    else:
        d, dd = np.full_like(tf, 200.0), np.zeros_like(tf)
    xp0 = x.mean(0) + d[0] * side
    dtype = jnp.float64 if jax.config.jax_enable_x64 else jnp.float32
    pj = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), p)
    xs, vs, xps, vps = _simulate(
        jnp.asarray(x, dtype), jnp.asarray(v, dtype), jnp.asarray(xp0, dtype),
        jnp.asarray(d.reshape(R, sample_every), dtype),
        jnp.asarray(dd.reshape(R, sample_every), dtype), jnp.asarray(side, dtype), pj,
        sample_every=sample_every, dt=dt, integrator=integrator, graph=graph)
    t = np.arange(R + 1) * sample_dt
    X = np.concatenate([x[None], np.asarray(xs, float)])
    V = np.concatenate([v[None], np.asarray(vs, float)])
    XP = np.concatenate([xp0[None], np.asarray(xps, float)])
    VP = np.asarray(vps, float)
    VP = np.concatenate([VP[:1], VP])
    r = X - XP[:, None]
    rdot = V - VP[:, None]
    engaged = (np.sum(r * r, -1) < float(p.R_fear) ** 2) & (np.sum(r * rdot, -1) < 0)
    return SyntheticFlock(t=t, x=X, v=V, x_p=XP, v_p=VP, params=p, engaged=engaged)


def add_noise(x, sigma: float, seed: int = 1):
    """x + N(0, sigma^2) (position noise, m), reproducible."""
    x = np.asarray(x, float)
    return x + np.random.default_rng(seed).normal(0.0, sigma, x.shape)


def egret_cg_track(k_g: float = math.log(2.0), t_engage: float = EGRET["t_engage"],
                   duration: float = 8.0, dt: float = 1.0 / 30.0, v_d=EGRET["v_d"],
                   v_par=EGRET["v_par"], noise: float = 0.0, seed: int = 0):
    """Centroid track t (T,), x_cg (T, 3) of the egret case (Section VII-A, eq. 19).

    v_cg = v_d before ``t_engage``; after it, v_cg = v_par + (v_d - v_par) exp(-k_g (t - t0)),
    integrated in closed form. ``noise``: N(0, noise^2) m added to the positions.
    """
    t = np.arange(int(round(duration / dt)) + 1) * dt
    v_d = np.asarray(v_d, float)
    v_par = np.asarray(v_par, float)
    tau = np.maximum(t - t_engage, 0.0)[:, None]
    x = (t[:, None] * v_d[None] + tau * (v_par - v_d)[None]
         - (v_par - v_d)[None] * (1.0 - np.exp(-k_g * tau)) / k_g)
    x = x + np.array([300.0, -50.0, 30.0])[None]
    if noise > 0:
        x = add_noise(x, noise, seed)
    return t, x
