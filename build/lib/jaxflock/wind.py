"""A uniform, steady wind carrying the birds and the pursuer.

Kinematics (docs/model.md, "Wind"): the velocities of eq. (4) are air-relative. Each bird steers
its airspeed velocity towards v_d (its preferred heading and airspeed), aligns its airspeed with
its neighbours' and evades with the relative velocity r . (v_i - v_p), which is the same in the
air and the ground frame; positions advance over the ground with v + w. The pursuer's command
u_p is an airspeed too (its speed limit v_p_max is an airspeed) and it moves over the ground with
u_p + w. So in the frame of the air mass nothing changes except that the protected zone, fixed to
the ground, drifts at -w: the wind's whole effect on herding is a steady drift of the flock and
of the pursuer relative to the PZ.

Axes are (north, east, up); the heading is where the wind blows *towards*, in degrees clockwise
from north (heading 0: a wind from the south pushing the flock north; 90: towards the east).
No gusts.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxflock import struct
from jaxflock.params import ParameterError, numeric_overrides

__all__ = ["WindParams", "velocity"]


@struct.dataclass
class WindParams:
    """speed: m/s (>= 0); heading_deg: direction the air moves towards, deg clockwise from
    north. Both traced."""

    speed: Any
    heading_deg: Any

    @classmethod
    def calm(cls, **overrides: float) -> "WindParams":
        values = dict(speed=0.0, heading_deg=0.0)
        values = numeric_overrides("wind", values, overrides)
        w = cls(**values)
        w.validate()
        return w

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "WindParams":
        s = float(np.asarray(self.speed, dtype=float))
        h = float(np.asarray(self.heading_deg, dtype=float))
        if not (math.isfinite(s) and s >= 0):
            raise ParameterError(f"wind.speed must be finite and >= 0, got {s}")
        if not math.isfinite(h):
            raise ParameterError(f"wind.heading_deg must be finite, got {h}")
        return self


def velocity(w: WindParams, dtype=None):
    """The air velocity (3,) in (north, east, up), m/s."""
    h = jnp.deg2rad(jnp.asarray(w.heading_deg, dtype))
    s = jnp.asarray(w.speed, dtype)
    return jnp.stack([s * jnp.cos(h), s * jnp.sin(h), jnp.zeros_like(s)])
