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


def step_T(xT, vT, x_p, v_p, p, dt, mask=None, graph="undirected", integrator="euler"):
    """One step of eq. (4) on (3, n) arrays; the pursuer moves at constant v_p.

    ``euler``: semi-implicit (symplectic) Euler, v <- v + dt a(x, v); x <- x + dt v.
    ``rk4``: classical Runge-Kutta on (x, v), the pursuer at x_p + s v_p inside the step.
    Returns the new (xT, vT, x_p).
    """
    acc = functools.partial(acceleration_T, p=p, mask=mask, graph=graph)
    has_p = x_p is not None
    if integrator == "euler":
        vT = vT + dt * acc(xT, vT, x_p, v_p)
        xT = xT + dt * vT
    elif integrator == "rk4":
        def f(x_, v_, s):
            xp = x_p + s * v_p if has_p else None
            return v_, acc(x_, v_, xp, v_p)

        k1x, k1v = f(xT, vT, 0.0)
        k2x, k2v = f(xT + 0.5 * dt * k1x, vT + 0.5 * dt * k1v, 0.5 * dt)
        k3x, k3v = f(xT + 0.5 * dt * k2x, vT + 0.5 * dt * k2v, 0.5 * dt)
        k4x, k4v = f(xT + dt * k3x, vT + dt * k3v, dt)
        xT = xT + dt / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x)
        vT = vT + dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v)
    else:
        raise ValueError(f"unknown integrator {integrator!r}")
    if has_p:
        x_p = x_p + dt * v_p
    if mask is not None:
        vT = jnp.where(mask[None, :], vT, 0.0)
    return xT, vT, x_p


@functools.partial(jax.jit, static_argnames=("steps", "dt", "graph", "integrator"))
def _flock_rollout(x, v, p, x_p, v_p, mask, *, steps, dt, graph, integrator):
    TRACE_COUNT["flock_rollout"] += 1

    def body(carry, _):
        xT, vT, xp = carry
        return step_T(xT, vT, xp, v_p, p, dt, mask, graph, integrator), None

    (xT, vT, _), _ = jax.lax.scan(body, (x.T, v.T, x_p), None, length=steps)
    return xT.T, vT.T


def flock_rollout(x, v, p: FlockParams, steps: int, dt: float, x_p=None, v_p=None, mask=None,
                  graph: str = "undirected", integrator: str = "euler"):
    """``steps`` steps of eq. (4)-(5); returns the final (x, v), each (n, 3).

    Args:
      x, v: (n, 3) initial positions (m) and velocities (m/s).
      p: FlockParams.
      steps, dt: number of steps and time step (s); static.
      x_p, v_p: (3,) pursuer start position and constant velocity (``x_p=None``: no pursuer).
      mask: optional (n,) bool of real birds; padded rows stay where they are with v = 0.
      graph, integrator: see ``SimConfig``.
    """
    x, v, p, x_p, v_p, mask = prepare_inputs(x, v, p, x_p, v_p, mask)
    return _flock_rollout(x, v, p, x_p, v_p, mask, steps=int(steps), dt=float(dt), graph=graph,
                          integrator=integrator)


@functools.partial(jax.jit, static_argnames=("cfg",))
def _rollout(x, v, p, x_p, v_p, mask, *, cfg: SimConfig):
    TRACE_COUNT["rollout"] += 1
    n_rec, tail = divmod(cfg.steps, cfg.stride)
    zero_p = jnp.zeros(3, x.dtype)

    def inner(carry, _):
        xT, vT, xp = carry
        return step_T(xT, vT, xp, v_p, p, cfg.dt, mask, cfg.graph, cfg.integrator), None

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


def rollout(x, v, p: FlockParams, cfg: SimConfig, x_p=None, v_p=None, mask=None):
    """A recorded rollout of ``cfg.steps`` steps, sampled every ``cfg.stride`` steps.

    Returns ``(x, v, traj)``: the final (n, 3) state and a ``Trajectory`` whose memory is
    O(steps / stride). vmap-able over ``p``, the initial state and the pursuer.
    """
    x, v, p, x_p, v_p, mask = prepare_inputs(x, v, p, x_p, v_p, mask)
    return _rollout(x, v, p, x_p, v_p, mask, cfg=cfg)
