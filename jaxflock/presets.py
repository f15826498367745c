"""Named scenarios: the paper's Section VIII simulations (Figs. 16-18) and Table I alone.

A preset is a dict of keys of ``jaxflock.settings`` (the one key table). ``build(name,
overrides)`` turns it, with ``--set KEY=VALUE`` pairs or a TOML config as ``overrides``, into
(Scenario, HerdConfig, info). Every value the paper does not give is documented in
docs/parameters.md.
"""
from __future__ import annotations

import math
from typing import Any

from jaxflock import paper, settings, validate
from jaxflock.herding import SHAPES, HerdConfig, HerdParams, make_scenario, policies
from jaxflock.herding.policies import base as policy_base
from jaxflock.herding.policies import mwaypoint
from jaxflock.herding.policies.store import describe as describe_policy, resolve_policy
from jaxflock.herding.pursuer import MotionParams
from jaxflock.herding.scenario import MAX_PURSUERS, SWITCHES, switch_name
from jaxflock.herding.tracker import ObsParams
from jaxflock.params import FlockParams, ParameterError
from jaxflock.response import ResponseParams
from jaxflock.wind import WindParams

__all__ = ["PRESETS", "names", "get", "resolve", "build", "default_t_max", "PAPER_HERDING_M",
           "BELIEF_FIELDS", "belief_params", "R_MIN_READINGS", "approach_bound",
           "scenario_defaults", "policy_overrides"]

#: Section VIII's herding distances (m) of Figs. 16, 17, 18, the presets' calibration targets
PAPER_HERDING_M = paper.HERDING_DISTANCE_M

#: the FlockParams fields the herder holds a belief of (model mismatch; v_d is shared)
BELIEF_FIELDS = ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com", "R_fear", "R_agg")

#: the order a run's info (the summary's record) lists the world's, m-waypoint's and the motion
#: primitives' floats in (HerdParams, MWaypointParams, MotionParams, interleaved: the record's
#: key order is fixed, whatever structure a key lands in; a field not listed follows them)
HERDING_INFO_KEYS = ("R_PZ", "s", "tau_e", "t_samp_max", "delta_w", "R_min", "eps_fly", "v_p_max",
                     "eps_div", "abort_frac", "fly_margin", "engage_margin", "k_rep", "k_hold",
                     "k_arrive", "z_half", "selection", "sampling", "node_advance", "fly_path",
                     "fly_fear_margin")


def scenario_defaults() -> dict[str, Any]:
    """The initial-condition keys (settings group ``scenario``, but ``steps``) and defaults."""
    return {k: v for k, v in settings.defaults("scenario").items() if k != "steps"}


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


def policy_overrides(values: dict[str, Any]) -> dict[str, Any]:
    """The ``policy.KEY`` entries of ``values`` as {KEY: value}."""
    p = settings.POLICY_PREFIX
    return {k[len(p):]: v for k, v in values.items()
            if isinstance(k, str) and k.startswith(p) and v is not None}


#: the names ``R_min`` may take instead of a number: the approach bound of eq. (13) from the
#: herder's belief (``approach_bound``)
R_MIN_READINGS = settings.KEYS["R_min"].choices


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
    over = settings.fields_of(values, "Scenario.belief")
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




def resolve(name: str, overrides: dict[str, Any] | None = None) -> dict[str, Any]:
    """The preset's keys with ``overrides`` applied, every override checked against the key
    table (``settings.check``; an unknown key: ParameterError with ``did you mean``);
    ``R_min = "R_agg" | "eq11" | "eq12"`` becomes the herder's number (``approach_bound``)."""
    values = get(name)
    over = {settings.normalise(k): v for k, v in (overrides or {}).items()}
    bad = [k for k in over if not settings.is_key(k)]
    if bad:
        raise settings.unknown_key_error(bad)
    values.update({k: settings.check(k, v) for k, v in over.items()})
    if isinstance(values.get("R_min"), str):  # from the belief
        values["R_min"] = approach_bound(values["R_min"], values)
    return values


def _parameters(values: dict[str, Any]):
    """The traced structures of resolved ``values``: (flock, herd, motion, m-waypoint's params,
    response, wind, belief, obs). m-waypoint's are built (checked) whatever the policy: the
    run's record lists them."""
    fp = settings.fields_of(values, "FlockParams")
    v_d = fp.pop("v_d", (1.0, 0.0, 0.0))
    try:
        v_d = tuple(float(a) for a in v_d)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"v_d must be a list of 3 numbers, got {v_d!r}") from exc
    hp = settings.fields_of(values, "HerdParams")
    mp = settings.fields_of(values, "MotionParams")
    wp = settings.fields_of(values, "MWaypointParams")
    for k, v in list(fp.items()) + list(hp.items()) + list(wp.items()) + list(mp.items()):
        if k in SWITCHES:
            continue  # a name or 0/1, checked by the structure's calibrated
        if isinstance(v, (bool, str)) or not isinstance(v, (int, float)):
            raise ParameterError(f"{k} must be a number, got {v!r}")
    flock = FlockParams.paper(v_d=v_d, **fp)
    herd = HerdParams.calibrated(**hp)
    wparams = mwaypoint.MWaypointParams.calibrated(**wp)
    motion = MotionParams.calibrated(**mp)
    response = ResponseParams.defaults(**settings.fields_of(values, "ResponseParams"))
    wind = WindParams.calm(**settings.fields_of(values, "WindParams"))
    belief = belief_params(flock, values)
    obs_over = settings.fields_of(values, "ObsParams")
    obs = ObsParams.defaults(**obs_over)
    # a perfect tracker is no tracker: the true state, the untracked program (bit for bit; the
    # traced zero-noise tracker agrees to rounding only, XLA fusing the extra operations
    # differently)
    obs = obs if any(float(v) != 0.0 for v in obs_over.values()) else None
    return flock, herd, motion, wparams, response, wind, belief, obs


