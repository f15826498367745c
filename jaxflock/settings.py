"""The parameter keys: one table, and the one place that knows what each key is.

Every value a user may set (``--set KEY=VALUE`` on any command, a ``simulate --config`` TOML, a
preset, a sweep spec's sections) is one key of this table. A key has a group (which part of the
model it belongs to), a type, a unit, a default, whether it is static (a field of the compiled
program's config: changing it recompiles) or traced (a float of a parameter pytree: a sweep axis
without recompiling), the structure it lands in, and one line of description.

The table is plain data: importing this module imports neither JAX nor NumPy, so ``jaxflock
keys`` answers at once. The ``policy.KEY`` keys are declared by the policies themselves
(``jaxflock.herding.policies``) and are looked up there on demand.

Functions on the table:

- ``lookup(name)``: the key, or ParameterError with ``did you mean ...``;
- ``check(name, value)``: the value checked against the key's type and range (coerced);
- ``split(values)``: static keys (a sweep's ``[config]``) apart from the rest (rows, presets);
- ``normalise(name)``: ``config.dt`` and ``dt`` are the same key everywhere;
- ``describe(group)``: rows of the key table (``jaxflock keys``, docs/parameters.md).
"""
from __future__ import annotations

import difflib
import math
from dataclasses import dataclass, field
from typing import Any, Iterable, Mapping

__all__ = ["Key", "GROUPS", "KEYS", "lookup", "check", "split", "normalise", "names",
           "is_key", "describe", "unknown_key_error", "defaults", "POLICY_PREFIX",
           "SECTION_PREFIXES", "suggest", "policy_keys", "fields_of"]

#: the groups, in the order ``jaxflock keys`` prints them, with what each holds
GROUPS: dict[str, str] = {
    "flock": "the flock model, eqs. 4-5 (FlockParams; traced)",
    "world": "the herding world: objective, PZ, approach bound, pursuer speed (HerdParams; traced)",
    "mwaypoint": "m-waypoint, Algorithms 1-2: its floats (MWaypointParams; traced) and sample "
                 "counts (MWaypointConfig; static)",
    "motion": "the pursuer's motion primitives FLY and ENGAGE, shared by the policies "
              "(MotionParams; traced)",
    "scenario": "the initial condition: flock shape, size, start distance, pursuer start",
    "run": "the compiled program: step, integrator, graph, planning block, policy (static)",
    "response": "the flock's evasion-response model and its parameters",
    "wind": "a steady wind",
    "belief": "what the herder believes the flock's gains are (unset: the truth)",
    "obs": "the tracker: what the herder observes (noise, drops, latency)",
    "policy": "the pursuer policy's own parameters (policy.KEY; declared by each policy)",
}

#: prefix of the keys a pursuer policy declares (``policy.theta``, ``policy.radius``)
POLICY_PREFIX = "policy."
#: the sweep-spec sections a ``--set SECTION.KEY`` may name; a parameter key given as
#: ``config.KEY`` or ``base.KEY`` is the key itself (``normalise``)
SECTION_PREFIXES = ("base.", "config.")

_RESPONSE_MODELS = ("paper", "saturated", "delayed", "smooth", "heterogeneous", "escape",
                    "stress", "escape+stress")


@dataclass(frozen=True)
class Key:
    """One settable key.

    Attributes:
      name: the key as users write it (``k_p``, ``response.a_max``).
      group: one of ``GROUPS``.
      type: ``float`` | ``int`` | ``bool`` | ``name`` (one of ``choices``) | ``switch`` (a name
        of ``choices`` or its code 0/1) | ``vector`` (3 numbers) | ``text``.
      unit: SI unit, or "" (dimensionless, a count or a name).
      default: the value when nothing sets it (None: derived or absent; see ``doc``).
      static: True when the key is a field of the compiled program's static config.
      target: the structure and field it lands in.
      doc: one line.
      lo, hi: range of a number (None: unbounded); ``lo_open``: ``lo`` itself excluded.
      choices: the names a ``name``/``switch`` key takes (and, for a number, names accepted
        instead of one: ``R_min = "R_agg"``).
      optional: None is a value (``spacing``: derived from R_safe).
    """

    name: str
    group: str
    type: str
    unit: str
    default: Any
    static: bool
    target: str
    doc: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = field(default=())
    optional: bool = False


