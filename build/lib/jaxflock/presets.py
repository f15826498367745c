"""Named scenarios: the paper's Section VIII simulations (Figs. 16-18) and Table I alone.

A preset is a flat dict of keys: FlockParams fields, HerdParams fields, scenario fields
(``SCENARIO_KEYS``) and HerdConfig fields (``CONFIG_KEYS``). ``build(name, overrides)`` turns it
into (Scenario, HerdConfig, info); ``--set KEY=VALUE`` and a TOML config feed ``overrides``.
Every value the paper does not give is documented in docs/parameters.md.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any

from jaxflock import paper, validate
from jaxflock.herding import SHAPES, HerdConfig, HerdParams, make_scenario, policies
from jaxflock.herding.scenario import MAX_PURSUERS, SWITCHES, switch_name
from jaxflock.optimise.store import resolve_policy
from jaxflock.params import FlockParams, ParameterError
from jaxflock.response import ResponseParams
from jaxflock.wind import WindParams
from jaxflock.herding.tracker import ObsParams

__all__ = ["PRESETS", "names", "get", "build", "default_t_max", "SCENARIO_KEYS", "CONFIG_KEYS",
           "all_keys", "PAPER_HERDING_M", "RESPONSE_KEYS", "WIND_KEYS", "CONFIG_ALIASES",
           "BELIEF_KEYS", "OBS_KEYS", "BELIEF_FIELDS", "belief_params", "R_MIN_READINGS",
           "approach_bound"]

#: Section VIII's herding distances (m) of Figs. 16, 17, 18, the presets' calibration targets
PAPER_HERDING_M = paper.HERDING_DISTANCE_M

#: scenario (make_scenario) keys and their defaults
SCENARIO_DEFAULTS: dict[str, Any] = dict(
    n=16, shape="dense", start_distance=1000.0, lateral_offset=0.0, altitude=0.0,
    spacing=None, sigma=0.5, relax_t=None, linear_angle_deg=0.0, pursuer_along=30.0,
    pursuer_lateral=0.0, pursuer_up=0.0, pursuer_spacing=10.0, seed=0, t_max=None,
)
SCENARIO_KEYS = tuple(SCENARIO_DEFAULTS)
#: HerdConfig keys that a preset or --set may change
CONFIG_KEYS = ("dt", "m", "n_samples", "n_eval", "n_pool", "block", "stride", "integrator", "graph",
               "n_max", "response", "response.tau_max", "policy", "n_pursuers",
               "belief.response", "obs.latency")
#: dotted CONTRACT names of HerdConfig fields
CONFIG_ALIASES = {"response.tau_max": "response_tau_max", "belief.response": "belief_response",
                  "obs.latency": "obs_latency"}
#: the FlockParams fields the herder holds a belief of (model mismatch; v_d is shared)
BELIEF_FIELDS = ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com", "R_fear", "R_agg")
#: ``belief.KEY``: the herder's belief of a gain or radius (traced; unset: the truth)
BELIEF_KEYS = tuple("belief." + k for k in BELIEF_FIELDS)
#: ``obs.KEY``: the tracker's traced parameters (jaxflock.herding.tracker.ObsParams)
OBS_KEYS = tuple("obs." + k for k in ObsParams.field_names())
#: the response models' traced parameters (jaxflock.response.ResponseParams), CONTRACT names
RESPONSE_KEYS = tuple("response." + k for k in ResponseParams.field_names())
#: the wind (jaxflock.wind.WindParams)
WIND_KEYS = tuple("wind." + k for k in WindParams.field_names())
#: ``policy.KEY`` keys set the pursuer policy's parameters (Scenario.policy_params)
POLICY_PREFIX = "policy."

_COMMON: dict[str, Any] = dict(dt=0.05, m=5, n_samples=200, n_eval=64, n_pool=400, block=40,
                               stride=40)

PRESETS: dict[str, dict[str, Any]] = {
    # Fig. 16: 16 birds, conservative approach bound 8 m
    "paper-fig16": dict(_COMMON, n=16, shape="dense", R_min=8.0, start_distance=1000.0),
    # Fig. 17: 16 birds, approach bound R_agg = 5 m
    "paper-fig17": dict(_COMMON, n=16, shape="dense", R_min=5.0, start_distance=500.0),
    # Fig. 18: 5 birds, almost linear at the start (a line in file along v_d), approach bound 5 m
    "paper-fig18": dict(_COMMON, n=5, shape="linear", linear_angle_deg=90.0, R_min=5.0,
                        start_distance=400.0),
    # Table I alone (theory, stability); simulate runs it with the Fig. 16 herding settings
    "paper": dict(_COMMON, n=16, shape="dense", R_min=8.0, start_distance=1000.0),
}

DESCRIPTIONS = {
    "paper-fig16": "16 birds, dense, approach bound 8 m (Fig. 16)",
    "paper-fig17": "16 birds, dense, approach bound R_agg = 5 m (Fig. 17)",
    "paper-fig18": "5 birds, almost linear, approach bound 5 m (Fig. 18)",
    "paper": "Table I alone; herding with the Fig. 16 settings",
}


def names() -> tuple[str, ...]:
    return tuple(PRESETS)


def all_keys() -> set[str]:
    """The plain keys (``policy.KEY`` keys are accepted too: ``is_key``)."""
    return (set(FlockParams.field_names()) | set(HerdParams.field_names()) | set(SCENARIO_KEYS)
            | set(CONFIG_KEYS) | set(RESPONSE_KEYS) | set(WIND_KEYS) | set(BELIEF_KEYS)
            | set(OBS_KEYS) | {"steps"})


def is_key(k: str) -> bool:
    return k in all_keys() or (isinstance(k, str) and k.startswith(POLICY_PREFIX)
                               and len(k) > len(POLICY_PREFIX))


def policy_overrides(values: dict[str, Any]) -> dict[str, Any]:
    """The ``policy.KEY`` entries of ``values`` as {KEY: value}."""
    return {k[len(POLICY_PREFIX):]: v for k, v in values.items()
            if isinstance(k, str) and k.startswith(POLICY_PREFIX) and v is not None}


#: the names ``R_min`` may take instead of a number: the approach bound of eq. (13) from the
#: herder's belief (``approach_bound``)
R_MIN_READINGS = ("R_agg", "eq11", "eq12")


def approach_bound(reading: str, values: dict[str, Any]) -> float:
    """The approach bound R_min (m) of eq. (13) the herder derives from its belief: ``R_agg``,
    ``eq11`` = max(R_agg, eq. 11 with c = 0.5: dense flock), ``eq12`` = max(R_agg, eq. 12:
    sparse flock). Each gain is ``belief.KEY`` of ``values``, else ``KEY``, else Table I."""
    from jaxflock import theory
    from jaxflock.params import PAPER_TABLE_I

    def b(k):
        v = values.get("belief." + k)
        v = values.get(k) if v is None else v
        return float(PAPER_TABLE_I[k] if v is None else v)

    if reading not in R_MIN_READINGS:
        raise ParameterError(f"R_min must be a number or one of {', '.join(R_MIN_READINGS)}, "
                             f"got {reading!r}")
    r = b("R_agg")
    if reading == "eq11":
        r = max(r, float(theory.r_min_dense(b("k_p"), b("k_s"), b("R_safe"), paper.EQ11_C)))
    elif reading == "eq12":
        r = max(r, float(theory.r_min_sparse(b("k_p"), b("k_s"), b("R_safe"), b("R_com"))))
    return r


def belief_params(flock: FlockParams, values: dict[str, Any]) -> FlockParams | None:
    """The herder's belief: ``flock`` (the truth) with the ``belief.KEY`` entries of ``values``
    applied; None when ``values`` has none (the world then plans with the truth itself)."""
    over = {k[len("belief."):]: v for k, v in values.items() if k in BELIEF_KEYS and v is not None}
    if not over:
        return None
    for k, v in over.items():
        if isinstance(v, (bool, str)) or not isinstance(v, (int, float)):
            raise ParameterError(f"belief.{k} must be a number, got {v!r}")
    try:
        b = flock.replace(**{k: float(v) for k, v in over.items()}).validate()
    except ParameterError as exc:
        raise ParameterError(f"belief: {exc}") from None
    return b


def default_t_max(start: float, herd: HerdParams, speed: float) -> float:
    """The t_max (s) of a run that gives none: time for the CG to fly from ``start`` (m) past
    the PZ, ``start + R_PZ + R_div``, at 1.5x slower than the flock's horizontal ``speed``
    (m/s, ``validate.check_heading(v_d)``). The presets and the sweeps' default use it."""
    return (float(start) + float(herd.R_PZ) + float(herd.R_div)) / float(speed) * 1.5