def _steps(values: dict[str, Any], sc: dict[str, Any], herd: HerdParams, v_d) -> tuple[int, float]:
    """(steps, dt): ``steps`` when given, else t_max / dt with t_max's default."""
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
    steps = (validate.check_int("steps", values["steps"], 1) if values.get("steps") is not None
             else math.ceil(t_max / dt))
    return steps, dt


def _config(values: dict[str, Any], n: int, steps: int, dt: float, policy_name: str,
            k_p: int) -> HerdConfig:
    """The static config of resolved ``values`` (keys of the table landing in HerdConfig)."""
    kw = settings.fields_of(values, "HerdConfig")
    for k in ("steps", "t_max"):
        kw.pop(k, None)
    block = _int(values, "block", 1)
    if block > max(steps, _COMMON["block"]):
        raise ParameterError(f"block = {block} steps exceeds the run ({steps} steps of {dt:g} s)")
    stride = values.get("stride")
    stride = validate.check_int("stride", stride, 0) if stride else 0
    if stride and stride % block:
        stride = block * max(1, round(stride / block))
    # m-waypoint's sample counts are checked whatever the policy (the run's record lists them);
    # the policy's own static config (m-waypoint's: MWaypointConfig) travels in policy_config
    mwaypoint.make_config(values)
    kw["policy_config"] = policy_base.policy_config(policies.get(policy_name), values)
    if not isinstance(kw.get("response", "paper"), str):
        raise ParameterError(f"response must be a name, got {kw['response']!r}")
    kw.update(n_max=validate.check_int("n_max", values.get("n_max") or n, 1), steps=steps,
              dt=dt, block=block, stride=stride or None, policy=policy_name, n_pursuers=k_p,
              integrator=str(values.get("integrator", "euler")),
              graph=str(values.get("graph", "undirected")),
              response_tau_max=float(kw.get("response_tau_max", HerdConfig.response_tau_max)),
              obs_latency=float(kw.get("obs_latency", 0.0)))
    return HerdConfig(**kw)


def _policy(values: dict[str, Any], herd: HerdParams):
    """(registered policy name, number of pursuers, policy params, values with a trained
    folder's ``policy.KEY`` entries added)."""
    policy_name = values.get("policy", "mwaypoint")
    if not isinstance(policy_name, str):
        raise ParameterError(f"policy must be a name, got {policy_name!r}")
    desc = describe_policy(policy_name)  # a trained policy's folder: its path and theta digest
    policy_name, folder_over = resolve_policy(policy_name)  # a trained policy's folder
    values = dict(values, **desc)
    if folder_over:
        values = dict(values, **{settings.POLICY_PREFIX + k: v for k, v in folder_over.items()})
    k_p = _int(values, "n_pursuers", 1) if "n_pursuers" in values else 1
    pol = policies.get(policy_name)
    if not 1 <= k_p <= MAX_PURSUERS:
        raise ParameterError(f"n_pursuers must be in 1..{MAX_PURSUERS}, got {k_p}")
    return (policy_name, k_p,
            policy_base.policy_params(pol, k_p, herd, policy_overrides(values), values), values)


