"""The herding scenario kind (the default of ``[sweep] kind``): one m-waypoint herding run
(Algorithms 1-2 on the flock of eqs. 1-5) per scenario, through ``jaxflock.herding``.

A row starts from a named preset (``preset``, default ``paper-fig17``; jaxflock.presets) and
overrides any of its keys. Parameters a spec may fix or vary:

- ``preset`` itself (e.g. a grid over paper-fig16 / paper-fig17);
- the flock: every FlockParams field (``k_s k_a k_g k_p R_safe R_com R_fear R_agg``, ``v_d``);
- the world (HerdParams: ``R_PZ s R_min v_p_max eps_div``), m-waypoint's floats
  (MWaypointParams: ``tau_e t_samp_max delta_w eps_fly ...``) and the motion primitives'
  (MotionParams: ``fly_margin k_hold fly_path ...``), by their plain names;
  ``R_min = "R_agg"`` ties the approach bound to the row's R_agg (Fig. 17-18),
  ``"eq11"`` / ``"eq12"`` to max(R_agg, eq. 11 / 12); each from the row's ``belief.KEY``
  where it gives one (the bound is the herder's: presets.approach_bound);
- the flock's evasion response and the wind: ``response.KEY`` (jaxflock.response.ResponseParams:
  ``response.a_max``, ``response.tau_r``, ``response.width``, ``response.rate_width``,
  ``response.spread``, ``response.spread_R``) and ``wind.speed``, ``wind.heading_deg``; the model
  itself, ``response``, and the delay buffer's ``response.tau_max`` are [config] keys (static);
- the herder's belief: ``belief.KEY`` for ``k_s k_a k_g k_p R_safe R_com R_fear
  R_agg`` (unset: the truth; traced); ``belief.response`` is a [config] key (static);
- the tracker: ``obs.sigma`` (m), ``obs.sigma_v`` (m/s), ``obs.drop`` (traced);
  ``obs.latency`` (s) is a [config] key (static: the buffer's length);
- the initial condition (the presets' scenario keys): ``n``, ``shape`` (dense | linear),
  ``start_distance`` (m), ``lateral_offset``, ``altitude``, ``spacing``, ``sigma`` (m),
  ``relax_t`` (s), ``linear_angle_deg``, ``pursuer_along``, ``pursuer_lateral``,
  ``pursuer_up`` (m, pursuer start relative to the CG); the initial-condition seed is the
  row's ``seed`` ([sweep] repeats/seeds).

tau_f, the flight time between waypoints, is an outcome of the geometry and of the pursuer's
speed, not an input: sweep it through ``v_p_max`` and ``tau_e`` and read the measured ratio
``tau_f_s / tau_e_s`` from the results.

Config (static): the HerdConfig fields (``dt block integrator graph frag_every``), the
policy's own static keys (m-waypoint's MWaypointConfig: ``m n_samples n_eval n_pool``, carried as
``HerdConfig.policy_config``) and ``t_max`` (s; steps = t_max / dt; default: as the presets, from the largest start distance).
The trajectory is never recorded in a sweep.

Building: the flock of a row is made once (perturbed with the row's ``seed``, relaxed) and cached
by everything but the start distance and the response/wind keys; a row's start distance
translates the cached flock and pursuer along v_d. So a D_p,min search builds one flock per
scenario, not one per candidate.
"""
from __future__ import annotations

import functools
import math
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import herding as h
from jaxflock import presets, settings
from jaxflock.herding.policies import base as policy_base
from jaxflock.herding.policies import mwaypoint
from jaxflock.herding.policies.store import resolve_policy
from jaxflock.herding.pursuer import MotionParams
from jaxflock.errors import ParameterError
from jaxflock.params import DEFAULT_V_D
from jaxflock.sweep.kinds import FLOCK_FIELDS, flock_params_from_row
from jaxflock.validate import check_heading, check_number
from jaxflock import validate

__all__ = ["HerdingKind", "StrictHerding", "resolve"]

#: the preset a herding row starts from when the spec names none
DEFAULT_PRESET = "paper-fig17"
#: the reference start distance of the cached flock (a row translates it to its own)
_D_REF = 100.0
#: HerdConfig fields a spec may set in [config] (the rest are fixed by the engine)
_CONFIG_SKIP = {"n_max", "stride", "steps", "progress"}