def _k(name, group, type_, unit, default, target, doc, static=False, **kw) -> Key:
    return Key(name, group, type_, unit, default, static, target, doc, **kw)


_F, _H, _S, _C = "FlockParams", "HerdParams", "Scenario", "HerdConfig"
#: m-waypoint's own structures and the policies' shared motion primitives
_W, _WC, _M = "MWaypointParams", "MWaypointConfig", "MotionParams"
#: the key table as a list (``KEYS`` is the lookup), in the order ``jaxflock keys`` prints
_KEY_LIST: list[Key] = [
    # --- the flock model, eqs. (4)-(5), Table I ---
    _k("k_s", "flock", "float", "1/s^2", 0.02, _F + ".k_s",
       "separation/cohesion gain of eq. 4", lo=0),
    _k("k_a", "flock", "float", "1/s", 0.4, _F + ".k_a", "velocity-alignment gain of eq. 4",
       lo=0),
    _k("k_g", "flock", "float", "1/s", 0.2, _F + ".k_g",
       "gain towards the preferred velocity v_d (eq. 4)", lo=0, lo_open=True),
    _k("k_p", "flock", "float", "m^3/s^2", 10.0, _F + ".k_p",
       "evasion gain per bird (eqs. 4-5)", lo=0),
    _k("R_safe", "flock", "float", "m", 5.0, _F + ".R_safe", "equilibrium neighbour spacing",
       lo=0, lo_open=True),
    _k("R_com", "flock", "float", "m", 15.0, _F + ".R_com",
       "neighbourhood radius of eq. 1", lo=0, lo_open=True),
    _k("R_fear", "flock", "float", "m", 10.0, _F + ".R_fear",
       "radius within which a bird evades the pursuer (eq. 5)", lo=0, lo_open=True),
    _k("R_agg", "flock", "float", "m", 5.0, _F + ".R_agg",
       "radius of aggressive manoeuvres (lower bound of the approach, eq. 13)", lo=0,
       lo_open=True),
    _k("v_d", "flock", "vector", "m/s", (1.0, 0.0, 0.0), _F + ".v_d",
       "preferred (migratory) velocity, horizontal"),
    # --- the herding world (Section II-C, eq. 13, the pursuer's limits) ---
    _k("R_PZ", "world", "float", "m", 20.0, _H + ".R_PZ", "protected-zone cylinder radius",
       lo=0, lo_open=True),
    _k("s", "world", "float", "m", 10.0, _H + ".s",
       "margin of the loci beyond the PZ: R_div = R_PZ + s", lo=0, lo_open=True),
    _k("R_min", "world", "float", "m", 8.0, _H + ".R_min",
       "approach bound of eq. 13 (a number, or R_agg | eq11 | eq12 from the belief)",
       lo=0, lo_open=True, choices=("R_agg", "eq11", "eq12")),
    _k("v_p_max", "world", "float", "m/s", 3.0, _H + ".v_p_max", "pursuer speed limit",
       lo=0, lo_open=True),
    _k("eps_div", "world", "float", "m", 1.0, _H + ".eps_div",
       "herding ends within eps_div of x_div (Alg. 1 line 3)", lo=0, lo_open=True),
    _k("margin_per_sigma", "world", "float", "", 0.0, _H + ".margin_per_sigma",
       "the herder's bound is R_min + margin_per_sigma * obs.sigma (scored against R_min)",
       lo=0),
    # --- m-waypoint (Algorithms 1-2) ---
    _k("tau_e", "mwaypoint", "float", "s", 4.0, _W + ".tau_e", "engagement duration of ENGAGE",
       lo=0, lo_open=True),
    _k("t_samp_max", "mwaypoint", "float", "s", 20.0, _W + ".t_samp_max",
       "waypoint-set age after which Alg. 1 refreshes it", lo=0, lo_open=True),
    _k("delta_w", "mwaypoint", "float", "m", 4.0, _W + ".delta_w",
       "least separation of two waypoints (Definition 2)", lo=0),
    _k("eps_fly", "mwaypoint", "float", "m", 0.5, _W + ".eps_fly",
       "arrival tolerance of FLY (the epsilon of Alg. 1 line 9)", lo=0, lo_open=True),
    _k("abort_frac", "mwaypoint", "float", "", 0.9, _W + ".abort_frac",
       "ENGAGE aborts when two neighbours of N_p are > abort_frac R_com apart", lo=0,
       lo_open=True, hi=1.0),
    _k("z_half", "mwaypoint", "float", "m", 0.0, _W + ".z_half",
       "vertical half-extent of Alg. 2's sampling box (0: the flock's altitude)", lo=0),
    _k("selection", "mwaypoint", "switch", "", "paper", _W + ".selection",
       "Alg. 2 lines 6-14: greedy (best rho first) or paper (sample order, then sort)",
       choices=("greedy", "paper")),
    _k("sampling", "mwaypoint", "switch", "", "paper", _W + ".sampling",
       "MaxSampleNumber counts box draws (box) or samples inside X_p (paper)",
       choices=("box", "paper")),
    _k("node_advance", "mwaypoint", "switch", "", "paper", _W + ".node_advance",
       "Alg. 1 lines 9/17: latched (FLY, ENGAGE tau_e, next) or paper (re-tested each period)",
       choices=("latched", "paper")),
    _k("m", "mwaypoint", "int", "", 5, _WC + ".m", "number of waypoints of Alg. 2", static=True,
       lo=1),
    _k("n_samples", "mwaypoint", "int", "", 200, _WC + ".n_samples",
       "MaxSampleNumber of Alg. 2", static=True, lo=1),
    _k("n_eval", "mwaypoint", "int", "", 64, _WC + ".n_eval",
       "rho evaluated at this many samples inside X_p (0: all)", static=True, lo=0,
       optional=True),
    _k("n_pool", "mwaypoint", "int", "", 400, _WC + ".n_pool",
       "box draws per Alg. 2 call (sampling = paper keeps those inside X_p)", static=True,
       lo=1, optional=True),
    _k("sample_3d", "mwaypoint", "bool", "", False, _WC + ".sample_3d",
       "Alg. 2 samples in 3-D (the box grown by z_half)", static=True),
    _k("abort_every", "mwaypoint", "int", "", 2, _WC + ".abort_every",
       "ENGAGE's abort test every this many control periods", static=True, lo=1),
    # --- the motion primitives FLY / ENGAGE (every shipped policy reaches its targets by them) ---
    _k("fly_margin", "motion", "float", "m", 2.0, _M + ".fly_margin",
       "FLY potential-field buffer beyond R_min", lo=0),
    _k("engage_margin", "motion", "float", "m", 0.5, _M + ".engage_margin",
       "ENGAGE repulsion buffer beyond R_min", lo=0),
    _k("k_rep", "motion", "float", "m/s", 2.0, _M + ".k_rep",
       "potential-field repulsion speed at R_min", lo=0),
    _k("k_hold", "motion", "float", "1/s", 2.0, _M + ".k_hold",
       "ENGAGE station-keeping gain", lo=0, lo_open=True),
    _k("k_arrive", "motion", "float", "1/s", 1.0, _M + ".k_arrive",
       "FLY arrival gain (relative speed <= k_arrive x distance)", lo=0, lo_open=True),
    _k("fly_path", "motion", "switch", "", "inside", _M + ".fly_path",
       "FLY between waypoints: inside (slide round the flock, pushing) or outside (keep "
       "R_fear + fly_fear_margin from every bird: the pulsed pursuer of Theorem 2)",
       choices=("inside", "outside")),
    _k("fly_fear_margin", "motion", "float", "m", 1.0, _M + ".fly_fear_margin",
       "fly_path = outside: the level beyond R_fear the pursuer keeps while it flies", lo=0),
    # --- the initial condition ---
    _k("n", "scenario", "int", "", 16, _S + ".n", "number of birds", lo=1),
    _k("shape", "scenario", "name", "", "dense", _S + ".shape",
       "initial flock: a dense hex patch or a line", choices=("dense", "linear")),
    _k("start_distance", "scenario", "float", "m", 1000.0, _S + ".x0",
       "horizontal distance from the PZ centre to the CG, along v_d, at the start", lo=0,
       lo_open=True),
    _k("lateral_offset", "scenario", "float", "m", 0.0, _S + ".x0",
       "the CG's lateral offset from the line through the PZ centre along v_d"),
    _k("altitude", "scenario", "float", "m", 0.0, _S + ".x0", "the flock's altitude"),
    _k("spacing", "scenario", "float", "m", None, _S + ".x0",
       "lattice spacing of the initial flock (unset: R_safe)", lo=0, lo_open=True,
       optional=True),
    _k("sigma", "scenario", "float", "m", 0.5, _S + ".x0",
       "jitter of the initial lattice (standard deviation)", lo=0),
    _k("relax_t", "scenario", "float", "s", None, _S + ".x0",
       "relaxation of the initial flock without pursuer (unset: the generator's)", lo=0,
       optional=True),
    _k("linear_angle_deg", "scenario", "float", "deg", 0.0, _S + ".x0",
       "shape = linear: the line's angle to v_d"),
    _k("pursuer_along", "scenario", "float", "m", 30.0, _S + ".x_p0",
       "pursuer start relative to the CG, along v_d"),
    _k("pursuer_lateral", "scenario", "float", "m", 0.0, _S + ".x_p0",
       "pursuer start relative to the CG, lateral"),
    _k("pursuer_up", "scenario", "float", "m", 0.0, _S + ".x_p0",
       "pursuer start relative to the CG, up"),
    _k("pursuer_spacing", "scenario", "float", "m", 10.0, _S + ".x_p0",
       "lateral spacing of k > 1 pursuers at the start"),
    _k("seed", "scenario", "int", "", 0, _S + ".x0",
       "seed of the initial-flock jitter and of the run's random draws", lo=0, hi=2**31 - 1),
    _k("t_max", "scenario", "float", "s", None, _C + ".steps",
       "longest flight (unset: time to fly past the PZ at 1.5x slower than v_d)", lo=0,
       lo_open=True, optional=True),
    _k("steps", "scenario", "int", "", None, _C + ".steps",
       "integration steps (unset: t_max / dt)", lo=1, optional=True),
    # --- the compiled program ---
    _k("dt", "run", "float", "s", 0.05, _C + ".dt", "integration time step", static=True,
       lo=0, lo_open=True),
    _k("integrator", "run", "name", "", "euler", _C + ".integrator",
       "semi-implicit Euler or RK4", static=True, choices=("euler", "rk4")),
    _k("graph", "run", "text", "", "undirected", _C + ".graph",
       "neighbour sets of eq. 2: undirected | knn:K | sknn:K", static=True),
    _k("block", "run", "int", "", 40, _C + ".block",
       "planning block in steps (Alg. 2 runs at most once per block)", static=True, lo=1),
    _k("stride", "run", "int", "", 40, _C + ".stride",
       "record the trajectory every this many steps (0: summary only)", static=True, lo=0),
    _k("n_max", "run", "int", "", None, _C + ".n_max",
       "bird-axis size the flock is padded to (unset: n)", static=True, lo=1,
       optional=True),
    _k("policy", "run", "text", "", "mwaypoint", _C + ".policy",
       "the pursuer policy: mwaypoint | drive | hold | param | mlp | a trained policy's "
       "folder", static=True),
    _k("n_pursuers", "run", "int", "", 1, _C + ".n_pursuers", "number of pursuers k",
       static=True, lo=1, hi=4),
    _k("control_every", "run", "int", "", 4, _C + ".control_every",
       "integration steps per control period (the policy acts once per period)",
       static=True, lo=1),
    _k("frag_every", "run", "int", "", 5, _C + ".frag_every",
       "check fragmentation every this many planning blocks", static=True, lo=1),
    _k("early_exit", "run", "bool", "", True, _C + ".early_exit",
       "stop the loop once every scenario of a batch is done", static=True),
    # --- the evasion response ---
    _k("response", "response", "name", "", "paper", _C + ".response",
       "the flock's evasion-response model (eq. 5 or an alternative)", static=True,
       choices=_RESPONSE_MODELS),
    _k("response.tau_max", "response", "float", "s", 1.0, _C + ".response_tau_max",
       "delayed: the longest delay the ring buffer holds", static=True, lo=0),
    _k("response.a_max", "response", "float", "m/s^2", 2.0, "ResponseParams.a_max",
       "saturated: bound on ||k_p H||", lo=0, lo_open=True),
    _k("response.tau_r", "response", "float", "s", 0.5, "ResponseParams.tau_r",
       "delayed: reaction delay", lo=0),
    _k("response.width", "response", "float", "m", 1.0, "ResponseParams.width",
       "smooth: fall-off width at R_fear", lo=0, lo_open=True),
    _k("response.rate_width", "response", "float", "m/s", 0.1, "ResponseParams.rate_width",
       "smooth: fall-off width of the approach condition on the range rate", lo=0,
       lo_open=True),
    _k("response.spread", "response", "float", "", 0.5, "ResponseParams.spread",
       "heterogeneous: log-standard deviation of the per-bird k_p multiplier", lo=0),
    _k("response.spread_R", "response", "float", "", 0.2, "ResponseParams.spread_R",
       "heterogeneous: log-standard deviation of the per-bird R_fear multiplier", lo=0),
    _k("response.R_esc", "response", "float", "m", 7.0, "ResponseParams.R_esc",
       "escape: radius inside which a climb or dive takes over from the push", lo=0,
       lo_open=True),
    _k("response.esc_width", "response", "float", "m", 3.0, "ResponseParams.esc_width",
       "escape: width of the blend from push to escape", lo=0, lo_open=True),
    _k("response.esc_time", "response", "float", "s", 1.0, "ResponseParams.esc_time",
       "escape: the band widens by esc_time x the approach speed", lo=0),
    _k("response.a_esc", "response", "float", "m/s^2", 2.0, "ResponseParams.a_esc",
       "escape: vertical acceleration of the climb or dive", lo=0),
    _k("response.tau_s", "response", "float", "s", 30.0, "ResponseParams.tau_s",
       "stress: relaxation time of a bird's stress", lo=0, lo_open=True),
    _k("response.s_th", "response", "float", "s", 20.0, "ResponseParams.s_th",
       "stress: stress (s of exposure within R_fear) above which a bird breaks through", lo=0),
    _k("response.s_w", "response", "float", "s", 2.0, "ResponseParams.s_w",
       "stress: width of the blend into the break-through", lo=0, lo_open=True),
    _k("response.a_bolt", "response", "float", "m/s^2", 1.0, "ResponseParams.a_bolt",
       "stress: acceleration of an over-stressed bird along v_d (its break-through)", lo=0),
    # --- wind ---
    _k("wind.speed", "wind", "float", "m/s", 0.0, "WindParams.speed", "wind speed", lo=0),
    _k("wind.heading_deg", "wind", "float", "deg", 0.0, "WindParams.heading_deg",
       "direction the wind blows towards, clockwise from north"),
    # --- the tracker ---
    _k("obs.sigma", "obs", "float", "m", 0.0, "ObsParams.sigma",
       "position noise of the tracker (standard deviation)", lo=0),
    _k("obs.sigma_v", "obs", "float", "m/s", 0.0, "ObsParams.sigma_v",
       "velocity noise of the tracker (standard deviation)", lo=0),
    _k("obs.drop", "obs", "float", "", 0.0, "ObsParams.drop",
       "probability that a bird is missing from a frame", lo=0, hi=1),
    _k("obs.latency", "obs", "float", "s", 0.0, _C + ".obs_latency",
       "latency of the tracker (a ring buffer of true states)", static=True, lo=0, hi=10),
    _k("belief.response", "belief", "name", "", None, _C + ".belief_response",
       "the response model the herder plans with (unset: the true one)", static=True,
       choices=_RESPONSE_MODELS, optional=True),
]

