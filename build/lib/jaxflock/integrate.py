"""Time integration of eq. (4): semi-implicit Euler and RK4 steps, and recorded rollouts.

The state is kept birds-last, ``(3, n)``, through the whole ``lax.scan`` (see dynamics.py);
public functions take and return ``(n, 3)``. Every rollout is a fixed-length scan, so a
compiled rollout serves any ``FlockParams`` and any flock of the same padded size.
"""
from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp

from jaxflock import response as rsp
from jaxflock import struct
from jaxflock.dynamics import acceleration_T, as_dtype, prepare_inputs
from jaxflock.params import FlockParams, SimConfig

__all__ = ["step_T", "flock_rollout", "rollout", "Trajectory", "as_dtype", "TRACE_COUNT"]

#: Incremented each time a rollout is traced (compiled); the retrace guard of the tests reads it.
TRACE_COUNT = {"rollout": 0, "flock_rollout": 0}


@struct.dataclass
class Trajectory:
    """A recorded rollout: ``R = steps // stride + 1`` samples, the first at t = 0."""

    t: Any  # (R,) s
    x: Any  # (R, n, 3) m
    v: Any  # (R, n, 3) m/s
    x_p: Any  # (R, 3) m (pursuer; zeros without one)


def step_T(xT, vT, x_p, v_p, p, dt, mask=None, graph="undirected", integrator="euler",
           response=None, wind=None, seen=None):
    """One step of eq. (4) on (3, n) arrays; the pursuer moves at constant v_p.

    ``euler``: semi-implicit (symplectic) Euler, v <- v + dt a(x, v); x <- x + dt v.
    ``rk4``: classical Runge-Kutta on (x, v), the pursuer at x_p + s v_p inside the step.
    ``response``: a ``jaxflock.response.Response`` (None: eq. 5). ``seen``: the pursuer state
    (x, v) the birds react to, when it is not the current one (``delayed``); it moves at its own
    v inside an RK4 step. ``wind``: (3,) air velocity w (None: calm); v is air-relative, so
    positions advance with v + w and the pursuer with v_p + w (jaxflock.wind).
    Returns the new (xT, vT, x_p).
    """
    acc = functools.partial(acceleration_T, p=p, mask=mask, graph=graph, response=response)
    has_p = x_p is not None
    xs, vs = (x_p, v_p) if seen is None else seen
    # one pursuer (3,) or k pursuers (k, 3): the same air velocity carries each
    w_p = None if wind is None or not has_p else (wind if jnp.ndim(x_p) == 1 else wind[None, :])
    if integrator == "euler":
        vT = vT + dt * acc(xT, vT, xs, vs)
        xT = xT + dt * (vT if wind is None else vT + wind[:, None])
    elif integrator == "rk4":
        def f(x_, v_, s):
            # the seen pursuer drifts with the air inside the step too (as in x_p's update)
            xp = (xs + s * (vs if w_p is None else vs + w_p)) if has_p else None
            return (v_ if wind is None else v_ + wind[:, None]), acc(x_, v_, xp, vs)

        k1x, k1v = f(xT, vT, 0.0)
        k2x, k2v = f(xT + 0.5 * dt * k1x, vT + 0.5 * dt * k1v, 0.5 * dt)
        k3x, k3v = f(xT + 0.5 * dt * k2x, vT + 0.5 * dt * k2v, 0.5 * dt)
        k4x, k4v = f(xT + dt * k3x, vT + dt * k3v, dt)
        xT = xT + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vT = vT + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    else:
        raise ValueError(f"unknown integrator {integrator!r}")
    if has_p:
        x_p = x_p + dt * (v_p if w_p is None else v_p + w_p)
    if mask is not None:
        vT = jnp.where(mask[None, :], vT, 0.0)
    return xT, vT, x_p


@functools.partial(jax.jit, static_argnames=("steps", "dt", "graph", "integrator", "n_buf"))
def _flock_rollout(x, v, p, x_p, v_p, mask, response, wind, *, steps, dt, graph, integrator,
                   n_buf):
    TRACE_COUNT["flock_rollout"] += 1
    delayed = n_buf > 0 and x_p is not None
    d_buf = rsp.delay_steps(response.params, dt, n_buf) if delayed else None

    def body(carry, _):
        xT, vT, xp, buf, ptr = carry
        seen = None
        if delayed:
            buf, ptr, xs, vs = rsp.buffer_push_read(buf, ptr, xp, v_p, d_buf)
            seen = (xs, vs)
        xT, vT, xp = step_T(xT, vT, xp, v_p, p, dt, mask, graph, integrator, response=response,
                            wind=wind, seen=seen)
        return (xT, vT, xp, buf, ptr), None

    buf0 = rsp.buffer_init(x_p, n_buf) if delayed else (None, None)
    (xT, vT, _, _, _), _ = jax.lax.scan(body, (x.T, v.T, x_p) + tuple(buf0), None, length=steps)
    return xT.T, vT.T