def _row_keys() -> tuple[str, ...]:
    """Keys a herding row may set: preset and every traced key of the key table (the flock,
    the world, m-waypoint's floats, the response's, the wind, the belief, the tracker), the
    initial condition (not seed/t_max/steps) and the policies' ``policy.KEY``."""
    scenario = [k for k in presets.scenario_defaults() if k not in ("seed", "t_max")]
    traced = [k for k in settings.names(static=False) if settings.KEYS[k].group != "scenario"]
    keys = ["preset"] + list(FLOCK_FIELDS) + ["v_d"] + list(presets.HERDING_INFO_KEYS)
    keys += scenario + traced + list(settings.policy_keys())
    return tuple(dict.fromkeys(keys))


def resolve(row: dict) -> dict[str, Any]:
    """The full settings of a row: its preset's values, then the row's own (non-None) values;
    ``R_min = "R_agg" | "eq11" | "eq12"`` becomes the number (presets.approach_bound).
    Includes ``seed``. The scenario table does this once per row (``HerdingKind.resolve_row``);
    the kind's other methods take resolved rows."""
    name = row.get("preset") or DEFAULT_PRESET
    vals = presets.scenario_defaults()
    vals.update(presets.get(name))
    for k, v in row.items():
        if v is not None and k not in ("scenario_id", "bucket", "preset"):
            vals[k] = v
    if isinstance(vals.get("R_min"), str):  # "R_agg" | "eq11" | "eq12": the herder's bound,
        vals["R_min"] = presets.approach_bound(vals["R_min"], vals)  # from its belief
    vals["preset"] = name
    return vals


def _freeze(v):
    return tuple(v) if isinstance(v, list) else v


@functools.lru_cache(maxsize=4096)
def _base_scenario(frozen: tuple, n_max: int, graph: str = "undirected",
                   policy: str = "mwaypoint", n_pursuers: int = 1):
    """The preset's scenario at the reference start distance, cached by everything else.

    The flock is relaxed on the sweep's neighbour graph (``graph``, a config field), the graph
    it is then herded on."""
    vals = {k: (list(v) if isinstance(v, tuple) else v) for k, v in frozen}
    name = vals.pop("preset")
    over = {k: v for k, v in vals.items()
            if settings.is_key(k) and k not in _static_keys() and v is not None}
    over.update(start_distance=_D_REF, t_max=1.0, n_max=int(n_max), stride=0, graph=str(graph),
                policy=str(policy), n_pursuers=int(n_pursuers))
    with validate.limits(check_dt=False):  # the spec's dt was checked (SweepSpec), not 0.05
        scen, _, _ = presets.build(name, over)
    return _as_numpy(scen)


def _as_numpy(tree):
    def conv(a):
        a = np.asarray(a)
        if a.dtype.kind == "f":
            a = a.astype(np.float64)
        a.setflags(write=False)
        return a

    return jax.tree_util.tree_map(conv, tree)