def _belief_keys() -> list[Key]:
    """``belief.KEY`` for each gain and radius of the flock: the herder's belief of it."""
    out = []
    for g in ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com", "R_fear", "R_agg"):
        base = next(k for k in _KEY_LIST if k.name == g)
        out.append(Key("belief." + g, "belief", "float", base.unit, None, False,
                       "Scenario.belief." + g, f"the herder's belief of {g} (unset: the truth)",
                       lo=base.lo, lo_open=base.lo_open, optional=True))
    return out


#: every key but the policies' own (``policy.KEY``: ``policy_keys``)
KEYS: dict[str, Key] = {k.name: k for k in _KEY_LIST + _belief_keys()}


def policy_keys() -> dict[str, Key]:
    """The ``policy.KEY`` keys the registered policies declare (``jaxflock.catalog``: their
    declarations as data, checked against the registry by a test)."""
    from jaxflock.catalog import POLICY_KEYS

    owners: dict[str, list[str]] = {}
    for name, keys in POLICY_KEYS.items():
        for k in keys:
            owners.setdefault(POLICY_PREFIX + k, []).append(name)
    return {k: Key(k, "policy", "float", "", None, False,
                   f"Scenario.policy_params ({', '.join(o)})",
                   f"a parameter of the {' / '.join(o)} policy (a number or a list of numbers)")
            for k, o in owners.items()}


