"""Policies for optimisation: ``param`` (4 numbers) and ``mlp`` (a small MLP).

Both take one flat parameter vector ``theta`` (``policy.theta`` = a list of numbers; a trained
policy's folder supplies it: ``jaxflock.herding.policies.store``), so that an evolution strategy can
search ``theta`` directly and a population is a stacked ``theta`` (P, dim) vmapped by the world.

Both choose a *station* per pursuer in the flock's frame every control period and reach it with
Alg. 1's primitives (``pursuer.command``: FLY sliding round the flock, then ENGAGE), like
``hold`` / ``drive``; the world's safety filter (speed <= v_p_max, pursuer separation, the
approach bound R_min) applies on top, unchanged. The frame: e = horizontal unit vector from the
CG towards x_div, l = side (k x e).

PZ rule (``pz_guard``): the station is pushed radially out of the disc of radius
R_PZ + ``PZ_MARGIN`` about the PZ axis, and inside the band R_PZ + PZ_MARGIN + v_p_max * T
(T the control period) the inward radial component of the proposed velocity is turned
tangential (same speed), so a pursuer that starts outside the band slides round the PZ instead
of entering it by its own command.

``param``: theta = (a, b, c, g) -> push direction d = unit((1 - c') rot(L, a') + c' e), L the
horizontal unit vector across the flight line towards the chosen locus (side v_perp), a' =
90 tanh(a) deg turned towards v_hat (a' > 0: the push leans forward, along the flight), c' =
sigmoid(c - 3) the blend towards x_div; station = x_cg + g' v_cg + (ext + R_min + b') (-d), ext the
flock's extent along -d, b' = 12 tanh(b) - 3 m (b' < 0: the station lies inside the approach
bound, so the pursuer keeps closing -- eq. (5) repels only a closing pursuer -- and the safety
filter holds it at R_min), g' = 2 sigmoid(g) s (a lead). theta = 0: a lateral push from the far
side (a' = 0), b' = -3 m, c' = 0.047, g' = 1 s.

``mlp``: 9 features in the flock's frame (pursuer offset / 30 m, v_cg / |v_d|, distance
CG-x_div / 100 m, remaining lateral distance / 50 m, flock radius / 20 m, v_hat in the frame)
-> tanh hidden layer (``HIDDEN``) -> 2 outputs (o0, o1): station angle 90 tanh(o0) deg from
-L (as ``param``'s a') and standoff ext + R_min + 12 tanh(o1) - 3 m. theta packs W1 (9, H), b1 (H,), W2 (H, 2),
b2 (2,).
"""
from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock.herding import geometry, pursuer
from jaxflock.herding.policies.base import Policy, parse_overrides, register
from jaxflock.herding.policies.simple import _hunit, _rot
from jaxflock.errors import ParameterError

__all__ = ["PARAM", "MLP", "pz_guard", "param_dim", "N_FEATURES", "HIDDEN", "init_theta",
           "TRAINABLE"]

#: metres kept between a pursuer and the PZ cylinder by the policies' own commands
PZ_MARGIN = 2.0
N_FEATURES = 9
HIDDEN = 16
PARAM_DIM = 4


#: the policies with a flat ``theta`` the trainer can optimise
TRAINABLE = ("param", "mlp", "mwaypoint")


def param_dim(name: str) -> int:
    """Length of ``theta`` for policy ``name`` (``mwaypoint``: its 6 log-multipliers,
    ``mwaypoint.THETA_FIELDS``)."""
    if name == "param":
        return PARAM_DIM
    if name == "mlp":
        return N_FEATURES * HIDDEN + HIDDEN + HIDDEN * 2 + 2
    if name == "mwaypoint":
        from jaxflock.herding.policies.mwaypoint import THETA_DIM

        return THETA_DIM
    raise ParameterError(f"policy {name!r} has no flat theta (trainable: "
                         f"{', '.join(TRAINABLE)})")


