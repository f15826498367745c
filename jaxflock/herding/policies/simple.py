"""Two parametric baselines behind the policy interface: ``hold`` and ``drive``.

Both compute a station (a target point) per pursuer in the flock's frame every control period and
reach it with Alg. 1's motion primitives (``pursuer.command``): FLY (fastest path, sliding round
the flock) while farther than ``arrive`` m from the station, then ENGAGE (hold the station
relative to the moving CG). The world's safety filter keeps the approach bound either way.

``hold`` (station keeping): pursuer i holds x_cg + radius_i (cos a_i f + sin a_i l), f the
horizontal unit vector of v_cg, l = side (k x f) (towards the chosen locus when f = v_d), a_i in
degrees. The simplest parametric baseline: the default (a = -80 deg, 10 m, calibrated on the
Fig. 17 flock, studies/HISTORY.md section 7) stands beside the flock, slightly ahead, on the side
away from the locus, pushing it across towards the locus.

``drive`` (Strömbom-style driving, adapted to the diversion task): the push direction d is the
unit horizontal vector from the CG towards x_div; with ``correct`` c in [0, 1] it is blended
towards the velocity error (|v_d| e - v_cg) so that the flock's velocity, not only its position,
is steered at x_div (c = 0: Strömbom's rule, behind the flock on the line from x_div through the
CG). Pursuer i stands on the far side of the flock along -d turned by (i - (k-1)/2) spread deg,
at ``standoff`` m beyond the approach bound from the flock's extreme bird along that line.
"""
from __future__ import annotations

import jax.numpy as jnp

from jaxflock.herding import geometry, pursuer
from jaxflock.herding.policies.base import Policy, parse_overrides, register
from jaxflock.errors import ParameterError

__all__ = ["HOLD", "DRIVE"]


def _vec(k, value, name):
    """A scalar or a list of k numbers -> list of k floats."""
    vals = list(value) if isinstance(value, (list, tuple)) else [value] * k
    if len(vals) != k or not all(isinstance(v, (int, float)) and not isinstance(v, bool)
                                 for v in vals):
        raise ParameterError(f"policy.{name} must be a number or a list of {k} numbers, "
                             f"got {value!r}")
    return [float(v) for v in vals]


def _num(value, name, lo=None):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"policy.{name} must be a number, got {value!r}")
    if lo is not None and not float(value) >= lo:
        raise ParameterError(f"policy.{name} must be >= {lo}, got {value!r}")
    return float(value)


def _rot(v, a):
    """Rotate the horizontal part of v (3,) by angle a (rad) about k."""
    c, s = jnp.cos(a), jnp.sin(a)
    return jnp.stack([c * v[0] - s * v[1], s * v[0] + c * v[1], jnp.zeros_like(v[0])])


def _hunit(v, fallback):
    h = v.at[2].set(0.0)
    n2 = jnp.sum(h * h)
    ok = n2 > 1e-12
    return jnp.where(ok, h / jnp.sqrt(jnp.where(ok, n2, 1.0)), fallback)


def _reach(x_p, target, obs, ctx, arrive):
    """Alg. 1's primitives towards a station: FLY while farther than ``arrive``, then ENGAGE."""
    e = x_p - target
    engaged = jnp.sum(e * e) < arrive * arrive
    return pursuer.command(x_p, target, obs.xT.T, obs.mask, obs.v_cg, ctx.hp, ctx.motion,
                           engaged)


def _init(key, obs, params, ctx):
    return ()


# ------------------------------------------------------------------------------------- hold
def _hold_params(k, hp, overrides):
    o = parse_overrides(HOLD, overrides)
    ang = _vec(k, o.get("angle_deg", -80.0), "angle_deg")
    rad = _vec(k, o.get("radius", 10.0), "radius")
    if any(r <= 0 for r in rad):
        raise ParameterError(f"policy.radius must be > 0, got {o.get('radius')!r}")
    return dict(angle_deg=jnp.asarray(ang), radius=jnp.asarray(rad),
                arrive=jnp.asarray(_num(o.get("arrive", 2.0), "arrive", 0.0)))


def _hold_act(key, state, obs, params, ctx):
    f = _hunit(obs.v_cg, ctx.v_hat)
    l = obs.side * jnp.cross(jnp.asarray([0.0, 0.0, 1.0], ctx.dtype), f)
    us = []
    for i in range(ctx.k):
        a = jnp.deg2rad(params["angle_deg"][i])
        target = obs.x_cg + params["radius"][i] * (jnp.cos(a) * f + jnp.sin(a) * l)
        us.append(_reach(obs.x_p[i], target, obs, ctx, params["arrive"]))
    return jnp.stack(us), state


HOLD = register(Policy(
    name="hold", init=_init, act=_hold_act, make_params=_hold_params,
    keys=("angle_deg", "radius", "arrive"),
    doc="station keeping at (angle_deg, radius) per pursuer in the flock's frame"))


# ------------------------------------------------------------------------------------ drive
def _drive_params(k, hp, overrides):
    o = parse_overrides(DRIVE, overrides)
    c = _num(o.get("correct", 1.0), "correct", 0.0)
    if c > 1:
        raise ParameterError(f"policy.correct must be in [0, 1], got {c}")
    return dict(standoff=jnp.asarray(_num(o.get("standoff", 1.0), "standoff", 0.0)),
                correct=jnp.asarray(c),
                spread_deg=jnp.asarray(_num(o.get("spread_deg", 40.0), "spread_deg")),
                arrive=jnp.asarray(_num(o.get("arrive", 2.0), "arrive", 0.0)))


def _drive_act(key, state, obs, params, ctx):
    e = _hunit(obs.x_div - obs.x_cg, ctx.v_perp * obs.side)
    speed = geometry.horizontal_speed(ctx.v_d)
    err = _hunit(speed * e - obs.v_cg, e)
    c = params["correct"]
    d = _hunit((1.0 - c) * e + c * err, e)
    rel = obs.xT - obs.x_cg[:, None]
    us = []
    for i in range(ctx.k):
        a = jnp.deg2rad((i - 0.5 * (ctx.k - 1)) * params["spread_deg"])
        back = -_rot(d, a)
        ext = jnp.max(jnp.where(obs.mask, jnp.sum(rel * back[:, None], axis=0), -jnp.inf))
        target = obs.x_cg + (ext + ctx.hp.R_min + params["standoff"]) * back
        us.append(_reach(obs.x_p[i], target, obs, ctx, params["arrive"]))
    return jnp.stack(us), state


DRIVE = register(Policy(
    name="drive", init=_init, act=_drive_act, make_params=_drive_params,
    keys=("standoff", "correct", "spread_deg", "arrive"),
    doc="Strömbom-style driving: behind the flock on the line from x_div through the CG"))