class HerdingKind:
    """One herding run per scenario (see the module docstring)."""

    name = "herding"
    supports_dpmin = True

    def parameters(self) -> dict[str, str]:
        out = {}
        for k in _row_keys():
            if k == "preset":
                out[k] = "named preset (jaxflock.presets)"
                continue
            key = settings.lookup(k)
            out[k] = f"{key.doc} ({key.target})" if key.group != "policy" else \
                "pursuer policy parameter"
        return out

    def defaults(self) -> dict[str, Any]:
        d = {k: None for k in _row_keys()}  # None: the preset's value
        d["preset"] = DEFAULT_PRESET
        return d

    def coerce(self, key, value):
        return int(round(value)) if key == "n" else value

    def resolve_row(self, row: dict) -> dict[str, Any]:
        """A row of the scenario table resolved against its preset (``resolve``), once; the
        methods below take resolved rows."""
        return resolve(row)

    def check_value(self, key, value):
        if key == "preset":
            if not isinstance(value, str):
                raise ParameterError("preset must be a name")
            presets.get(value)  # unknown name: ParameterError listing the presets
            return
        settings.check(key, value)

    def check_config(self, config: dict) -> dict:
        allowed = (set(_static_keys()) | {"t_max"}) - _CONFIG_SKIP
        for k in config:
            if k not in allowed:
                raise ParameterError(f"unknown [config] key {k!r}"
                                     f"{settings.suggest(k, allowed)} (known: "
                                     f"{', '.join(sorted(allowed))})")
            settings.check(k, config[k])
        # HerdConfig's checks, dt and t_max (> 0 s) among them
        self.make_config(dict(config, t_max=config.get("t_max", 1.0)), 8)
        return dict(config)

    def finalize_config(self, config: dict, table, spec) -> dict:
        """Fill ``t_max`` when the spec leaves it out, as the presets do: time for the CG to fly
        past the PZ at 1.5x slower than ||v_d||, from the largest start distance of the sweep
        (``[dpmin] hi`` in dpmin mode). The loop exits early once a batch of lanes is done."""
        if "t_max" in config:
            return config
        worst = 0.0
        for r in _distinct(table):
            d = spec.dpmin.hi if spec.mode == "dpmin" else float(r["start_distance"])
            hp = h.HerdParams.calibrated(**{k: float(r[k]) for k in ("R_PZ", "s")
                                            if r.get(k) is not None})
            speed = check_heading(r.get("v_d", DEFAULT_V_D))
            worst = max(worst, presets.default_t_max(d, hp, speed))
        return dict(config, t_max=float(math.ceil(worst)))

    def check_row(self, r: dict):
        p = flock_params_from_row(r)
        check_heading(p.v_d)
        _herding_params(r)
        presets.ResponseParams.defaults(**_floats(settings.fields_of(r, "ResponseParams")))
        presets.WindParams.calm(**_floats(settings.fields_of(r, "WindParams")))
        presets.belief_params(p, {k: float(v) for k, v in r.items()
                                  if k.startswith("belief.") and settings.is_key(k)
                                  and v is not None and not settings.KEYS[k].static})
        presets.ObsParams.defaults(**_floats(settings.fields_of(r, "ObsParams")))

    def step_model(self, row: dict, cfg) -> dict[str, Any]:
        """``validate.step_limit``'s arguments for a resolved row under ``cfg``."""
        p = flock_params_from_row(row)
        R_min = row.get("R_min")
        R_min = float(R_min) if isinstance(R_min, (int, float)) else float(p.R_agg)
        return presets.step_model(p, int(row["n"]), cfg, R_min)

    def check_policy(self, row: dict, cfg) -> None:
        """The row's ``policy.KEY`` values against the policy of ``cfg`` (its make_params), so
        that a key the policy does not take is refused before any folder is written."""
        from jaxflock.herding import policies

        hp, _, _ = _herding_params(row)
        policy_base.policy_params(policies.get(str(cfg.policy)), int(cfg.n_pursuers), hp,
                                  presets.policy_overrides(row), row)

    def make_config(self, config: dict, n_max: int):
        common = {k: v for k, v in presets.PRESETS[DEFAULT_PRESET].items()
                  if k in _static_keys() and k not in _CONFIG_SKIP}
        static = dict(common, **{k: v for k, v in config.items() if k != "t_max"})
        kw = settings.fields_of(static, "HerdConfig")
        dt = check_number("dt", kw.get("dt", h.HerdConfig().dt), lo=0, lo_open=True)
        check_number("t_max", config["t_max"], lo=0, lo_open=True)
        # m-waypoint's counts checked whatever the policy (as the presets); the policy's own
        # static config (n_eval = 0: rho at every sample) travels in policy_config
        mwaypoint.make_config(static)
        from jaxflock.herding import policies

        pol = policies.get(str(kw.get("policy", h.HerdConfig.policy)))
        return h.HerdConfig(n_max=int(n_max), steps=max(1, int(math.ceil(config["t_max"] / dt))),
                            stride=0, policy_config=policy_base.policy_config(pol, static), **kw)

    def R_div(self, r: dict) -> float:
        """R_div = R_PZ + s (Section II-C) of a resolved row, m."""
        hp = h.HerdParams.calibrated()
        return float(r.get("R_PZ", hp.R_PZ)) + float(r.get("s", hp.s))

    def build(self, row: dict, cfg):
        """The scenario of a resolved row (``start_distance`` may be overridden)."""
        r = {k: v for k, v in row.items() if k not in ("scenario_id", "bucket")}
        d = float(r.pop("start_distance"))
        # the response and wind keys do not change the initial flock: applied after the cache
        # (nor do the belief and the tracker: the herder's, not the flock's)
        late = {k for k in r if k in settings.KEYS and not settings.KEYS[k].static
                and settings.KEYS[k].group in _LATE_GROUPS}
        rk = _floats(settings.fields_of({k: r[k] for k in late}, "ResponseParams"))
        wk = _floats(settings.fields_of({k: r[k] for k in late}, "WindParams"))
        bk = {k: float(r[k]) for k in late if settings.KEYS[k].group == "belief"
              and r[k] is not None}
        ok = _floats(settings.fields_of({k: r[k] for k in late}, "ObsParams"))
        frozen = tuple(sorted((k, _freeze(v)) for k, v in r.items() if k not in late))
        sc = _base_scenario(frozen, int(cfg.n_max), str(cfg.graph), str(cfg.policy),
                            int(cfg.n_pursuers))
        # the belief always set (the truth where a row gives none: the same program, bit for
        # bit), so a belief axis does not recompile; the tracker where the row names an obs.KEY
        # (every row of a spec with an obs axis: sigma = 0 rows run it with zero noise, equal to
        # the untracked run to rounding only); none otherwise (the true state, as before)
        sc = sc.replace(response=_as_numpy(presets.ResponseParams.defaults(**rk)),
                        wind=_as_numpy(presets.WindParams.calm(**wk)),
                        belief=_as_numpy(presets.belief_params(sc.flock, bk) or sc.flock),
                        obs=_as_numpy(presets.ObsParams.defaults(**ok)) if ok else None)
        v_d = np.asarray(sc.flock.v_d, dtype=np.float64)
        vh = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
        shift = (_D_REF - d) * vh
        mask = np.asarray(sc.mask, bool)
        return sc.replace(x0=np.where(mask[:, None], sc.x0 + shift[None, :], 0.0),
                          x_p0=sc.x_p0 + shift)

    def run(self, key, inputs, cfg):
        summary, _ = h.herd(key, inputs, cfg)
        return {k: jnp.asarray(v) for k, v in summary.items() if jnp.ndim(v) == 0}

    def expand_spec(self, data: dict, src: str = "<spec>") -> dict:
        """A trained policy's folder as the spec's policy: ``[config] policy = "DIR"`` (DIR holds
        ``policy.json``, ``jaxflock.herding.policies.store``) becomes the folder's registered policy in
        [config] and its ``theta`` as ``policy.theta`` in [base]. The policy's kind is static, so
        one folder per spec (a grid over folders of one kind: ``[grid] "policy.theta"``).
        ``data``: the spec's sections with dotted keys flattened; returns a new dict. A bad
        folder, or a theta given twice: ParameterError naming ``src`` (the spec's source)."""
        config = dict(data.get("config", {}))
        pol = config.get("policy")
        if not isinstance(pol, str):
            return data
        try:
            name, over = resolve_policy(pol)  # a folder without policy.json
        except (ParameterError, OSError) as exc:
            raise ParameterError(f"{src}: [config] policy: {exc}") from None
        if not over:
            return data
        key = settings.POLICY_PREFIX + "theta"
        for sec in ("base", "grid", "zip", "random"):
            if key in data.get(sec, {}):
                raise ParameterError(f"{src}: [config] policy = {pol!r} sets {key} from the "
                                     f"folder; do not set [{sec}] {key} too")
        out = dict(data)
        out["config"] = dict(config, policy=name)
        out["base"] = dict(data.get("base", {}), **{key: list(over["theta"])})
        return out