def build(name: str, overrides: dict[str, Any] | None = None, pursuer_on: bool = True):
    """Preset ``name`` with ``overrides`` -> (Scenario, HerdConfig, info dict of all settings)."""
    values = resolve(name, overrides)
    flock, herd, motion, wparams, response, wind, belief, obs = _parameters(values)
    if values.get("response") == "delayed":
        tau_max = float(values.get("response.tau_max", HerdConfig.response_tau_max))
        if float(response.tau_r) > tau_max + 1e-12:
            raise ParameterError(f"response.tau_r ({float(response.tau_r)} s) exceeds "
                                 f"response.tau_max ({tau_max} s, the delay buffer's length)")
    sc = scenario_defaults()
    sc.update({k: v for k, v in values.items() if k in sc})
    n = _int(sc, "n", 1)
    steps, dt = _steps(values, sc, herd, flock.v_d)
    policy_name, k_p, pol_params, values = _policy(values, herd)
    cfg = _config(values, n, steps, dt, policy_name, k_p)
    shape = str(sc["shape"])
    seed = _int(sc, "seed", 0)
    if seed >= 2**31:
        raise ParameterError(f"seed must be an integer in [0, 2^31), got {seed}")
    if shape not in SHAPES:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)}, got {sc['shape']!r}")
    if n > cfg.n_max:
        raise ParameterError(f"n={n} exceeds n_max={cfg.n_max}")
    # refuse what cannot run before anything is allocated (steps, pair temporaries, records)
    validate.check_run(f"preset {name}", steps=steps, bytes_=validate.estimate_run_bytes(
        cfg.n_max, records=steps // cfg.stride if cfg.stride else 0))
    validate.check_step(f"preset {name}", dt, **step_model(flock, n, cfg, herd.R_min,
                                                             pursuer_on))
    scen = make_scenario(flock, herd, **_scenario_kwargs(sc, cfg, pursuer_on, response, wind),
                         motion=motion)
    scen = scen.replace(policy_params=pol_params, belief=belief, obs=obs)
    return scen, cfg, _info(name, values, sc, cfg, flock, (herd, wparams, motion), response,
                            wind, belief, obs)


def _scenario_kwargs(sc: dict[str, Any], cfg: HerdConfig, pursuer_on: bool, response, wind):
    """make_scenario's keywords from the initial-condition keys ``sc``."""
    return dict(
        n=_int(sc, "n", 1), shape=str(sc["shape"]), start_distance=_num(sc, "start_distance"),
        seed=_int(sc, "seed", 0), cfg=cfg,
        lateral_offset=_num(sc, "lateral_offset"), altitude=_num(sc, "altitude"),
        spacing=None if sc["spacing"] is None else validate.check_number(
            "spacing", sc["spacing"], lo=0, lo_open=True),
        sigma=validate.check_number("sigma", sc["sigma"], lo=0),
        relax_t=None if sc["relax_t"] is None else validate.check_number(
            "relax_t", sc["relax_t"], lo=0),
        pursuer_offset=(_num(sc, "pursuer_along"), _num(sc, "pursuer_lateral"),
                        _num(sc, "pursuer_up")),
        linear_angle_deg=_num(sc, "linear_angle_deg"), pursuer_on=pursuer_on,
        n_pursuers=cfg.n_pursuers, pursuer_spacing=_num(sc, "pursuer_spacing"),
        response=response, wind=wind)


def _info(name, values, sc, cfg, flock, herding, response, wind, belief,
          obs) -> dict[str, Any]:
    """Every setting of a built run, by key (the summary's and the manifest's record);
    ``herding``: (HerdParams, MWaypointParams, MotionParams)."""
    info = dict(preset=name, **sc, steps=cfg.steps, policy=cfg.policy,
                n_pursuers=cfg.n_pursuers,
                **{k: values[k] for k in ("policy_folder", "policy_theta_sha256") if k in values})
    info.update({settings.POLICY_PREFIX + k: v for k, v in policy_overrides(values).items()})
    floats = {k: float(getattr(st, k)) for st in herding for k in st.field_names()}
    info.update({k: floats[k] for k in HERDING_INFO_KEYS + tuple(sorted(set(floats)
                                                                        - set(HERDING_INFO_KEYS)))})
    info.update({k: switch_name(k, floats[k]) for k in SWITCHES})
    wc = mwaypoint.make_config(values)
    info.update(dict(dt=cfg.dt, m=wc.m, n_samples=wc.n_samples, block=cfg.block,
                     v_d=[float(a) for a in flock.v_d]))
    info.update({"response": cfg.response, "response.tau_max": float(cfg.response_tau_max)})
    info.update({f"response.{k}": float(getattr(response, k))
                 for k in ResponseParams.field_names()})
    info.update({f"wind.{k}": float(getattr(wind, k)) for k in WindParams.field_names()})
    bel = flock if belief is None else belief
    info.update({f"belief.{k}": float(getattr(bel, k)) for k in BELIEF_FIELDS})
    info.update({"belief.response": cfg.planning_response, "obs.latency": cfg.obs_latency})
    ob = ObsParams.defaults() if obs is None else obs
    info.update({f"obs.{k}": float(getattr(ob, k)) for k in ObsParams.field_names()})
    return info


def step_model(flock, n: int, cfg, R_min, pursuer_on: bool = True) -> dict[str, Any]:
    """The arguments of ``validate.step_limit`` for a herding scenario."""
    return dict(n=int(n), k_s=float(flock.k_s), k_a=float(flock.k_a), k_g=float(flock.k_g),
                R_safe=float(flock.R_safe), R_com=float(flock.R_com),
                k_p=float(flock.k_p) if pursuer_on else 0.0, R_min=float(R_min),
                n_pursuers=int(cfg.n_pursuers), integrator=str(cfg.integrator))


def _num(d, k) -> float:
    v = d[k]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)):
        raise ParameterError(f"{k} must be a finite number, got {v!r}")
    return float(v)


def _int(d, k, lo: int | None = None) -> int:
    return validate.check_int(k, d[k], lo)
