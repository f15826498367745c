"""Scenario kinds: what one scenario of a sweep is.

A kind is a small object the engine is generic over:

- ``parameters()`` -> {name: description}: every key a spec may fix or vary;
- ``defaults()`` -> {name: value}: the value of each key a spec leaves alone;
- ``check_value(key, value)``, ``coerce(key, value)``, ``check_config(dict)``,
  ``check_row(row)``: validation, each raising ParameterError with one clear message;
- ``make_config(config, n_max)`` -> a frozen, hashable static config for one bucket;
- ``build(row, cfg)`` -> one scenario's inputs, a pytree of NumPy arrays of fixed shapes
  (birds padded to ``cfg.n_max`` with a mask);
- ``run(key, inputs, cfg)`` -> {metric: scalar}: pure, traceable; the engine jit(vmap)s it
  once per bucket.

``FlockKind`` (``kind = "flock"``) is a flock flown alone: the physics of eqs. (1)-(4) from a
perturbed lattice, with final radius, connected components and velocity-consensus error. The
herding kind (the default) lives in ``jaxflock.sweep.herding_kind``.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock.integrate import step_T
from jaxflock.params import DEFAULT_V_D, FlockParams, PAPER_TABLE_I, ParameterError, parse_graph
from jaxflock import flocks, metrics, validate
from jaxflock.validate import check_number

__all__ = ["FlockKind", "FlockKindConfig", "FLOCK_FIELDS", "flock_params_from_row",
           "check_flock_value"]

#: FlockParams scalar fields a spec can set (v_d is a 3-list).
FLOCK_FIELDS = ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com", "R_fear", "R_agg")
SHAPES = ("dense", "linear")


def check_flock_value(key: str, value: Any) -> bool:
    """Validate a FlockParams key (True if the key is a flock key)."""
    if key in FLOCK_FIELDS:
        v = check_number(key, value)
        if key in ("k_g", "R_safe", "R_com", "R_fear", "R_agg") and v <= 0:
            raise ParameterError(f"{key} must be > 0")
        if v < 0:
            raise ParameterError(f"{key} must be >= 0")
        return True
    if key == "v_d":
        if not (isinstance(value, list) and len(value) == 3):
            raise ParameterError("v_d must be a list of 3 numbers (m/s)")
        for c in value:
            check_number("v_d", c)
        return True
    return False


def flock_params_from_row(row: dict) -> FlockParams:
    """FlockParams (Table I with the row's overrides) as float64 NumPy leaves; validated."""
    over = {k: float(row[k]) for k in FLOCK_FIELDS if k in row}
    p = FlockParams.paper(v_d=tuple(row.get("v_d", DEFAULT_V_D)), **over)
    return FlockParams(**{f: np.asarray(getattr(p, f), dtype=np.float64)
                          for f in FlockParams.field_names()})


@dataclasses.dataclass(frozen=True)
class FlockKindConfig:
    """Static config of a flock-only scenario: bird axis, loop length, step, integrator, graph."""

    n_max: int
    steps: int
    dt: float
    integrator: str = "euler"
    graph: str = "undirected"


@functools.lru_cache(maxsize=256)
def _lattice(shape: str, n: int, spacing: float, n_max: int):
    if shape == "dense":
        x, mask = flocks.dense(n, spacing, n_max=n_max)
    else:
        x, mask = flocks.linear(n, spacing, n_max=n_max)
    x.setflags(write=False)
    mask.setflags(write=False)
    return x, mask


class FlockKind:
    """A flock flown alone for ``t`` seconds (no pursuer) from a keyed, perturbed lattice.

    Parameters: the FlockParams fields, ``v_d`` (3-list, m/s), ``n`` (birds), ``shape``
    (``dense`` hexagonal patch | ``linear`` line), ``spacing`` (m), ``sigma`` (m, std of the
    keyed position perturbation). Config: ``t`` (s), ``dt`` (s), ``integrator``, ``graph``.
    The velocities start at v_d plus keyed noise of std ``sigma_v``: with the undirected graph
    the pair terms of eq. (4) cancel in the sum over birds, so v_cg - v_d decays as
    exp(-k_g t) exactly ((1 - k_g dt)^steps for semi-implicit Euler): a check of the physics.
    Metrics: ``initial_radius_m``, ``final_radius_m`` (eq. 3), ``n_components`` (R_com graph
    at the end), ``fragmented``, ``initial_v_cg_error_mps``, ``v_cg_error_mps`` (||v_cg - v_d|| at 0 and at the end),
    ``least_pair_distance_m``, ``sim_time_s``.
    """

    name = "flock"
    supports_dpmin = False

    def parameters(self) -> dict[str, str]:
        d = {k: f"FlockParams.{k} (eq. 4-5)" for k in FLOCK_FIELDS}
        d.update(v_d="preferred velocity (3,) m/s", n="birds", shape="dense | linear",
                 spacing="initial spacing, m", sigma="keyed position perturbation std, m",
                 sigma_v="keyed velocity perturbation std, m/s")
        return d

    def defaults(self) -> dict[str, Any]:
        d: dict[str, Any] = dict(PAPER_TABLE_I)
        d.update(v_d=list(DEFAULT_V_D), n=16, shape="dense", spacing=5.0, sigma=0.5, sigma_v=0.0)
        return d

    def coerce(self, key, value):
        return int(round(value)) if key == "n" else value

    def check_value(self, key, value):
        if check_flock_value(key, value):
            return
        if key == "n":
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ParameterError("n must be an integer >= 1")
        elif key == "shape":
            if value not in SHAPES:
                raise ParameterError(f"shape must be one of {', '.join(SHAPES)}")
        elif key in ("spacing", "sigma", "sigma_v"):
            v = check_number(key, value)
            if v < 0 or (key == "spacing" and v == 0):
                raise ParameterError(f"{key} must be > 0" if key == "spacing"
                                     else f"{key} must be >= 0")

    def check_config(self, config: dict) -> dict:
        out = dict(t=60.0, dt=0.05, integrator="euler", graph="undirected")
        for k, v in config.items():
            if k not in out:
                raise ParameterError(f"unknown key {k!r} (known: {', '.join(out)})")
            out[k] = v
        for k in ("t", "dt"):
            if check_number(k, out[k]) <= 0:
                raise ParameterError(f"{k} must be > 0")
        if out["integrator"] not in ("euler", "rk4"):
            raise ParameterError("integrator must be 'euler' or 'rk4'")
        parse_graph(out["graph"])
        return out

    def check_row(self, row: dict):
        flock_params_from_row(row)

    def step_model(self, row: dict, cfg: FlockKindConfig) -> dict[str, Any]:
        """``validate.step_limit``'s arguments for a row under ``cfg`` (no pursuer)."""
        p = flock_params_from_row(row)
        return dict(n=int(row["n"]), k_s=float(p.k_s), k_a=float(p.k_a), k_g=float(p.k_g),
                    R_safe=float(p.R_safe), R_com=float(p.R_com), integrator=cfg.integrator)

    def make_config(self, config: dict, n_max: int) -> FlockKindConfig:
        return FlockKindConfig(n_max=int(n_max), steps=int(round(config["t"] / config["dt"])),
                               dt=float(config["dt"]), integrator=config["integrator"],
                               graph=config["graph"])

    def build(self, row: dict, cfg: FlockKindConfig):
        x0, mask = _lattice(row["shape"], int(row["n"]), float(row["spacing"]), cfg.n_max)
        return dict(p=flock_params_from_row(row), x0=x0, mask=mask,
                    sigma=np.float64(row["sigma"]), sigma_v=np.float64(row["sigma_v"]))

    def run(self, key, inputs, cfg: FlockKindConfig):
        p, mask = inputs["p"], inputs["mask"]
        x0 = inputs["x0"]
        k_x, k_v = jax.random.split(key)
        noise = inputs["sigma"] * jax.random.normal(k_x, x0.shape, x0.dtype)
        noise = noise.at[:, 2].set(0.0)  # planar perturbation, as flocks.perturb
        x0 = jnp.where(mask[:, None], x0 + noise, x0)
        v_d = jnp.asarray(p.v_d, x0.dtype)
        dv0 = inputs["sigma_v"] * jax.random.normal(k_v, x0.shape, x0.dtype)
        dv0 = dv0.at[:, 2].set(0.0)
        v0 = jnp.where(mask[:, None], v_d[None, :] + dv0, 0.0)

        def body(carry, _):
            xT, vT = carry
            xT, vT, _ = step_T(xT, vT, None, None, p, cfg.dt, mask, cfg.graph, cfg.integrator)
            return (xT, vT), None

        (xT, vT), _ = jax.lax.scan(body, (x0.T, v0.T), None, length=cfg.steps)
        x, v = xT.T, vT.T
        w = mask.astype(x.dtype)

        def v_err(vv):
            v_cg = jnp.sum(vv * w[:, None], axis=0) / jnp.maximum(jnp.sum(w), 1.0)
            dv = v_cg - v_d
            return jnp.sqrt(jnp.sum(dv * dv))

        comps = metrics.n_components(x, p.R_com, mask)
        return dict(
            initial_radius_m=metrics.radius(x0, mask),
            final_radius_m=metrics.radius(x, mask),
            n_components=comps,
            fragmented=comps > 1,
            initial_v_cg_error_mps=v_err(v0),
            v_cg_error_mps=v_err(v),
            least_pair_distance_m=metrics.least_pair_distance(x, mask),
            sim_time_s=jnp.asarray(cfg.steps * cfg.dt, x.dtype),
        )


def check_rows(spec, kind, n_big: int, rows) -> None:
    """Every distinct row's policy parameters (``kind.check_policy``) and dt against the
    explicit step's stability limit for its gains (``validate.check_step``)."""
    if not hasattr(kind, "step_model"):
        return
    cfg = kind.make_config(dict(spec.config), n_big)
    for row in rows.drop(columns=["scenario_id", "bucket"]).to_dict("records"):
        try:
            if hasattr(kind, "check_policy"):
                kind.check_policy(row, cfg)
            validate.check_step(f"{spec.source}: [config] dt", float(cfg.dt),
                                **kind.step_model(row, cfg))
        except ParameterError as exc:
            vals = ", ".join(f"{k}={row[k]!r}" for k in spec.varied if k in row)
            raise ParameterError(exc.args[0] + (f" (scenario {vals})" if vals else "")) from None
