"""Evasion-response models: how the birds react to the pursuer (eq. 5 and alternatives).

The paper's eq. (5) is one guess at a flock's response and the paper itself says it "needs to be
refined". Each model here is a pure function of the birds-last state; the kind is static (a
string, part of the compiled program), its parameters a traced pytree ``ResponseParams`` (vmap
and differentiate over them), and what it needs across steps lives in the rollout's carry
(``delayed``: a ring buffer of pursuer states) or is drawn once per scenario (``heterogeneous``:
per-bird multipliers). ``KINDS`` is the one registry.

- ``paper``: eq. (5), ``k_p H`` with H = r/||r||^3 inside R_fear when the pursuer approaches
  (r . rdot < 0). Calls ``dynamics.evasion_T`` with the same expression as before this module
  existed, so its numbers are bit-identical.
- ``saturated``: eq. (5) with the evasive acceleration clipped to a disc of radius a_max
  (m/s^2): ``k_p H min(1, a_max / ||k_p H||)``. Birds cannot accelerate without limit; a bird's
  sustained linear acceleration is a few m/s^2 (a pigeon's take-off peaks near 1 g), so eq. (5)'s
  unbounded ``k_p / ||r||^2`` (10 m/s^2 at 1 m) overstates the reaction close to the pursuer.
- ``delayed``: eq. (5) evaluated on the pursuer state tau_r seconds ago (a reaction delay; bird
  startle latencies are 0.1-0.3 s, tracking the pursuer's course takes longer). The rollout keeps
  a ring buffer of ``buffer_length(tau_max, dt)`` pursuer (position, velocity) pairs in its scan
  carry (static length) and reads slot ``round(tau_r / dt)`` back (clipped to the buffer;
  tau_r = 0 reads the current state, bit-identical to ``paper``). Before t = 0 the pursuer is taken
  to have hovered at its start position.
- ``smooth``: eq. (5) with both switches replaced by logistic fall-offs,
  ``H = r/||r||^3 * sigmoid((R_fear - ||r||) / width) * sigmoid(-(r . rdot / ||r||) / rate_width)``
  (width in m, rate_width in m/s: the second factor acts on the range rate). The response is a
  C-infinity function of the state (away from the distance floor shared with eq. 5), so gradients
  with respect to the state and to the parameters exist everywhere; as width, rate_width -> 0 it
  tends to eq. (5) at every state off the two switching surfaces.
- ``heterogeneous``: eq. (5) with per-bird gains and radii, ``k_p,i = k_p exp(spread z_i)``,
  ``R_fear,i = R_fear exp(spread_R z_i)``, z_i ~ N(0, 1) drawn once per scenario from the
  scenario's key (``draw_birds``). The same z drives both, so a bird with z < 0 is bold (weaker,
  later reaction) and one with z > 0 timid: with spread = 0.5 about one bird in six reacts with
  less than 0.61 k_p and one in six with more than 1.65 k_p (log-normal, median the paper's).
  Padded birds get multiplier 1 (and are masked out anyway).
- ``escape``: what a bird does when the pursuer comes too close (Section II-B: inside R_agg a
  bird out-manoeuvres the pursuer by turning or climbing rapidly; Figs. 11-12: a fast, close
  approach makes egrets dive and carry on). Wherever eq. (5) acts (within R_fear, closing), a
  blend b = clip((R_esc_eff - ||r||) / esc_width, 0, 1) with R_esc_eff = R_esc + esc_time
  max(0, -range rate) moves the response from the horizontal push to a vertical escape:
  ``(1 - b) k_p H + b a_esc s e_up``, s = +1 (climb) when the bird is above the pursuer, else
  -1 (dive). So the push weakens as the pursuer presses inside R_esc, and a fast approach
  starts the escape earlier; once relieved, eq. (4)'s k_g term (v_d is level) and cohesion bring
  the bird back to the flock's altitude. The defaults (R_esc = 7 m, esc_width = 3 m) put Fig.
  17's approach bound R_min = R_agg = 5 m inside the band (b = 2/3 there: a third of eq. 5's
  push), so a pursuer that hugs the bound pays for it in the physics.
- ``stress``: eq. (5) plus what persistent pressure does (Section V-B: the pursuer pulses
  because persistent pressure deforms the flock, and over-stressed birds make aggressive
  manoeuvres that fragment it). Each bird carries a stress level s_i (s), which grows at rate 1
  while the pursuer is within R_fear of it and relaxes with time constant tau_s:
  ds_i/dt = [||r_pi|| < R_fear] - s_i / tau_s (the world integrates it with the flock: its
  scan carry holds s; ``stress_step``). Above s_th the bird breaks through: it stops evading
  and makes for its destination (as Fig. 12's egrets "continue to fly to their destination"),
  blended in over s_w, ``(1 - b) k_p H + b a_bolt v_hat``, b = clip((s_i - s_th) / s_w, 0, 1),
  v_hat the horizontal unit vector of v_d. (A bolt directly away from the pursuer, the first
  reading, was measured to help the herder: it pushes the bird the way the pursuer pushes, and
  cut m-waypoint's D_p,min of a 5-bird flock from 162 m to 60 m; see docs/model.md.)
  Continuous exposure reaches s_th
  after -tau_s ln(1 - s_th / tau_s) = 33 s with the defaults (tau_s = 30 s, s_th = 20 s); a
  pursuer that pushes half the time holds s below tau_s / 2 = 15 s and never triggers it. The
  break-through (a_bolt = 1 m/s^2: with eq. 4's k_g = 0.2 1/s a bird at full stress cruises
  at ||v_d|| + a_bolt / k_g = 6 m/s) leaves the flock that the pursuer pushes aside, towards the
  PZ: fragmentation or a failed diversion, both of which fail the run.
- ``escape+stress``: both at once (the close-range escape of ``escape`` and the break-through of
  ``stress``, with their parameters): ``(1 - b) E + b a_bolt v_hat`` with E the ``escape``
  response and b the stress blend. The evaluation protocols' close-range bird: pressing inside R_esc
  weakens the push, pressing without pause makes birds bolt.

Wind is not a response model: see ``jaxflock.wind``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import struct
from jaxflock.dynamics import DISTANCE_FLOOR, evasion_T
from jaxflock.params import ParameterError, numeric_overrides

__all__ = ["KINDS", "ResponseParams", "Response", "make", "evasive_acceleration_T", "draw_birds",
           "stress_step", "STRESS_KINDS",
           "buffer_length", "delay_steps", "buffer_init", "buffer_push_read", "BIRD_KEY"]

KINDS = ("paper", "saturated", "delayed", "smooth", "heterogeneous", "escape", "stress",
         "escape+stress")
#: the kinds whose birds carry a stress level (the world integrates it: ``stress_step``)
STRESS_KINDS = ("stress", "escape+stress")
#: fold_in constant of the heterogeneous draw (herd's other draws use 0..n_blocks and 2**31 - 1)
BIRD_KEY = 2**31 - 2


@struct.dataclass
class ResponseParams:
    """Parameters of the response models (traced; a model reads only its own).

    Attributes:
      a_max: ``saturated``: bound on ||k_p H||, m/s^2.
      tau_r: ``delayed``: reaction delay, s (rounded to whole steps, at most the buffer's tau_max).
      width: ``smooth``: fall-off width at R_fear, m.
      rate_width: ``smooth``: fall-off width of the approach condition on the range rate, m/s.
      spread: ``heterogeneous``: log-standard deviation of the per-bird k_p multiplier.
      spread_R: ``heterogeneous``: log-standard deviation of the per-bird R_fear multiplier.
      R_esc: ``escape``: radius inside which the escape takes over from the push, m.
      esc_width: ``escape``: width of the blend from push to escape, m.
      esc_time: ``escape``: the band widens by esc_time x the approach speed, s.
      a_esc: ``escape``: vertical acceleration of the climb or dive, m/s^2.
      tau_s: ``stress``: relaxation time of a bird's stress, s.
      s_th: ``stress``: stress above which a bird bolts, s (of exposure).
      s_w: ``stress``: width of the blend into the bolt, s.
      a_bolt: ``stress``: acceleration of an over-stressed bird along v_d (its break-through
        towards its destination), m/s^2.
    """

    a_max: Any
    tau_r: Any
    width: Any
    rate_width: Any
    spread: Any
    spread_R: Any
    R_esc: Any = 7.0
    esc_width: Any = 3.0
    esc_time: Any = 1.0
    a_esc: Any = 2.0
    tau_s: Any = 30.0
    s_th: Any = 20.0
    s_w: Any = 2.0
    a_bolt: Any = 1.0

    @classmethod
    def defaults(cls, **overrides: float) -> "ResponseParams":
        values = dict(a_max=2.0, tau_r=0.5, width=1.0, rate_width=0.1, spread=0.5, spread_R=0.2,
                      R_esc=7.0, esc_width=3.0, esc_time=1.0, a_esc=2.0, tau_s=30.0,
                      s_th=20.0, s_w=2.0, a_bolt=1.0)
        values = numeric_overrides("response", values, overrides)
        rp = cls(**values)
        rp.validate()
        return rp

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "ResponseParams":
        for f in dataclasses.fields(self):
            v = float(np.asarray(getattr(self, f.name), dtype=float))
            if not math.isfinite(v):
                raise ParameterError(f"response.{f.name} must be finite, got {v}")
            positive = f.name in ("a_max", "width", "rate_width", "R_esc", "esc_width", "tau_s",
                                  "s_w")
            if (v <= 0) if positive else (v < 0):
                raise ParameterError(f"response.{f.name} must be {'> 0' if positive else '>= 0'}"
                                     f", got {v}")
        return self


@struct.dataclass
class Response:
    """A response model bound to one scenario: the static kind, its params, per-bird state.

    ``k_mult``, ``R_mult``: (n,) per-bird multipliers (``heterogeneous``; None otherwise).
    ``stress``: (n,) each bird's stress level, s (``stress``; None: zero, no bird bolts)."""

    params: Any
    k_mult: Any = None
    R_mult: Any = None
    stress: Any = None
    kind: str = struct.static_field(default="paper")

    def acceleration(self, xT, vT, x_p, v_p, p, mask=None):
        """The evasive acceleration term of eq. (4) (k_p H for eq. 5), (3, n)."""
        return evasive_acceleration_T(self.kind, xT, vT, x_p, v_p, p, self.params, mask,
                                      self.k_mult, self.R_mult, self.stress)


def check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise ParameterError(f"response must be one of {', '.join(KINDS)}, got {kind!r}")
    return kind


def make(kind: str, params: ResponseParams, key=None, mask=None) -> Response:
    """The ``Response`` of a scenario: ``heterogeneous`` draws its birds from ``key``."""
    check_kind(kind)
    if kind == "heterogeneous":
        k_mult, R_mult = draw_birds(key, params, mask)
        return Response(params=params, k_mult=k_mult, R_mult=R_mult, kind=kind)
    return Response(params=params, kind=kind)


def draw_birds(key, params: ResponseParams, mask):
    """Per-bird multipliers of ``heterogeneous``: z ~ N(0, 1) from ``fold_in(key, BIRD_KEY)``,
    k_mult = exp(spread z), R_mult = exp(spread_R z); 1 on padded birds. Returns two (n,)."""
    mask = jnp.asarray(mask, bool)
    dtype = jnp.asarray(params.spread).dtype
    dtype = dtype if jnp.issubdtype(dtype, jnp.floating) else jnp.result_type(float)
    z = jax.random.normal(jax.random.fold_in(key, BIRD_KEY), mask.shape, dtype=dtype)
    k_mult = jnp.where(mask, jnp.exp(params.spread * z), 1.0)
    R_mult = jnp.where(mask, jnp.exp(params.spread_R * z), 1.0)
    return k_mult, R_mult


def _saturate(a, a_max):
    """a * min(1, a_max / ||a||) per bird (column), with a double where at ||a|| = 0."""
    n2 = jnp.sum(a * a, axis=0)
    big = n2 > a_max * a_max
    safe = jnp.where(big, n2, 1.0)
    return a * jnp.where(big, a_max * jax.lax.rsqrt(safe), 1.0)[None, :]


def _smooth_T(xT, vT, x_p, v_p, p, rp, mask):
    r = xT - x_p[:, None]
    rdot = vT - v_p[:, None]
    d2 = jnp.sum(r * r, axis=0)
    floor2 = (DISTANCE_FLOOR * jnp.asarray(p.R_safe)) ** 2
    m = jnp.maximum(d2, floor2)  # > 0 everywhere: no division by zero, finite gradients
    inv = jax.lax.rsqrt(m)
    d = m * inv
    g_r = jax.nn.sigmoid((jnp.asarray(p.R_fear) - d) / rp.width)
    rate = jnp.sum(r * rdot, axis=0) * inv  # range rate d||r||/dt, m/s
    g_a = jax.nn.sigmoid(-rate / rp.rate_width)
    h = g_r * g_a * inv * inv * inv
    if mask is not None:
        h = jnp.where(mask, h, 0.0)
    return h[None, :] * r


def _escape_T(xT, vT, x_p, v_p, p, rp, mask):
    """``escape`` (module docstring): (1 - b) k_p H + b a_esc s e_up, birds-last (3, n)."""
    H = evasion_T(xT, vT, x_p, v_p, p, mask)
    r = xT - x_p[:, None]
    rdot = vT - v_p[:, None]
    d2 = jnp.sum(r * r, axis=0)
    floor2 = (DISTANCE_FLOOR * jnp.asarray(p.R_safe)) ** 2
    m = jnp.maximum(d2, floor2)  # > 0: finite gradients at coincidence
    inv = jax.lax.rsqrt(m)
    d = m * inv
    rr = jnp.sum(r * rdot, axis=0)
    active = (d2 < jnp.asarray(p.R_fear) ** 2) & (rr < 0)  # where eq. (5) acts
    if mask is not None:
        active = active & mask
    approach = jnp.maximum(-rr * inv, 0.0)  # closing speed, m/s
    r_eff = rp.R_esc + rp.esc_time * approach
    b = jnp.where(active, jnp.clip((r_eff - d) / rp.esc_width, 0.0, 1.0), 0.0)
    up = jnp.where(r[2] > 0, 1.0, -1.0)  # climb above the pursuer, else dive
    vertical = jnp.zeros_like(H).at[2].set(b * rp.a_esc * up)
    return p.k_p * (1.0 - b)[None, :] * H + vertical


def _stress_T(xT, vT, x_p, v_p, p, rp, mask, stress):
    """``stress`` (module docstring): k_p H, and the break-through of the birds whose stress is
    above s_th, birds-last (3, n)."""
    a = p.k_p * evasion_T(xT, vT, x_p, v_p, p, mask)
    return a if stress is None else _bolt_T(a, p, rp, mask, stress)


def _bolt_T(a, p, rp, mask, stress):
    """The break-through of ``stress`` applied to the response ``a`` (3, n): with b =
    clip((s - s_th) / s_w, 0, 1), (1 - b) a + b a_bolt v_hat (v_hat the horizontal unit vector
    of v_d): an over-stressed bird stops evading and makes for its destination."""
    b = jnp.clip((stress - rp.s_th) / rp.s_w, 0.0, 1.0)
    if mask is not None:
        b = jnp.where(mask, b, 0.0)
    v_d = jnp.asarray(p.v_d, a.dtype)
    h2 = v_d[0] * v_d[0] + v_d[1] * v_d[1]
    ok = h2 > 0
    inv = jnp.where(ok, jax.lax.rsqrt(jnp.where(ok, h2, 1.0)), 0.0)  # double where at 0
    ahead = jnp.stack([v_d[0] * inv, v_d[1] * inv, jnp.zeros_like(inv)])
    return (1.0 - b)[None, :] * a + (b * rp.a_bolt)[None, :] * ahead[:, None]


def stress_step(stress, xT, x_p, p, rp, dt, mask=None):
    """One explicit step of ds/dt = [||r_pi|| < R_fear] - s / tau_s for every bird (n,), with
    ``x_p`` (3,) or (k, 3) (any pursuer within R_fear exposes the bird)."""
    x_p = jnp.asarray(x_p).reshape(-1, 3)
    near = jnp.zeros(xT.shape[-1], bool)
    for i in range(x_p.shape[0]):
        r = xT - x_p[i][:, None]
        near = near | (jnp.sum(r * r, axis=0) < jnp.asarray(p.R_fear) ** 2)
    s = stress + dt * (near.astype(stress.dtype) - stress / rp.tau_s)
    return s if mask is None else jnp.where(mask, s, 0.0)


def evasive_acceleration_T(kind, xT, vT, x_p, v_p, p, rp, mask=None, k_mult=None, R_mult=None,
                           stress=None):
    """The evasion term of eq. (4) under response model ``kind`` (static), birds-last (3, n).

    ``paper`` and ``delayed`` are eq. (5) (``delayed`` gets the delayed pursuer state from the
    rollout). See the module docstring for each model."""
    if kind in ("paper", "delayed"):
        return p.k_p * evasion_T(xT, vT, x_p, v_p, p, mask)
    if kind == "saturated":
        return _saturate(p.k_p * evasion_T(xT, vT, x_p, v_p, p, mask), rp.a_max)
    if kind == "smooth":
        return p.k_p * _smooth_T(xT, vT, x_p, v_p, p, rp, mask)
    if kind == "heterogeneous":
        ph = p.replace(R_fear=p.R_fear * R_mult)
        return (p.k_p * k_mult)[None, :] * evasion_T(xT, vT, x_p, v_p, ph, mask)
    if kind == "escape":
        return _escape_T(xT, vT, x_p, v_p, p, rp, mask)
    if kind == "stress":
        return _stress_T(xT, vT, x_p, v_p, p, rp, mask, stress)
    if kind == "escape+stress":
        a = _escape_T(xT, vT, x_p, v_p, p, rp, mask)
        return a if stress is None else _bolt_T(a, p, rp, mask, stress)
    raise ValueError(f"unknown response kind {kind!r}")


# --- the reaction delay's ring buffer (static length, in the rollout's scan carry) -------------

def buffer_length(tau_max: float, dt: float) -> int:
    """Slots of the delay buffer for delays up to ``tau_max`` s at step ``dt`` (static)."""
    return int(round(float(tau_max) / float(dt))) + 1


def delay_steps(rp: ResponseParams, dt: float, length: int):
    """round(tau_r / dt) clipped to [0, length - 1] (int32, traced)."""
    d = jnp.round(jnp.asarray(rp.tau_r) / dt).astype(jnp.int32)
    return jnp.clip(d, 0, length - 1)


def buffer_init(x_p, length: int):
    """(buf, ptr): every slot the pursuer hovering at x_p. buf is (length, 6) = (x_p, v_p)."""
    x_p = jnp.asarray(x_p)
    row = jnp.concatenate([x_p, jnp.zeros_like(x_p)])
    return jnp.tile(row[None, :], (length, 1)), jnp.zeros((), jnp.int32)


def buffer_push_read(buf, ptr, x_p, v_p, d):
    """Write the current (x_p, v_p) at ``ptr``, read the state ``d`` steps back.

    Returns (buf, next ptr, x_seen, v_seen); d = 0 returns the current state exactly."""
    length = buf.shape[0]
    buf = jax.lax.dynamic_update_index_in_dim(buf, jnp.concatenate([x_p, v_p]), ptr, axis=0)
    row = jax.lax.dynamic_index_in_dim(buf, (ptr - d) % length, axis=0, keepdims=False)
    return buf, (ptr + 1) % length, row[:3], row[3:]
