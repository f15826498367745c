"""The herding scenario kind (the default of ``[sweep] kind``): one m-waypoint herding run
(Algorithms 1-2 on the flock of eqs. 1-5) per scenario, through ``jaxflock.herding``.

Parameters a spec may fix or vary:

- the flock: every FlockParams field (``k_s k_a k_g k_p R_safe R_com R_fear R_agg``, ``v_d``);
- the herder: every HerdParams field (``R_PZ s tau_e t_samp_max delta_w R_min eps_fly v_p_max``
  ...); ``R_min = "R_agg"`` ties the approach bound to the row's R_agg (Fig. 17-18);
- the initial condition: ``n``, ``shape`` (dense | linear), ``start_distance`` (m),
  ``lateral_offset`` (m), ``spacing`` (m), ``sigma`` (m), ``relax_t`` (s),
  ``linear_angle_deg``, ``pursuer_ahead`` (m, pursuer start ahead of the CG along v_d).

tau_f, the flight time between waypoints, is an outcome of the geometry and of the pursuer's
speed, not an input: sweep it through ``v_p_max`` and ``tau_e`` and read the measured ratio
``tau_f_s / tau_e_s`` from the results.

Config (static): the HerdConfig fields (``dt m n_samples block integrator graph frag_every``)
and ``t_max`` (s; steps = t_max / dt). The trajectory is never recorded in a sweep.

Building: the flock of a row is made once (perturbed with the row's ``seed``, relaxed) and cached
by everything but the start distance; a row's start distance translates the cached flock and
pursuer along v_d. So a D_p,min search builds one flock per scenario, not one per candidate.
"""
from __future__ import annotations

import dataclasses
import functools
import math
from typing import Any

import numpy as np

from jaxflock.params import ParameterError, DEFAULT_V_D, PAPER_TABLE_I
from jaxflock.sweep.kinds import FLOCK_FIELDS, check_flock_value, flock_params_from_row, _number

__all__ = ["HerdingKind", "herding_available"]

IC_KEYS = dict(n=16, shape="dense", start_distance=400.0, lateral_offset=0.0, spacing=0.0,
               sigma=0.5, relax_t=-1.0, linear_angle_deg=0.0, pursuer_ahead=30.0)
#: the reference start distance of the cached flock (a row translates it to its own)
_D_REF = 100.0


def herding_available() -> str | None:
    """None if ``jaxflock.herding`` provides the interface, else the reason it does not."""
    try:
        import jaxflock.herding as h
    except Exception as exc:  # noqa: BLE001 - report any import failure in one line
        return f"jaxflock.herding cannot be imported ({type(exc).__name__}: {exc})"
    missing = [n for n in ("HerdParams", "HerdConfig", "make_scenario", "herd") if not hasattr(h, n)]
    if missing:
        return f"jaxflock.herding lacks {', '.join(missing)} (issue 3 not merged yet)"
    return None


def _herd():
    why = herding_available()
    if why:
        raise ParameterError(f"the herding kind is unavailable: {why}")
    import jaxflock.herding as h

    return h


@functools.lru_cache(maxsize=4096)
def _base_scenario(frozen: tuple, n_max: int):
    """make_scenario at the reference start distance, cached by the row minus start_distance."""
    h = _herd()
    row = dict(frozen)
    p = flock_params_from_row(row)
    hp = h.HerdParams.calibrated(**_herd_values(row, h))
    kw = {}
    if row["spacing"] > 0:
        kw["spacing"] = float(row["spacing"])
    if row["relax_t"] >= 0:
        kw["relax_t"] = float(row["relax_t"])
    sc = h.make_scenario(p, hp, n=int(row["n"]), shape=row["shape"], start_distance=_D_REF,
                         seed=int(row["seed"]), cfg=h.HerdConfig(n_max=n_max),
                         lateral_offset=float(row["lateral_offset"]), sigma=float(row["sigma"]),
                         pursuer_offset=(float(row["pursuer_ahead"]), 0.0, 0.0),
                         linear_angle_deg=float(row["linear_angle_deg"]), **kw)
    return _as_numpy(sc)


def _as_numpy(tree):
    import jax

    def conv(a):
        a = np.asarray(a)
        if a.dtype.kind == "f":
            a = a.astype(np.float64)
        a.setflags(write=False)
        return a

    return jax.tree_util.tree_map(conv, tree)


