"""The tracker between the world and the policy: noisy, lossy, late observation of the birds.

The herder does not see the birds; a tracker (a radar, a camera) does, and the policy and the
safety filter act on what it reports. Model (docs/policies.md, "Observation"):

- **Measurements** come once per control period (``HerdConfig.control_every`` steps, 5 Hz by
  default), index g = the global period count (g = 0 at t = 0; the observation at the end of
  period g is measurement g + 1, the one the next period starts with).
- **Position noise**: each real bird's reported position is its true one plus N(0, sigma^2) on
  each axis (``obs.sigma``, m: radar-like, 0 to 2 m); **velocity noise** likewise with
  ``obs.sigma_v`` (m/s, default 0: a tracker that differentiates positions would report a noisy
  velocity; set it to study that). The error of measurement g is held over its period: inside the
  period the reported birds move with the true (delayed) ones, offset by that error (a tracker
  whose error is redrawn at every update).
- **Dropped birds**: each real bird is missing from measurement g with probability ``obs.drop``
  (independently per bird and period); a dropped bird is masked out of the policy's observation
  (its centroid, its waypoint planning, its stations) *and* out of the safety filter. When every
  bird of a measurement would be dropped, none is (the tracker reports the flock it had).
- **Latency**: the report at integration step s is about the true state at step
  s - round(latency / dt) (``obs.latency`` s, static: a ring buffer of that many + 1 true states
  in the scan carry; before t = 0 the flock is taken to have been where it starts).
- The pursuer knows its own state (x_p, v_p) exactly.

The safety filter (the approach bound of eq. 13) acts on the *observed* birds, so it can be
fooled; the world's metrics use the true state and report how often the true distance broke the
bound (``approach_break_steps``, ``approach_break_fraction``; ``approach_violation_m`` is the
largest true shortfall).

Keys: measurement g draws from ``fold_in(fold_in(key, OBS_KEY), g)`` (``key`` the scenario's),
so a run's noise does not depend on the batch it runs in. With sigma = sigma_v = drop = 0 and no
latency the observation is the true state to the bit (x + 0 z = x).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import struct
from jaxflock.params import ParameterError, numeric_overrides

__all__ = ["ObsParams", "OBS_KEY", "measurement_error", "latency_steps", "buffer_init",
           "buffer_push", "buffer_read"]

#: fold_in constant of the tracker's noise (world.py: 2**31 - 3 and below are the world's)
OBS_KEY = 2**31 - 3


@struct.dataclass
class ObsParams:
    """The tracker's traced parameters (a sweep axis over them does not recompile).

    Attributes:
      sigma: position noise, standard deviation per axis, m (>= 0).
      sigma_v: velocity noise, standard deviation per axis, m/s (>= 0).
      drop: probability that a bird is missing from one measurement, in [0, 1).
    """

    sigma: Any
    sigma_v: Any
    drop: Any

    @classmethod
    def defaults(cls, **overrides: float) -> "ObsParams":
        values = dict(sigma=0.0, sigma_v=0.0, drop=0.0)
        values = numeric_overrides("obs", values, overrides,
                                   known="obs.sigma, obs.sigma_v, obs.drop, obs.latency")
        op = cls(**values)
        op.validate()
        return op

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "ObsParams":
        for f in dataclasses.fields(self):
            v = float(np.asarray(getattr(self, f.name), dtype=float))
            if not math.isfinite(v) or v < 0:
                raise ParameterError(f"obs.{f.name} must be finite and >= 0, got {v}")
        if not float(np.asarray(self.drop)) < 1:
            raise ParameterError(f"obs.drop must be in [0, 1), got {float(self.drop)}")
        return self


def measurement_error(key, g, mask, op: ObsParams, dtype):
    """The tracker's error of measurement ``g`` (int, traced): (e (3, n) m, ev (3, n) m/s,
    seen (n,) bool). Zero on padded birds; ``seen`` is ``mask`` minus the dropped birds (all of
    ``mask`` when every bird would be dropped)."""
    mask = jnp.asarray(mask, bool)
    kg = jax.random.fold_in(jax.random.fold_in(key, OBS_KEY), g)
    z = jax.random.normal(jax.random.fold_in(kg, 0), (6,) + mask.shape, dtype=dtype)
    u = jax.random.uniform(jax.random.fold_in(kg, 1), mask.shape, dtype=dtype)
    e = jnp.where(mask[None, :], op.sigma * z[:3], 0.0)
    ev = jnp.where(mask[None, :], op.sigma_v * z[3:], 0.0)
    seen = mask & ~(u < op.drop)
    seen = jnp.where(jnp.any(seen), seen, mask)
    return e, ev, seen


def latency_steps(latency: float, dt: float) -> int:
    """Steps of delay of the tracker (static): round(latency / dt)."""
    return int(round(float(latency) / float(dt)))


def buffer_init(xT, vT, lag: int):
    """(buf (lag + 1, 6, n), ptr): every slot the state (xT, vT) (the flock before t = 0 was
    where it starts), ptr the slot written next (and read as the delayed state)."""
    row = jnp.concatenate([xT, vT], axis=0)
    return jnp.tile(row[None], (lag + 1, 1, 1)), jnp.asarray(1 % (lag + 1), jnp.int32)


def buffer_read(buf, ptr):
    """The delayed state (xT, vT) of the buffer: the oldest slot, ``lag`` steps back."""
    row = jax.lax.dynamic_index_in_dim(buf, ptr, axis=0, keepdims=False)
    return row[:3], row[3:]


def buffer_push(buf, ptr, xT, vT):
    """Write the newest state at ``ptr``; returns (buf, next ptr)."""
    buf = jax.lax.dynamic_update_index_in_dim(buf, jnp.concatenate([xT, vT], axis=0), ptr, 0)
    return buf, (ptr + 1) % buf.shape[0]