def normalise(name: str) -> str:
    """``config.dt`` and ``base.k_p`` are ``dt`` and ``k_p``: one spelling of each key."""
    for p in SECTION_PREFIXES:
        if name.startswith(p) and len(name) > len(p):
            return name[len(p):]
    return name


def is_key(name: str) -> bool:
    """True for a key of the table or a ``policy.KEY``."""
    return isinstance(name, str) and (name in KEYS or (name.startswith(POLICY_PREFIX)
                                                       and len(name) > len(POLICY_PREFIX)))


def suggest(name: str, known: Iterable[str]) -> str:
    """`` (did you mean X?)`` for the closest of ``known``, or ""."""
    close = difflib.get_close_matches(str(name), list(known), n=1, cutoff=0.6)
    return f" (did you mean {close[0]}?)" if close else ""


def unknown_key_error(names: Iterable[str], known: Iterable[str] | None = None,
                      what: str = "parameter"):
    """The ParameterError for unknown keys, each with its ``did you mean``."""
    from jaxflock.errors import ParameterError

    known = list(KEYS) if known is None else list(known)
    parts = [f"{n!r}{suggest(n, known)}" for n in sorted(names)]
    return ParameterError(f"unknown {what}{'s' if len(parts) > 1 else ''} {', '.join(parts)}; "
                          "`jaxflock keys` lists them")