def get(name: str) -> dict[str, Any]:
    if name not in PRESETS:
        raise ParameterError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    return dict(PRESETS[name])


def build(name: str, overrides: dict[str, Any] | None = None, pursuer_on: bool = True):
    """Preset ``name`` with ``overrides`` -> (Scenario, HerdConfig, info dict of all settings)."""
    values = get(name)
    overrides = dict(overrides or {})
    unknown = {k for k in overrides if not is_key(k)}
    if unknown:
        raise ParameterError(f"unknown parameter(s): {', '.join(sorted(unknown))}")
    values.update(overrides)
    if isinstance(values.get("R_min"), str):  # "R_agg" | "eq11" | "eq12": from the belief
        values["R_min"] = approach_bound(values["R_min"], values)
    fp_keys = set(FlockParams.field_names())
    hp_keys = set(HerdParams.field_names())
    fp = {k: v for k, v in values.items() if k in fp_keys}
    hp = {k: v for k, v in values.items() if k in hp_keys}
    sc = dict(SCENARIO_DEFAULTS)
    sc.update({k: v for k, v in values.items() if k in SCENARIO_DEFAULTS})
    v_d = fp.pop("v_d", (1.0, 0.0, 0.0))
    try:
        v_d = tuple(float(a) for a in v_d)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"v_d must be a list of 3 numbers, got {v_d!r}") from exc
    for k, v in list(fp.items()) + list(hp.items()):
        if k in SWITCHES:
            continue  # a name or 0/1, checked by HerdParams.calibrated
        if isinstance(v, (bool, str)) or not isinstance(v, (int, float)):
            raise ParameterError(f"{k} must be a number, got {v!r}")
    flock = FlockParams.paper(v_d=v_d, **fp)
    herd = HerdParams.calibrated(**hp)
    response = ResponseParams.defaults(
        **{k[len("response."):]: v for k, v in values.items() if k in RESPONSE_KEYS})
    wind = WindParams.calm(**{k[len("wind."):]: v for k, v in values.items() if k in WIND_KEYS})
    belief = belief_params(flock, values)
    obs_over = {k[len("obs."):]: v for k, v in values.items() if k in OBS_KEYS}
    obs = ObsParams.defaults(**obs_over)
    # a perfect tracker is no tracker: the true state, main's program (bit for bit; the traced
    # zero-noise tracker agrees to rounding only, XLA fusing the extra operations differently)
    obs = obs if any(float(v) != 0.0 for v in obs_over.values()) else None
    belief_kind = values.get("belief.response")
    obs_latency = values.get("obs.latency", 0.0)
    if isinstance(obs_latency, (bool, str)) or not isinstance(obs_latency, (int, float)):
        raise ParameterError(f"obs.latency must be a number, got {obs_latency!r}")
    kind = values.get("response", "paper")
    if not isinstance(kind, str):
        raise ParameterError(f"response must be a name, got {kind!r}")
    tau_max = values.get("response.tau_max", HerdConfig.response_tau_max)
    if isinstance(tau_max, (bool, str)) or not isinstance(tau_max, (int, float)):
        raise ParameterError(f"response.tau_max must be a number, got {tau_max!r}")
    if kind == "delayed" and float(response.tau_r) > float(tau_max) + 1e-12:
        raise ParameterError(f"response.tau_r ({float(response.tau_r)} s) exceeds "
                             f"response.tau_max ({float(tau_max)} s, the delay buffer's length)")
    n = _int(sc, "n", 1)
    start = _num(sc, "start_distance")
    if not start > 0:
        raise ParameterError(f"start_distance must be > 0, got {start}")
    speed = validate.check_heading(v_d)
    dt = _num(values, "dt")
    if not dt > 0:
        raise ParameterError(f"dt must be > 0, got {dt}")
    t_max = sc["t_max"]
    if t_max is None:
        t_max = default_t_max(start, herd, speed)
    t_max = validate.check_number("t_max", t_max, lo=0, lo_open=True)
    steps = (validate.check_int("steps", values["steps"], 1) if "steps" in values
             else math.ceil(t_max / dt))
    block = _int(values, "block", 1)
    stride = values.get("stride")
    stride = validate.check_int("stride", stride, 0) if stride else 0
    if stride and stride % block:
        stride = block * max(1, round(stride / block))
    policy_name = values.get("policy", "mwaypoint")
    if not isinstance(policy_name, str):
        raise ParameterError(f"policy must be a name, got {policy_name!r}")
    policy_name, folder_over = resolve_policy(policy_name)  # a trained policy's folder
    if folder_over:
        values = dict(values, **{POLICY_PREFIX + k: v for k, v in folder_over.items()})
    k_p = _int(values, "n_pursuers", 1) if "n_pursuers" in values else 1
    pol = policies.get(policy_name)
    if not 1 <= k_p <= MAX_PURSUERS:
        raise ParameterError(f"n_pursuers must be in 1..{MAX_PURSUERS}, got {k_p}")
    pol_params = pol.make_params(k_p, herd, policy_overrides(values))
    n_max = validate.check_int("n_max", values.get("n_max", n), 1)
    cfg = HerdConfig(n_max=n_max, steps=steps, dt=dt, m=_int(values, "m"),
                     n_samples=_int(values, "n_samples"),
                     n_eval=_int(values, "n_eval") if values.get("n_eval") else None,
                     n_pool=_int(values, "n_pool") if values.get("n_pool") else None,
                     block=block, stride=stride or None,
                     integrator=str(values.get("integrator", "euler")),
                     graph=str(values.get("graph", "undirected")), response=kind,
                     response_tau_max=float(tau_max), policy=policy_name, n_pursuers=k_p,
                     belief_response=belief_kind, obs_latency=float(obs_latency))
    shape = str(sc["shape"])
    seed = _int(sc, "seed", 0)
    if seed >= 2**31:
        raise ParameterError(f"seed must be an integer in [0, 2^31), got {seed}")
    scen_kw = dict(
        n=n, shape=shape, start_distance=start, seed=seed, cfg=cfg,
        lateral_offset=_num(sc, "lateral_offset"), altitude=_num(sc, "altitude"),
        spacing=None if sc["spacing"] is None else validate.check_number(
            "spacing", sc["spacing"], lo=0, lo_open=True),
        sigma=validate.check_number("sigma", sc["sigma"], lo=0),
        relax_t=None if sc["relax_t"] is None else validate.check_number(
            "relax_t", sc["relax_t"], lo=0),
        pursuer_offset=(_num(sc, "pursuer_along"), _num(sc, "pursuer_lateral"),
                        _num(sc, "pursuer_up")),
        linear_angle_deg=_num(sc, "linear_angle_deg"), pursuer_on=pursuer_on,
        n_pursuers=k_p, pursuer_spacing=_num(sc, "pursuer_spacing"), response=response,
        wind=wind)
    if shape not in SHAPES:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)}, got {sc['shape']!r}")
    if n > n_max:
        raise ParameterError(f"n={n} exceeds n_max={n_max}")
    # refuse what cannot run before anything is allocated (steps, pair temporaries, records)
    validate.check_run(f"preset {name}", steps=steps, bytes_=validate.estimate_run_bytes(
        n_max, records=steps // stride if stride else 0))
    scen = make_scenario(flock, herd, **scen_kw).replace(policy_params=pol_params,
                                                         belief=belief, obs=obs)
    info = dict(preset=name, **{k: v for k, v in sc.items()}, steps=steps, policy=policy_name,
                n_pursuers=k_p)
    info.update({POLICY_PREFIX + k: v for k, v in policy_overrides(values).items()})
    info.update({f.name: float(getattr(herd, f.name)) for f in dataclasses.fields(herd)})
    info.update({k: switch_name(k, getattr(herd, k)) for k in SWITCHES})
    info.update(dict(dt=dt, m=cfg.m, n_samples=cfg.n_samples, block=cfg.block, v_d=list(v_d)))
    info.update({"response": kind, "response.tau_max": float(tau_max)})
    info.update({f"response.{k}": float(getattr(response, k))
                 for k in ResponseParams.field_names()})
    info.update({f"wind.{k}": float(getattr(wind, k)) for k in WindParams.field_names()})
    bel = flock if belief is None else belief
    info.update({f"belief.{k}": float(getattr(bel, k)) for k in BELIEF_FIELDS})
    info.update({"belief.response": cfg.planning_response, "obs.latency": cfg.obs_latency})
    ob = ObsParams.defaults() if obs is None else obs
    info.update({f"obs.{k}": float(getattr(ob, k)) for k in ObsParams.field_names()})
    return scen, cfg, info


def _num(d, k) -> float:
    v = d[k]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ParameterError(f"{k} must be a finite number, got {v!r}")
    return float(v)


def _int(d, k, lo: int | None = None) -> int:
    return validate.check_int(k, d[k], lo)