def _herd_values(row: dict, h) -> dict[str, float]:
    out = {}
    for k in h.HerdParams.field_names():
        if k in row:
            v = row[k]
            if k == "R_min" and v == "R_agg":
                v = row.get("R_agg", PAPER_TABLE_I["R_agg"])
            out[k] = float(v)
    return out


class HerdingKind:
    """One herding run per scenario (see the module docstring)."""

    name = "herding"
    supports_dpmin = True

    def _fields(self):
        h = _herd()
        return h, tuple(h.HerdParams.field_names())

    def parameters(self) -> dict[str, str]:
        h, herd_fields = self._fields()
        d = {k: f"FlockParams.{k}" for k in FLOCK_FIELDS}
        d["v_d"] = "preferred velocity (3,) m/s"
        d.update({k: f"HerdParams.{k}" for k in herd_fields})
        d.update({k: "initial condition" for k in IC_KEYS})
        return d

    def defaults(self) -> dict[str, Any]:
        h, herd_fields = self._fields()
        d: dict[str, Any] = dict(PAPER_TABLE_I)
        d["v_d"] = list(DEFAULT_V_D)
        hp = h.HerdParams.calibrated()
        d.update({k: float(np.asarray(getattr(hp, k))) for k in herd_fields})
        d.update(IC_KEYS)
        return d

    def coerce(self, key, value):
        return int(round(value)) if key == "n" else value

    def check_value(self, key, value):
        if check_flock_value(key, value):
            return
        if key == "R_min" and value == "R_agg":
            return
        if key == "n":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError("n must be an integer >= 1")
        elif key == "shape":
            if value not in ("dense", "linear"):
                raise ParameterError("shape must be dense or linear")
        elif key == "start_distance":
            if _number(key, value) <= 0:
                raise ParameterError("start_distance must be > 0 (m)")
        elif key in IC_KEYS or key in self._fields()[1]:
            _number(key, value)

    def check_config(self, config: dict) -> dict:
        h = _herd()
        allowed = {f.name for f in dataclasses.fields(h.HerdConfig)} - {"n_max", "stride", "steps"}
        allowed |= {"t_max"}
        out = dict(config)
        for k in out:
            if k not in allowed:
                raise ParameterError(f"unknown key {k!r} (known: {', '.join(sorted(allowed))})")
        out.setdefault("t_max", 1000.0)
        if _number("t_max", out["t_max"]) <= 0:
            raise ParameterError("t_max must be > 0 (s)")
        self.make_config(out, 8)  # HerdConfig validates the rest
        return out

    def check_row(self, row: dict):
        h = _herd()
        flock_params_from_row(row)
        h.HerdParams.calibrated(**_herd_values(row, h))

    def make_config(self, config: dict, n_max: int):
        h = _herd()
        kw = {k: v for k, v in config.items() if k != "t_max"}
        dt = float(kw.get("dt", h.HerdConfig().dt))
        return h.HerdConfig(n_max=int(n_max), steps=max(1, int(round(config["t_max"] / dt))),
                            stride=0, **kw)

    def R_div(self, row: dict) -> float:
        """R_div = R_PZ + s (Section II-C), m."""
        return float(row["R_PZ"]) + float(row["s"])

    def build(self, row: dict, cfg):
        keys = [k for k in self.defaults() if k != "start_distance"] + ["seed"]
        frozen = tuple((k, tuple(row[k]) if isinstance(row[k], list) else row[k]) for k in keys)
        sc = _base_scenario(frozen, int(cfg.n_max))
        v_d = np.asarray(sc.flock.v_d, dtype=np.float64)
        vh = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
        shift = (_D_REF - float(row["start_distance"])) * vh
        mask = np.asarray(sc.mask, bool)
        return sc.replace(x0=np.where(mask[:, None], sc.x0 + shift[None, :], 0.0),
                          x_p0=sc.x_p0 + shift)

    def run(self, key, inputs, cfg):
        import jax.numpy as jnp

        h = _herd()
        summary, _ = h.herd(key, inputs, cfg)
        return {k: jnp.asarray(v) for k, v in summary.items() if jnp.ndim(v) == 0}