def init_theta(name: str, seed: int = 0, scale: float = 0.1) -> np.ndarray:
    """Initial theta: zeros for ``param`` and ``mwaypoint`` (m-waypoint: the printed
    algorithm); small Gaussian weights for ``mlp`` (float64)."""
    dim = param_dim(name)
    if name in ("param", "mwaypoint"):
        return np.zeros(dim)
    return np.random.default_rng(seed).normal(0.0, scale, dim)


def pz_target(target, R_PZ):
    """The station pushed radially (horizontally) out to R_PZ + PZ_MARGIN if inside it."""
    inner = R_PZ + PZ_MARGIN
    rt = jnp.sqrt(target[0] * target[0] + target[1] * target[1])
    ok = rt > 1e-9
    scale = jnp.where(ok & (rt < inner), inner / jnp.where(ok, rt, 1.0), 1.0)
    return jnp.stack([target[0] * scale, target[1] * scale, target[2]])


def pz_velocity(x_p, u, R_PZ, v_max, period_s):
    """u with its inward radial (horizontal) component turned tangential where x_p is within
    the band R_PZ + PZ_MARGIN + v_max * period_s of the PZ axis (speed kept)."""
    h = x_p.at[2].set(0.0)
    r = jnp.sqrt(jnp.sum(h * h))
    r_hat = h / jnp.maximum(r, 1e-9)
    band = r < R_PZ + PZ_MARGIN + v_max * period_s
    u_r = jnp.dot(u, r_hat)
    t_hat = jnp.stack([-r_hat[1], r_hat[0], jnp.zeros_like(r_hat[0])])
    sgn = jnp.where(jnp.dot(u, t_hat) < 0, -1.0, 1.0)
    # the inward part turned tangential (same speed): the pursuer slides round the PZ
    return jnp.where(band & (u_r < 0), u - u_r * r_hat - u_r * sgn * t_hat, u)


def pz_guard(x_p, u, target, R_PZ, v_max, period_s):
    """The PZ rule for one pursuer: (u', target') (``pz_velocity``, ``pz_target``)."""
    return pz_velocity(x_p, u, R_PZ, v_max, period_s), pz_target(target, R_PZ)


def _theta(k, hp, overrides, pol):
    o = parse_overrides(pol, overrides)
    dim = param_dim(pol.name)
    th = o.get("theta", init_theta(pol.name).tolist())
    vals = list(th) if isinstance(th, (list, tuple, np.ndarray)) else [th]
    if len(vals) != dim or not all(isinstance(v, (int, float, np.floating)) and
                                   not isinstance(v, bool) and np.isfinite(v) for v in vals):
        raise ParameterError(f"policy.theta of {pol.name!r} must be a list of {dim} finite "
                             f"numbers, got {len(vals)} value(s)")
    return dict(theta=jnp.asarray(np.asarray(vals, dtype=float)))


def _init(key, obs, params, ctx):
    return ()


def _frame(obs, ctx):
    e = _hunit(obs.x_div - obs.x_cg, ctx.v_perp * obs.side)
    l = jnp.cross(jnp.asarray([0.0, 0.0, 1.0], ctx.dtype), e)
    return e, l


def _extent(obs, direction):
    rel = obs.xT - obs.x_cg[:, None]
    return jnp.max(jnp.where(obs.mask, jnp.sum(rel * direction[:, None], axis=0), -jnp.inf))


def _go(obs, ctx, targets):
    """Reach each station with Alg. 1's primitives, then the PZ rule."""
    period = ctx.cfg.control_every * ctx.cfg.dt
    us = []
    for i in range(ctx.k):
        t = pz_target(targets[i], ctx.hp.R_PZ)
        u = pursuer.command(obs.x_p[i], t, obs.xT.T, obs.mask, obs.v_cg, ctx.hp, ctx.motion,
                            jnp.sum((obs.x_p[i] - t) ** 2) < 4.0)
        us.append(pz_velocity(obs.x_p[i], u, ctx.hp.R_PZ, ctx.hp.v_p_max, period))
    return jnp.stack(us)