def lookup(name: str) -> Key:
    """The key ``name`` (``config.``/``base.`` prefixes accepted); ParameterError with ``did you
    mean`` when there is none. ``policy.KEY`` keys are checked by their policy."""
    n = normalise(name)
    if n in KEYS:
        return KEYS[n]
    if is_key(n):
        return Key(n, "policy", "float", "", None, False, "Scenario.policy_params",
                   "a parameter of the chosen policy")
    raise unknown_key_error([name])


def names(*groups: str, static: bool | None = None) -> tuple[str, ...]:
    """The keys of ``groups`` (all when none), optionally only static or only traced ones."""
    return tuple(k.name for k in KEYS.values()
                 if (not groups or k.group in groups) and (static is None or k.static == static))


def defaults(*groups: str) -> dict[str, Any]:
    """{key: default} of ``groups`` (all when none)."""
    return {k.name: k.default for k in KEYS.values() if not groups or k.group in groups}


def _is_number(v) -> bool:
    if isinstance(v, (bool, str)):
        return False
    if isinstance(v, (int, float)):
        return True
    kind = getattr(getattr(v, "dtype", None), "kind", None)
    return kind in ("i", "u", "f") and getattr(v, "ndim", 1) == 0


def check(name: str, value: Any) -> Any:
    """``value`` checked against key ``name``'s type and range, coerced (ints to int, numbers to
    float, switch codes kept as given); ParameterError naming the key otherwise. ``policy.KEY``
    values are numbers or lists of numbers (their policy checks the rest)."""
    from jaxflock.errors import ParameterError

    key = lookup(name)
    n = key.name
    if value is None:
        if key.optional or key.default is None:
            return None
        raise ParameterError(f"{n} needs a value")
    if key.group == "policy":
        items = value if isinstance(value, (list, tuple)) else [value]
        for v in items:
            if not _is_number(v) or not math.isfinite(float(v)):
                raise ParameterError(f"{n} must be a finite number or a list of them, "
                                     f"got {value!r}")
        return value
    t = key.type
    if t in ("name", "switch") or (t == "float" and key.choices and isinstance(value, str)):
        if isinstance(value, str):
            if value not in key.choices and t != "text":
                raise ParameterError(f"{n} must be {'a number or ' if t == 'float' else ''}one "
                                     f"of {' | '.join(key.choices)}, got {value!r}"
                                     f"{suggest(value, key.choices)}")
            return value
        if t == "switch" and _is_number(value) and float(value) in (0.0, 1.0):
            return float(value)
        if t != "float":
            raise ParameterError(f"{n} must be one of {' | '.join(key.choices)}, got {value!r}")
    if t == "text":
        if not isinstance(value, str):
            raise ParameterError(f"{n} must be a name, got {value!r}")
        return value
    if t == "bool":
        if not isinstance(value, bool):
            raise ParameterError(f"{n} must be true or false, got {value!r}")
        return value
    if t == "vector":
        if not isinstance(value, (list, tuple)) or len(value) != 3 or \
                not all(_is_number(c) and math.isfinite(float(c)) for c in value):
            raise ParameterError(f"{n} must be a list of 3 finite numbers ({key.unit}), "
                                 f"got {value!r}")
        return [float(c) for c in value]
    if not _is_number(value) or not math.isfinite(float(value)):
        what = "an integer" if t == "int" else "a finite number"
        raise ParameterError(f"{n} must be {what}{f' ({key.unit})' if key.unit else ''}, got "
                             f"{value!r}")
    if t == "int":
        if float(value) != int(value):
            raise ParameterError(f"{n} must be an integer, got {value!r}")
        value = int(value)
    else:
        value = float(value)
    if key.lo is not None and (value <= key.lo if key.lo_open else value < key.lo):
        raise ParameterError(f"{n} must be {'>' if key.lo_open else '>='} {key.lo:g}, "
                             f"got {value!r}")
    if key.hi is not None and value > key.hi:
        raise ParameterError(f"{n} must be <= {key.hi:g}, got {value!r}")
    return value


