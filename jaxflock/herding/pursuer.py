"""Algorithm 1's two motions of the pursuer, FLY and ENGAGE, and the engagement abort test: the
policies' shared motion layer (m-waypoint, hold, drive, param and mlp all reach their targets
with ``command``). Its floats are ``MotionParams`` (traced, ``Scenario.motion``); the world's
bounds it reads (R_min, v_p_max) are ``HerdParams``'.

Both are planned in the flock's frame (the CG moves at v_cg, the birds roughly with it) and
return a world-frame velocity command u_p (eq. 14: x_p' = u_p) with ||u_p|| <= v_p_max.

FLY (fastest path, Section V-C): head for the node at the largest relative speed the speed limit
allows, slowing down in the last metres (arrival gain ``k_arrive``), with an artificial potential
field that keeps the pursuer out of R_min of every bird. Inside the buffer R_min + ``fly_margin``
the field (i) removes the component of the heading that points into the flock (so the pursuer
slides round the flock instead of cutting through it, with a tangential bias k x n when the node
is straight behind the flock) and (ii) adds a repulsion growing linearly to ``k_rep`` m/s at R_min.

ENGAGE (virtual leader): hold the node's position relative to x_cg, u_p = v_cg + k_hold (target -
x_p), with the same repulsion below R_min + ``engage_margin`` so that a flock deforming towards the
pursuer does not pull it inside the approach bound. Eq. (5) is applied unchanged: the evasion is on
only while a bird and the pursuer close on each other, so it switches on and off around r.rdot = 0
while the pursuer holds station.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax.numpy as jnp
import numpy as np

from jaxflock import struct
from jaxflock.errors import ParameterError
from jaxflock.herding.switches import (DEFAULT_SWITCHES, SWITCHES, calibrated_values,
                                       check_scalars, switch_code)

__all__ = ["MotionParams", "fly", "engage", "engage_abort", "clip_speed", "repulsion",
           "outside_gate", "command", "GATE_TOL", "CLEAR_TOL"]


@struct.dataclass
class MotionParams:
    """Floats of the pursuer's motion primitives FLY and ENGAGE (m, m/s, 1/s). All traced.

    Attributes:
      fly_margin: FLY potential-field buffer beyond R_min, m.
      engage_margin: ENGAGE repulsion buffer beyond R_min, m.
      k_rep: potential-field repulsion speed at R_min, m/s.
      k_hold: ENGAGE station-keeping gain, 1/s.
      k_arrive: FLY arrival gain (relative speed <= k_arrive * distance), 1/s.
      fly_path: FLY between waypoints: 0 ``inside`` (slide round the flock at the node's own
        clearance clipped to [R_min, R_min + fly_margin]: the pursuer stays within R_fear of
        the flock and keeps pushing), 1 ``outside`` (leave to R_fear + ``fly_fear_margin`` of
        every bird, slide round the flock at that level, enter only towards the next node: the
        entry is ENGAGE, the node's tau_e runs from the arrival; docs/interpretations.md).
      fly_fear_margin: ``fly_path = outside``: the level beyond R_fear the pursuer keeps, m.
    """

    fly_margin: Any
    engage_margin: Any
    k_rep: Any
    k_hold: Any
    k_arrive: Any
    fly_path: Any = DEFAULT_SWITCHES["fly_path"]
    fly_fear_margin: Any = 1.0

    @classmethod
    def calibrated(cls, **overrides: float) -> "MotionParams":
        """The calibrated defaults of docs/parameters.md; keyword overrides win."""
        values = calibrated_values(
            dict(fly_margin=2.0, engage_margin=0.5, k_rep=2.0, k_hold=2.0, k_arrive=1.0,
                 fly_path=DEFAULT_SWITCHES["fly_path"], fly_fear_margin=1.0),
            overrides, "MotionParams")
        return cls(**values).validate()

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "MotionParams":
        """Check concrete values; raise ``ParameterError`` naming the first bad field."""
        vals = check_scalars(self, self.field_names())
        for name in ("k_hold", "k_arrive"):
            if vals[name] <= 0:
                raise ParameterError(f"{name} must be > 0, got {vals[name]}")
        for name in ("fly_margin", "engage_margin", "k_rep", "fly_fear_margin"):
            if vals[name] < 0:
                raise ParameterError(f"{name} must be >= 0, got {vals[name]}")
        for name in SWITCHES:
            if name in vals:
                switch_code(name, vals[name])
        return self

#: width (m) of the band above the sliding level over which the FLY field builds up
_BAND = 1.0
#: ``fly_path = outside``: the node's entry gate is a ball about the node of radius
#: (R_fear + fly_fear_margin - the node's clearance) + GATE_TOL, m (the level set's nearest
#: point to the node lies on that radius; the tolerance covers the level set's curvature)
GATE_TOL = 1.0
#: ``fly_path = outside``: the pursuer counts as outside once its least bird distance is at least
#: R_fear + fly_fear_margin - CLEAR_TOL, m
CLEAR_TOL = 0.5


def _safe_norm(v, axis=-1, keepdims=False):
    n2 = jnp.sum(v * v, axis=axis, keepdims=keepdims)
    ok = n2 > 1e-24
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, n2, 1.0)), 0.0)


def clip_speed(u, v_max):
    """Scale u (3,) down to ||u|| <= v_max."""
    n = _safe_norm(u)
    return u * jnp.minimum(1.0, v_max / jnp.maximum(n, 1e-12))


def repulsion(x_p, x, mask, R_min, R_buf):
    """Potential-field direction and strength from the birds within R_buf of the pursuer.

    Returns (n_hat (3,) unit vector away from the flock (0 when none is near), w in [0, 1+]:
    the largest (R_buf - d_i) / (R_buf - R_min) over the birds, 0 outside the buffer).
    """
    r = x_p[None, :] - x  # from bird to pursuer
    d = _safe_norm(r)
    width = jnp.maximum(R_buf - R_min, 1e-3)
    wi = jnp.where(mask, jnp.clip((R_buf - d) / width, 0.0, None), 0.0)
    unit = r / jnp.maximum(d, 1e-6)[:, None]
    g = jnp.sum((wi * wi)[:, None] * unit, axis=0)
    n_hat = g / jnp.maximum(_safe_norm(g), 1e-12)
    return jnp.where(jnp.max(wi) > 0, 1.0, 0.0) * n_hat, jnp.max(wi)


def _slide(e_hat, n_hat, w, dtype):
    """Heading near the flock. ``w`` = (level + BAND - d) / BAND for the nearest birds: 0 above
    the band, 1 at the sliding level, > 1 below it. The heading blends smoothly (no chattering
    between two modes) from e_hat to its part tangent to the flock's boundary (the inward part
    dropped); when the node is straight behind the flock (small tangent part) it turns
    anticlockwise (k x n, a fixed orientation, so the pursuer never dithers); below the level an
    outward term (w - 1) n brings it back up."""
    inward = jnp.dot(e_hat, n_hat)
    tang = jnp.cross(jnp.asarray([0.0, 0.0, 1.0], dtype), n_hat)
    along = e_hat - jnp.minimum(inward, 0.0) * n_hat
    na = _safe_norm(along)
    bias = jnp.clip((0.5 - na) / 0.5, 0.0, 1.0)
    along = along / jnp.maximum(na, 1e-9) * (1.0 - bias) + bias * tang
    along = along / jnp.maximum(_safe_norm(along), 1e-9)
    ws = jnp.clip(w, 0.0, 1.0)
    d_hat = (1.0 - ws) * e_hat + ws * along + jnp.clip(w - 1.0, 0.0, 1.0) * n_hat
    return d_hat / jnp.maximum(_safe_norm(d_hat), 1e-9)


def fly(x_p, target, x, mask, v_cg, hp, mp):
    """FLY: velocity command (3,) m/s towards ``target`` (3,) around the flock x (n_max, 3);
    ``hp``: the world's HerdParams (R_min, v_p_max), ``mp``: MotionParams.

    The sliding level L is the target's own clearance clipped to [R_min, R_min + fly_margin]:
    the pursuer never goes deeper towards the flock than its node requires, so it can still
    arrive at a node that lies inside the buffer.
    """
    e = target - x_p
    dist = _safe_norm(e)
    e_hat = e / jnp.maximum(dist, 1e-9)
    dt_ = x - target[None, :]
    d_t = jnp.sqrt(jnp.min(jnp.where(mask, jnp.sum(dt_ * dt_, axis=-1), jnp.inf)))
    level = jnp.clip(d_t, hp.R_min, hp.R_min + mp.fly_margin)
    n_hat, w = repulsion(x_p, x, mask, level, level + _BAND)
    d_hat = _slide(e_hat, n_hat, w, x_p.dtype)
    d_hat = d_hat / jnp.maximum(_safe_norm(d_hat), 1e-9)
    # fastest relative speed along d_hat with ||v_cg + s d_hat|| = v_p_max
    vd = jnp.dot(v_cg, d_hat)
    disc = jnp.maximum(vd * vd - jnp.dot(v_cg, v_cg) + hp.v_p_max ** 2, 0.0)
    s_max = -vd + jnp.sqrt(disc)
    s = jnp.minimum(s_max, mp.k_arrive * dist)
    n_rep, w_rep = repulsion(x_p, x, mask, hp.R_min, hp.R_min + mp.engage_margin)
    u = v_cg + s * d_hat + mp.k_rep * w_rep * n_rep
    return clip_speed(u, hp.v_p_max)


def engage(x_p, target, x, mask, v_cg, hp, mp):
    """ENGAGE: hold ``target`` = x_cg + waypoint (3,) relative to the moving CG."""
    n_hat, w = repulsion(x_p, x, mask, hp.R_min, hp.R_min + mp.engage_margin)
    u = v_cg + mp.k_hold * (target - x_p) + mp.k_rep * w * n_hat
    return clip_speed(u, hp.v_p_max)


def engage_abort(x, mask, x_p, R_fear, R_com, abort_frac):
    """Section V-C: abort the engagement when two neighbouring birds of N_p (within R_fear of the
    pursuer) are farther apart than ``abort_frac * R_com`` (they approach the communication radius).

    Each unordered pair is tested once (twice for s = n / 2): bird i against bird i - s
    (cyclically) for s = 1 .. n // 2, an (n // 2, n) table from a static gather instead of the
    (n, n) matrix. The per-pair arithmetic (x_i - x_j, squared, summed over the last axis) is the
    matrix's, so the result is the same at half the cost.
    """
    r = x - x_p[None, :]
    in_np = mask & (jnp.sum(r * r, axis=-1) < R_fear * R_fear)
    n = x.shape[0]
    if n < 2:
        return jnp.asarray(False)
    J = (np.arange(n)[None, :] - np.arange(1, n // 2 + 1)[:, None]) % n  # (n // 2, n)
    dd = x[None, :, :] - x[J]
    d2 = jnp.sum(dd * dd, axis=-1)
    pair = in_np[None, :] & in_np[J] & (d2 <= R_com * R_com)
    return jnp.any(pair & (d2 > (abort_frac * R_com) ** 2))


def _field(unit, d, mask, lo, hi):
    """Direction away from the birds within ``hi`` and the largest (hi - d)/(hi - lo) weight."""
    wi = jnp.where(mask, jnp.clip((hi - d) / jnp.maximum(hi - lo, 1e-3), 0.0, None), 0.0)
    g = jnp.sum((wi * wi)[:, None] * unit, axis=0)
    n_hat = g / jnp.maximum(_safe_norm(g), 1e-12)
    w = jnp.max(wi)
    return jnp.where(w > 0, 1.0, 0.0) * n_hat, w


def outside_gate(x_p, target, x, mask, R_fear, mp):
    """``fly_path = outside``: (least pursuer-bird distance, the node's gate radius), m.

    The pursuer keeps the level L = R_fear + fly_fear_margin from every bird while it flies;
    it may enter (begin the engagement) once within L - (node's clearance) + GATE_TOL of the
    node, having been outside since its last node ended (MWState.clear).
    """
    def least(q):  # least distance from q to a bird; finite gradient at 0 (double where)
        dq = x - q[None, :]
        m2 = jnp.min(jnp.where(mask, jnp.sum(dq * dq, axis=-1), jnp.inf))
        ok = m2 > 0
        return jnp.where(ok, jnp.sqrt(jnp.where(ok, m2, 1.0)), 0.0)

    d_p, d_t = least(x_p), least(target)
    L = R_fear + mp.fly_fear_margin
    return d_p, jnp.maximum(L - d_t, 0.0) + GATE_TOL


def command(x_p, target, x, mask, v_cg, hp, mp, engaged, R_fear=None):
    """FLY or ENGAGE command in one pass over the birds (what the rollout calls).

    Same result as ``engage(...)`` where ``engaged`` else ``fly(...)``; the bird-pursuer
    geometry is computed once and shared by the sliding field and the repulsion.

    ``hp``: the world's HerdParams (R_min, v_p_max); ``mp``: MotionParams. ``R_fear`` given
    (the herder's): ``mp.fly_path`` selects FLY's reading, 0 ``inside`` (the
    above, bit for bit) or 1 ``outside``: the same sliding field with its level at
    L = R_fear + fly_fear_margin (not at the node's clearance), so the pursuer goes round the
    flock where no bird is within R_fear of it; below L - 1 m it heads straight out (away from
    the birds, opening the distance to all of them, so eq. 5 stays off). The entry towards the
    node is ENGAGE's (``outside_gate``, Alg. 1 in policies/mwaypoint.py).
    """
    r = x_p[None, :] - x
    d = _safe_norm(r)
    unit = r / jnp.maximum(d, 1e-6)[:, None]
    n_rep, w_rep = _field(unit, d, mask, hp.R_min, hp.R_min + mp.engage_margin)
    rep = mp.k_rep * w_rep * n_rep
    u_eng = v_cg + mp.k_hold * (target - x_p) + rep
    # FLY
    e = target - x_p
    dist = _safe_norm(e)
    e_hat = e / jnp.maximum(dist, 1e-9)
    dt_ = x - target[None, :]
    d_t = jnp.sqrt(jnp.min(jnp.where(mask, jnp.sum(dt_ * dt_, axis=-1), jnp.inf)))
    level = jnp.clip(d_t, hp.R_min, hp.R_min + mp.fly_margin)
    n_hat, w = _field(unit, d, mask, level, level + _BAND)
    d_hat = _slide(e_hat, n_hat, w, x_p.dtype)
    d_hat = d_hat / jnp.maximum(_safe_norm(d_hat), 1e-9)
    vd = jnp.dot(v_cg, d_hat)
    disc = jnp.maximum(vd * vd - jnp.dot(v_cg, v_cg) + hp.v_p_max ** 2, 0.0)
    s = jnp.minimum(-vd + jnp.sqrt(disc), mp.k_arrive * dist)
    u_fly = v_cg + s * d_hat + rep
    if R_fear is not None:
        L = R_fear + mp.fly_fear_margin
        n_o, w_o = _field(unit, d, mask, L, L + _BAND)
        d_o = _slide(e_hat, n_o, w_o, x_p.dtype)
        deep = jnp.clip(w_o - 1.0, 0.0, 1.0)  # 0 at L, 1 from L - BAND down: straight out
        d_o = (1.0 - deep) * d_o + deep * n_o
        d_o = d_o / jnp.maximum(_safe_norm(d_o), 1e-9)
        vo = jnp.dot(v_cg, d_o)
        disc_o = jnp.maximum(vo * vo - jnp.dot(v_cg, v_cg) + hp.v_p_max ** 2, 0.0)
        u_out = v_cg + (-vo + jnp.sqrt(disc_o)) * d_o + rep
        u_fly = jnp.where(mp.fly_path > 0.5, u_out, u_fly)
    return clip_speed(jnp.where(engaged, u_eng, u_fly), hp.v_p_max)