def flock_rollout(x, v, p: FlockParams, steps: int, dt: float, x_p=None, v_p=None, mask=None,
                  graph: str = "undirected", integrator: str = "euler", response=None,
                  wind=None, response_tau_max: float = 1.0):
    """``steps`` steps of eq. (4)-(5); returns the final (x, v), each (n, 3).

    Args:
      x, v: (n, 3) initial positions (m) and velocities (m/s).
      p: FlockParams.
      steps, dt: number of steps and time step (s); static.
      x_p, v_p: (3,) pursuer start position and constant velocity (``x_p=None``: no pursuer).
      mask: optional (n,) bool of real birds; padded rows stay where they are with v = 0.
      graph, integrator: see ``SimConfig``.
      response: a ``jaxflock.response.Response`` (None: eq. 5); ``delayed`` keeps a ring buffer
        of ``response.buffer_length(response_tau_max, dt)`` pursuer states (static).
      wind: (3,) air velocity, m/s (None: calm; jaxflock.wind).
    """
    x, v, p, x_p, v_p, mask = prepare_inputs(x, v, p, x_p, v_p, mask)
    if response is not None:
        response = response.replace(params=as_dtype(response.params, x.dtype))
    if wind is not None:
        wind = jnp.asarray(wind, x.dtype)
    n_buf = (rsp.buffer_length(response_tau_max, dt)
             if response is not None and response.kind == "delayed" else 0)
    return _flock_rollout(x, v, p, x_p, v_p, mask, response, wind, steps=int(steps),
                          dt=float(dt), graph=graph, integrator=integrator, n_buf=n_buf)


@functools.partial(jax.jit, static_argnames=("cfg",))
def _rollout(x, v, p, x_p, v_p, mask, wind=None, *, cfg: SimConfig):
    TRACE_COUNT["rollout"] += 1
    n_rec, tail = divmod(cfg.steps, cfg.stride)
    zero_p = jnp.zeros(3, x.dtype)

    def inner(carry, _):
        xT, vT, xp = carry
        return step_T(xT, vT, xp, v_p, p, cfg.dt, mask, cfg.graph, cfg.integrator,
                      wind=wind), None

    def outer(carry, _):
        carry, _ = jax.lax.scan(inner, carry, None, length=cfg.stride)
        xT, vT, xp = carry
        return carry, (xT.T, vT.T, zero_p if xp is None else xp)

    carry0 = (x.T, v.T, x_p)
    carry, (xs, vs, xps) = jax.lax.scan(outer, carry0, None, length=n_rec)
    if tail:
        carry, _ = jax.lax.scan(inner, carry, None, length=tail)
    xT, vT, _ = carry
    first_p = zero_p if x_p is None else x_p
    t = jnp.arange(n_rec + 1, dtype=x.dtype) * (cfg.stride * cfg.dt)
    traj = Trajectory(
        t=t,
        x=jnp.concatenate([x[None], xs]),
        v=jnp.concatenate([v[None], vs]),
        x_p=jnp.concatenate([first_p[None], xps]),
    )
    return xT.T, vT.T, traj


def rollout(x, v, p: FlockParams, cfg: SimConfig, x_p=None, v_p=None, mask=None, wind=None):
    """A recorded rollout of ``cfg.steps`` steps, sampled every ``cfg.stride`` steps.

    Returns ``(x, v, traj)``: the final (n, 3) state and a ``Trajectory`` whose memory is
    O(steps / stride). vmap-able over ``p``, the initial state and the pursuer. ``wind``: (3,)
    air velocity, m/s (None: calm; jaxflock.wind).
    """
    x, v, p, x_p, v_p, mask = prepare_inputs(x, v, p, x_p, v_p, mask)
    if wind is not None:
        wind = jnp.asarray(wind, x.dtype)
    return _rollout(x, v, p, x_p, v_p, mask, wind, cfg=cfg)