def split(values: Mapping[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """``values`` (key -> value, any spelling) -> (parameters, static config): the one rule
    by which every command divides ``--set`` pairs. The config part holds the static keys and
    ``t_max`` (what a sweep's ``[config]`` takes); everything else goes to the rows. Unknown
    keys: ParameterError with ``did you mean``."""
    params: dict[str, Any] = {}
    config: dict[str, Any] = {}
    bad = [k for k in values if not is_key(normalise(k))]
    if bad:
        raise unknown_key_error(bad)
    for k, v in values.items():
        n = normalise(k)
        (config if KEYS.get(n) is not None and (KEYS[n].static or n == "t_max")
         else params)[n] = v
    return params, config


def describe(group: str | None = None, with_policy: bool = True) -> list[dict[str, Any]]:
    """Rows of the key table (``group`` alone when given): key, group, type, unit, default,
    static, target, doc."""
    from jaxflock.errors import ParameterError

    if group is not None and group not in GROUPS:
        raise ParameterError(f"unknown group {group!r}{suggest(group, GROUPS)}; groups: "
                             f"{', '.join(GROUPS)}")
    keys = list(KEYS.values())
    if with_policy and group in (None, "policy"):
        keys += list(policy_keys().values())
    rows = []
    for k in keys:
        if group is not None and k.group != group:
            continue
        rows.append(dict(key=k.name, group=k.group, type=k.type
                         + (f" ({'|'.join(k.choices)})" if k.choices else ""),
                         unit=k.unit, default=k.default, static=k.static, target=k.target,
                         doc=k.doc))
    return rows


def fields_of(values: Mapping[str, Any], structure: str) -> dict[str, Any]:
    """{field: value} of the keys of ``values`` that land in ``structure`` (a key's ``target``
    is ``structure.field``: ``fields_of(v, "ResponseParams")`` -> ``{"a_max": 2.0}``); None
    values are left out (the structure's default)."""
    out = {}
    for k, v in values.items():
        key = KEYS.get(k)
        if key is None or v is None:
            continue
        head, _, tail = key.target.rpartition(".")
        if head == structure:
            out[tail] = v
    return out
