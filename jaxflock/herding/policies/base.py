"""The pursuer-policy interface of the herding world and the policy registry.

A policy is a small tuple of pure functions (the gymnax / optax shape). The world
(``jaxflock.herding.world``) owns the flock dynamics, the pursuer kinematics (speed limit, the
approach-bound safety filter, pursuer-pursuer separation), the metrics, the termination and the
summary; the policy owns one decision, the commanded velocity of each of the k pursuers:

    init(key, obs, params, ctx)                  -> state          once, at t = 0
    plan(key, state, obs, params, ctx)           -> state          once per planning block (optional)
    act(key, state, obs, params, ctx)            -> (u (k, 3), state)   once per control period
    after(key, state, obs, params, ctx)          -> state          after the period's dynamics (optional)
    info(state)                                  -> PolicyInfo     what the world records (optional)
    make_params(k, hp, overrides[, values])      -> params pytree  (host side, from --set policy.KEY)
    make_config(values)                          -> static config  (host side; optional)

``key`` is a PRNG key (the world derives it: see world.py), ``state`` any pytree (it lives in the
scan carry and is frozen with the rest once a scenario is done), ``obs`` an ``Observation``,
``params`` a traced pytree (vmap-able over a population; differentiable where the policy is),
``ctx`` a ``Context`` of run constants (not a pytree: passed by closure). The policy kind is
static (``HerdConfig.policy``). ``u`` is the *proposed* velocity: the world clips it to
v_p_max, then passes it through the safety filter at every integration step.

Parameters live with the policy: ``policy.KEY`` overrides (``Policy.keys``) and, for a policy
with a ``group`` of the key table (m-waypoint: ``mwaypoint``), that group's plain keys
(``tau_e``, ``m``): ``make_params`` then gets them as a fourth argument ``values`` ({key:
value}, the resolved run's), and ``make_config(values)`` builds its static config, carried by
``HerdConfig.policy_config`` (a policy reads it as ``ctx.cfg.policy_config``; None: its
defaults). The motion primitives every shipped policy reaches its targets with
(``pursuer.command``) read ``ctx.motion`` (``pursuer.MotionParams``, ``Scenario.motion``), the
world's bounds ``ctx.hp`` (``HerdParams``).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Callable, NamedTuple

import jax.numpy as jnp

from jaxflock import struct
from jaxflock.errors import ParameterError

__all__ = ["Observation", "Context", "Policy", "PolicyInfo", "register", "get", "names",
           "default_info", "parse_overrides", "policy_params", "policy_config"]


@struct.dataclass
class Observation:
    """What a policy sees (built by ``world.observe`` from the true state; the tracker's noisy
    observation replaces that one function).

    Attributes:
      xT, vT: (3, n_max) bird positions (m) and velocities (m/s), birds-last (the world's layout;
        ``xT.T`` is (n_max, 3)); padded columns zero.
      mask: (n_max,) bool, real birds.
      x_cg, v_cg: (3,) centroid position and velocity of the real birds.
      x_p, v_p: (k, 3) pursuer positions and velocities (v_p: the filtered velocity last applied;
        zero at t = 0).
      x_div: (3,) the diversion point on the chosen locus at the CG's altitude.
      side: +1 / -1, the chosen locus (geometry.choose_side). sigma: the objective's sign
        (geometry.sigma0).
      t: time, s.
      block, period: int32 index of the planning block and of the control period within it
        (not batched under vmap: a ``lax.cond`` on them runs only one side).
    """

    xT: Any
    vT: Any
    mask: Any
    x_cg: Any
    v_cg: Any
    x_p: Any
    v_p: Any
    x_div: Any
    side: Any
    sigma: Any
    t: Any
    block: Any
    period: Any


@dataclasses.dataclass(frozen=True)
class Context:
    """Run constants a policy may read (built once per ``herd`` call).

    Attributes:
      cfg: HerdConfig (static). k: number of pursuers (static). dtype: float dtype of the run.
      p: FlockParams the herder *believes* (``Scenario.belief``, else the truth; k_p not
        switched off by --no-pursuer). A policy plans with it; the flock flies the truth.
      hp: HerdParams (the world's: R_PZ, s, R_min, v_p_max, eps_div).
      motion: ``pursuer.MotionParams`` of the motion primitives (``Scenario.motion``), in the
        run's dtype.
      v_d, v_hat, v_perp: (3,) desired velocity and its horizontal unit axes.
      R_div: R_PZ + s. n: number of real birds (float). maskf: (n_max,) mask as floats.
      pursuer_on: 1.0 / 0.0 (--no-pursuer).
      response: the response model the herder plans with (static str,
        ``cfg.planning_response``). rp: its ``ResponseParams`` (the scenario's).
    """

    cfg: Any
    k: int
    dtype: Any
    p: Any
    hp: Any
    motion: Any
    v_d: Any
    v_hat: Any
    v_perp: Any
    R_div: Any
    n: Any
    maskf: Any
    pursuer_on: Any
    response: str = "paper"
    rp: Any = None


class PolicyInfo(NamedTuple):
    """What the world reads from a policy state after each control period.

    mode: int32 recorded in the trajectory (m-waypoint: 0 FLY, 1 ENGAGE). engaged: bool, the
    period counts towards theta and tau_e (Theorem 2's inputs). flying: bool, counts towards
    tau_f. n_engagements, n_refreshes: int32 counters for the summary. n_nodes: int32, the
    waypoints handed out over the refreshes taken (None: the policy has no waypoint sets).
    """

    mode: Any
    engaged: Any
    flying: Any
    n_engagements: Any
    n_refreshes: Any
    n_nodes: Any = None
    #: control periods with a node, summed over the pursuers, and periods run x k (None: the
    #: policy has no waypoint sets)
    n_with_node: Any = None
    n_periods: Any = None


def default_info(state) -> PolicyInfo:
    """For policies without phases: every period is an engagement; no counters."""
    del state
    z = jnp.zeros((), jnp.int32)
    return PolicyInfo(mode=jnp.ones((), jnp.int32), engaged=jnp.asarray(True),
                      flying=jnp.asarray(False), n_engagements=z, n_refreshes=z)


class Policy(NamedTuple):
    """A pursuer policy: pure functions (see the module docstring for the signatures)."""

    name: str
    init: Callable
    act: Callable
    make_params: Callable
    plan: Callable | None = None
    after: Callable | None = None
    info: Callable = default_info
    #: the policy.KEY names ``make_params`` accepts (for error messages and docs)
    keys: tuple[str, ...] = ()
    doc: str = ""
    #: the key-table group of the policy's own plain keys (None: none); with one,
    #: ``make_params(k, hp, overrides, values)`` gets the resolved {key: value}
    group: str | None = None
    #: ``make_config(values) -> hashable`` static config (``HerdConfig.policy_config``; None: none)
    make_config: Callable | None = None


_REGISTRY: dict[str, Policy] = {}


def register(policy: Policy) -> Policy:
    """Add a policy to the registry (``HerdConfig.policy`` names it); returns it."""
    if policy.name in _REGISTRY and _REGISTRY[policy.name] is not policy:
        raise ValueError(f"policy {policy.name!r} is already registered")
    _REGISTRY[policy.name] = policy
    return policy


def get(name: str) -> Policy:
    from jaxflock.herding import policies  # noqa: F401  (registers the shipped ones)

    if name not in _REGISTRY:
        raise ParameterError(f"unknown policy {name!r}; choose from {', '.join(names())}")
    return _REGISTRY[name]


def names() -> tuple[str, ...]:
    from jaxflock.herding import policies  # noqa: F401

    return tuple(_REGISTRY)


def parse_overrides(policy: Policy, overrides: dict[str, Any]) -> dict[str, Any]:
    """Check ``policy.KEY`` names against ``policy.keys``; ParameterError naming the bad one."""
    bad = sorted(set(overrides) - set(policy.keys))
    if bad:
        known = ", ".join(policy.keys) or "none"
        raise ParameterError(f"policy {policy.name!r} has no parameter(s) "
                             f"{', '.join('policy.' + b for b in bad)} (known: {known})")
    return dict(overrides)


def policy_params(policy: Policy, k: int, hp, overrides: dict[str, Any],
                  values: dict[str, Any] | None = None):
    """``policy.make_params`` with the key table's ``values`` where the policy has a group."""
    if policy.group is not None:
        return policy.make_params(k, hp, overrides, values or {})
    return policy.make_params(k, hp, overrides)


def policy_config(policy: Policy, values: dict[str, Any] | None = None):
    """The policy's static config from the key table's ``values`` (None: it has none)."""
    return None if policy.make_config is None else policy.make_config(values or {})