# ------------------------------------------------------------------------------------ param
def _param_act(key, state, obs, params, ctx):
    th = params["theta"]
    a = jnp.deg2rad(90.0 * jnp.tanh(th[0]))
    b = 12.0 * jnp.tanh(th[1]) - 3.0
    c = jax.nn.sigmoid(th[2] - 3.0)
    g = 2.0 * jax.nn.sigmoid(th[3])
    e, _ = _frame(obs, ctx)
    lat = obs.side * ctx.v_perp
    d = _hunit((1.0 - c) * _rot(lat, -obs.side * a) + c * e, lat)
    targets = []
    for i in range(ctx.k):
        spread = jnp.deg2rad((i - 0.5 * (ctx.k - 1)) * 40.0)
        back = -_rot(d, spread)
        ext = _extent(obs, back)
        targets.append(obs.x_cg + g * obs.v_cg + (ext + ctx.hp.R_min + b) * back)
    return _go(obs, ctx, targets), state


PARAM = register(Policy(
    name="param", init=_init, act=_param_act,
    make_params=lambda k, hp, o: _theta(k, hp, o, PARAM), keys=("theta",),
    doc="4-number station policy in the flock's frame (optimised by jaxflock policy train)"))


# -------------------------------------------------------------------------------------- mlp
def features(obs, ctx, i):
    """The (N_FEATURES,) observation features of pursuer i in the flock's frame."""
    e, l = _frame(obs, ctx)
    rel = obs.x_p[i] - obs.x_cg
    speed = geometry.horizontal_speed(ctx.v_d)
    dx = obs.x_div - obs.x_cg
    lat = geometry.lateral_to_line(obs.x_cg, obs.side, ctx.R_div, ctx.v_d)
    rad = jnp.sqrt(jnp.max(jnp.where(obs.mask, jnp.sum((obs.xT - obs.x_cg[:, None]) ** 2, 0),
                                     0.0)))
    return jnp.stack([jnp.dot(rel, e) / 30.0, jnp.dot(rel, l) / 30.0,
                      jnp.dot(obs.v_cg, e) / speed, jnp.dot(obs.v_cg, l) / speed,
                      jnp.sqrt(jnp.sum(dx[:2] ** 2)) / 100.0, lat / 50.0, rad / 20.0,
                      jnp.dot(ctx.v_hat, e), jnp.dot(ctx.v_hat, l)])


def mlp_forward(theta, f):
    """(N_FEATURES,) -> (2,) with theta packed as W1, b1, W2, b2."""
    F, H = N_FEATURES, HIDDEN
    i = 0
    W1 = theta[i:i + F * H].reshape(F, H); i += F * H
    b1 = theta[i:i + H]; i += H
    W2 = theta[i:i + H * 2].reshape(H, 2); i += H * 2
    b2 = theta[i:i + 2]
    return jnp.tanh(f @ W1 + b1) @ W2 + b2


def _mlp_act(key, state, obs, params, ctx):
    th = params["theta"]
    e, _ = _frame(obs, ctx)
    targets = []
    for i in range(ctx.k):
        o = mlp_forward(th, features(obs, ctx, i).astype(th.dtype))
        lat = obs.side * ctx.v_perp
        back = -_rot(lat, -obs.side * jnp.deg2rad(90.0 * jnp.tanh(o[0])))
        ext = _extent(obs, back)
        targets.append(obs.x_cg + (ext + ctx.hp.R_min + 12.0 * jnp.tanh(o[1]) - 3.0) * back)
    return _go(obs, ctx, targets), state


MLP = register(Policy(
    name="mlp", init=_init, act=_mlp_act,
    make_params=lambda k, hp, o: _theta(k, hp, o, MLP), keys=("theta",),
    doc="MLP station policy (9 flock-frame features -> angle, standoff), plain jax.numpy"))