class StrictHerding:
    """The herding kind with ``success`` also requiring the pursuer never inside the PZ (issue
    13's constraint on optimised policies; the paper's m-waypoint success does not ask it).
    Registered as the sweep kind ``herding-strict``; ``jaxflock policy eval`` uses it for the
    trained policy."""

    name = "herding-strict"
    supports_dpmin = True

    def __init__(self, base):
        self._base = base

    def __getattr__(self, k):
        return getattr(self._base, k)

    def run(self, key, inputs, cfg):
        out = self._base.run(key, inputs, cfg)
        out["success"] = out["success"] & ~out["pursuer_entered_pz"]
        return out


def _static_keys() -> tuple[str, ...]:
    """The key table's static keys (a [config] key: a field of HerdConfig)."""
    return settings.names(static=True)


#: the groups whose traced keys do not change the initial flock (applied after its cache)
_LATE_GROUPS = ("response", "wind", "belief", "obs")


def _herding_params(r: dict):
    """(HerdParams, MWaypointParams, MotionParams) of a resolved row's plain keys (checked)."""
    return (h.HerdParams.calibrated(**_floats(settings.fields_of(r, "HerdParams"))),
            mwaypoint.MWaypointParams.calibrated(**settings.fields_of(r, "MWaypointParams")),
            MotionParams.calibrated(**settings.fields_of(r, "MotionParams")))


def _floats(d: dict) -> dict:
    return {k: float(v) for k, v in d.items()}


def _distinct(table):
    cols = [c for c in table.columns if c not in ("scenario_id", "seed", "bucket")]
    seen, out = set(), []
    for row in table.to_dict("records"):
        key = tuple(_freeze(row[c]) for c in cols)
        if key not in seen:
            seen.add(key)
            out.append(row)
    return out
