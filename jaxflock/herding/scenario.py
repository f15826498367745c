"""The herding world's parameters (traced), the herding configuration (static) and one herding
scenario (pytree).

``HerdParams`` holds the floats the world owns: the protected zone and the loci (R_PZ, s), the
approach bound of eq. (13) (R_min), the pursuer's speed limit (v_p_max) and the termination
tolerance (eps_div); the paper gives the approach bounds 8 m / 5 m, everything else is a
documented choice (docs/parameters.md). A policy's own parameters live with the policy
(m-waypoint's ``MWaypointParams`` / ``MWaypointConfig`` in policies/mwaypoint.py, carried as
``Scenario.policy_params`` / ``HerdConfig.policy_config``), the motion primitives' floats the
policies share with ``pursuer.MotionParams`` (``Scenario.motion``). ``HerdConfig`` fixes shapes
and loop lengths. ``Scenario`` bundles the flock, world, motion and policy parameters with the
initial state, so a sweep vmaps over (key, Scenario). ``calibrated_parts`` routes the flat key
names (``R_min``, ``tau_e``, ``fly_margin``) to the structure each belongs to.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import cache, flocks, struct
from jaxflock.herding.pursuer import MotionParams
from jaxflock.herding.switches import (DEFAULT_SWITCHES, SWITCHES, check_scalars, switch_code,
                                       switch_name)
from jaxflock.params import FlockParams, ParameterError, StaticConfig

__all__ = ["HerdParams", "HerdConfig", "Scenario", "make_scenario", "SHAPES", "SWITCHES",
           "switch_code", "switch_name", "calibrated_parts", "DEFAULT_SWITCHES"]

SHAPES = ("dense", "linear")

#: the largest number of pursuers (HerdConfig.n_pursuers)
MAX_PURSUERS = 4


@struct.dataclass
class HerdParams:
    """Floats of the herding world (m, m/s). All traced.

    Attributes:
      R_PZ: protected-zone (cylinder) radius, m.
      s: margin of the loci beyond the PZ (R_div = R_PZ + s; the paper asks s > R_F), m.
      R_min: approach bound of eq. (13) (the scenario's: 8 m in Fig. 16, R_agg = 5 m in 17-18),
        m; the safety filter keeps it at every integration step.
      v_p_max: pursuer speed limit, m/s.
      eps_div: Alg. 1 line 3 epsilon_1: herding ends within eps_div of x_div (horizontal), m.
      margin_per_sigma: the herder's own bound grows with the tracker's noise: the safety filter
        and the policy use R_min + margin_per_sigma * obs.sigma, while the run is still scored
        against R_min (a herder that knows its tracker widens its margin; 0: the bound itself).
    """

    R_PZ: Any
    s: Any
    R_min: Any
    v_p_max: Any
    eps_div: Any
    margin_per_sigma: Any = 0.0

    @property
    def R_div(self):
        return self.R_PZ + self.s

    @classmethod
    def calibrated(cls, **overrides: float) -> "HerdParams":
        """The calibrated defaults of docs/parameters.md; keyword overrides win. A policy's or
        the motion primitives' key (``tau_e``, ``fly_margin``) is refused, naming where it lives
        (``calibrated_parts`` takes the flat names)."""
        values = dict(R_PZ=20.0, s=10.0, R_min=8.0, v_p_max=3.0, eps_div=1.0,
                      margin_per_sigma=0.0)
        unknown = set(overrides) - set(values)
        if unknown:
            where = _owners(unknown)
            raise ParameterError(f"unknown HerdParams field(s): {', '.join(sorted(unknown))}"
                                 + (f" ({where}; calibrated_parts routes the flat names)"
                                    if where else ""))
        values.update({k: float(v) for k, v in overrides.items()})
        hp = cls(**values)
        hp.validate()
        return hp

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "HerdParams":
        """Check concrete values; raise ``ParameterError`` naming the first bad field."""
        vals = check_scalars(self, self.field_names())
        for name in self.field_names():
            if vals[name] < 0 or (vals[name] == 0 and name != "margin_per_sigma"):
                raise ParameterError(f"{name} must be > 0"
                                     f"{' (>= 0)' if name == 'margin_per_sigma' else ''}, "
                                     f"got {vals[name]}")
        return self


def _owners(names) -> str:
    from jaxflock.herding.policies.mwaypoint import MWaypointParams

    out = []
    for n in sorted(names):
        if n in MotionParams.field_names():
            out.append(f"{n}: MotionParams")
        elif n in MWaypointParams.field_names():
            out.append(f"{n}: MWaypointParams")
    return ", ".join(out)


def calibrated_parts(**flat: Any) -> dict[str, Any]:
    """The flat key names of the world, the motion primitives and m-waypoint routed to their
    structures: {"herd": HerdParams, "motion": MotionParams, "policy_params": MWaypointParams},
    each calibrated with its own overrides (``scenario.replace(**calibrated_parts(R_min=5.0,
    tau_e=3.0))``). An unknown name: ParameterError."""
    from jaxflock.herding.policies.mwaypoint import MWaypointParams

    groups: dict[str, dict[str, Any]] = {"herd": {}, "motion": {}, "policy_params": {}}
    for k, v in flat.items():
        if k in HerdParams.field_names():
            groups["herd"][k] = v
        elif k in MotionParams.field_names():
            groups["motion"][k] = v
        elif k in MWaypointParams.field_names():
            groups["policy_params"][k] = v
        else:
            raise ParameterError(f"unknown herding parameter {k!r}")
    return {"herd": HerdParams.calibrated(**groups["herd"]),
            "motion": MotionParams.calibrated(**groups["motion"]),
            "policy_params": MWaypointParams.calibrated(**groups["policy_params"])}


@dataclasses.dataclass(frozen=True)
class HerdConfig(StaticConfig):
    """Static configuration of a herding rollout (hashable; a jit static argument): the shared
    fields of ``params.StaticConfig`` (n_max, steps, dt, stride, integrator, graph) and these.

    Attributes:
      n_max: bird-axis size (birds padded with a mask).
      steps: maximum number of integration steps (rounded up to whole planning blocks).
      dt: time step, s.
      block: planning-block length in steps: Alg. 2 runs once per block (its result is used at
        the steps of the block where Alg. 1 requests a refresh).
      stride: record the trajectory every ``stride`` steps (a multiple of ``block``);
        0 or None records nothing (summary only).
      integrator, graph: as in ``SimConfig``.
      early_exit: stop the loop once the scenario (every scenario of a vmapped batch) is done.
      frag_every: check fragmentation (R_com graph components) every this many blocks (a real
        conditional even under vmap: its predicate depends on the block index only).
      control_every: steps per control period: Alg. 1's state machine and the pursuer's command
        run once per period and u_p is held over it (4 steps of 0.05 s: 5 Hz guidance).
      progress: call back to the host after every recorded chunk (the CLI's progress bar;
        leave False under vmap).
      response: the evasion-response model (``jaxflock.response.KINDS``; key ``response``).
      response_tau_max: ``delayed``: the longest reaction delay the ring buffer holds, s (key
        ``response.tau_max``; static: the buffer has round(tau_max / dt) + 1 slots).
      policy: the pursuer policy (``jaxflock.herding.policies`` registry: ``mwaypoint``,
        ``hold``, ``drive``, ``param``, ``mlp``); its parameters are ``Scenario.policy_params``.
      policy_config: the policy's own static configuration (hashable; m-waypoint:
        ``MWaypointConfig``, its sample counts m, n_samples, n_eval, n_pool, sample_3d,
        abort_every); None: the policy's defaults.
      n_pursuers: number of pursuers k (1..4); eq. (5) is summed over them.
      belief_response: the response model the herder *believes* (key ``belief.response``;
        None: the true one, ``response``). m-waypoint's rho (Alg. 2) evaluates F_p (eq. 14)
        with it (``waypoints.select_waypoints``' ``model``); the flock flies ``response``.
      obs_latency: the tracker's latency, s (key ``obs.latency``; static: a ring buffer of
        round(obs_latency / dt) + 1 true states; 0: no buffer). jaxflock.herding.tracker.
    """

    steps: int = 20000
    stride: int | None = 40
    block: int = 40
    early_exit: bool = True
    frag_every: int = 5
    progress: bool = False
    control_every: int = 4
    response: str = "paper"
    response_tau_max: float = 1.0
    policy: str = "mwaypoint"
    n_pursuers: int = 1
    belief_response: str | None = None
    obs_latency: float = 0.0
    policy_config: Any = None

    min_steps: ClassVar[int] = 1

    def check_fields(self) -> None:
        from jaxflock.validate import check_int

        for name in ("block", "frag_every", "control_every", "n_pursuers"):
            check_int(name, getattr(self, name))  # a count: "x", 1.5, true are one line
        for name in ("block", "frag_every", "control_every"):
            if int(getattr(self, name)) < 1:
                raise ParameterError(f"{name} must be >= 1, got {getattr(self, name)}")
        from jaxflock.validate import check_cap

        check_cap("block", int(self.block), "block")
        for name in ("early_exit", "progress"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.policy_config is not None:
            hash(self.policy_config)  # a jit static argument: a policy's config is hashable
        from jaxflock.response import check_kind
        check_kind(self.response)
        if self.belief_response is not None:
            if not isinstance(self.belief_response, str):
                raise ParameterError(f"belief.response must be a name, got "
                                     f"{self.belief_response!r}")
            try:
                check_kind(self.belief_response)
            except ParameterError as exc:
                raise ParameterError(f"belief.{exc}") from None
        la = self.obs_latency
        if isinstance(la, (bool, str)) or not isinstance(la, (int, float)) \
                or not (math.isfinite(float(la)) and 0 <= float(la) <= 10):
            raise ParameterError(f"obs.latency must be a number in [0, 10] s, got {la!r}")
        tm = float(self.response_tau_max)
        if not (math.isfinite(tm) and 0 <= tm <= 60):
            raise ParameterError(f"response.tau_max must be in [0, 60] s, got {tm}")
        if not 1 <= int(self.n_pursuers) <= MAX_PURSUERS:
            raise ParameterError(
                f"n_pursuers must be in 1..{MAX_PURSUERS}, got {self.n_pursuers}")
        from jaxflock.herding.policies import names

        if self.policy not in names():
            raise ParameterError(
                f"unknown policy {self.policy!r}; choose from {', '.join(names())}")
        if int(self.n_pursuers) > 1 and self.response != "paper":
            raise ParameterError(
                f"response {self.response!r} is implemented for one pursuer; with n_pursuers = "
                f"{self.n_pursuers} only response = 'paper' (eq. 5 summed over pursuers) runs")

    def check_stride(self) -> None:
        if int(self.block) % int(self.control_every):
            raise ParameterError(
                f"block ({self.block}) must be a multiple of control_every ({self.control_every})")
        if self.stride and int(self.stride) % int(self.block):
            raise ParameterError(
                f"stride ({self.stride}) must be a multiple of block ({self.block})")

    @property
    def planning_response(self) -> str:
        """The response model the herder plans with (``belief_response``, else ``response``)."""
        return self.response if self.belief_response is None else self.belief_response

    @property
    def n_blocks(self) -> int:
        return -(-int(self.steps) // int(self.block))

    @property
    def record(self) -> bool:
        return bool(self.stride)


@struct.dataclass
class Scenario:
    """One herding scenario (a pytree; vmap over a stacked batch of them).

    Attributes:
      flock: FlockParams. herd: HerdParams (the world's).
      x0, v0: (n_max, 3) initial bird positions (m) and velocities (m/s); padded rows zero.
      mask: (n_max,) bool, real birds.
      x_p0: (3,) initial pursuer position (one pursuer) or (k, 3) positions, m.
      pursuer_on: float 1.0 (pursuer active) or 0.0 (--no-pursuer: k_p is switched off).
      response: ``jaxflock.response.ResponseParams`` of the model ``HerdConfig.response``
        (None: the defaults; eq. 5 reads none of them).
      wind: ``jaxflock.wind.WindParams`` (None: calm air).
      policy_params: the pursuer policy's parameters (a pytree: m-waypoint's
        ``MWaypointParams``, hold's / drive's dicts, param's / mlp's ``{"theta": ...}``; ``()``:
        the policy's defaults where it has them, m-waypoint's calibrated ones).
      motion: ``pursuer.MotionParams`` of the policies' motion primitives (None: calibrated).
      belief: the herder's *belief* of the flock's gains and radii, a ``FlockParams`` (None:
        the truth, ``flock``). The policies plan with it (m-waypoint's rho, F_p, X_p's R_fear,
        the abort test); the flock flies ``flock`` (model mismatch).
      obs: ``jaxflock.herding.tracker.ObsParams`` of the tracker between the world and the
        policy (None: the policy and the safety filter see the true state).
    """

    flock: Any
    herd: Any
    x0: Any
    v0: Any
    mask: Any
    x_p0: Any
    pursuer_on: Any
    response: Any = None
    wind: Any = None
    policy_params: Any = ()
    belief: Any = None
    obs: Any = None
    motion: Any = None


#: the modules whose code builds ``make_scenario``'s start flock (its cache key)
START_SOURCES = flocks.RELAX_SOURCES + ("herding/scenario",)


def make_scenario(flock_params: FlockParams, herd_params: HerdParams, *, n: int, shape: str,
                  start_distance: float, seed: int = 0, cfg: HerdConfig | None = None,
                  lateral_offset: float = 0.0, altitude: float = 0.0, spacing: float | None = None,
                  sigma: float = 0.5, relax_t: float | None = None,
                  pursuer_offset=(30.0, 0.0, 0.0), linear_angle_deg: float = 0.0,
                  pursuer_on: bool = True, n_pursuers: int = 1,
                  pursuer_spacing: float = 10.0, response=None, wind=None,
                  motion: MotionParams | None = None) -> Scenario:
    """Build a scenario on the NumPy side (the geometry is not traced).

    The flock is a ``dense`` hexagonal patch (spacing R_safe) or a ``linear`` line abreast
    (spacing 8 m, perpendicular to v_d, turned by ``linear_angle_deg``), perturbed by N(0, sigma^2)
    in the plane (key ``seed``), relaxed without a pursuer for ``relax_t`` s (default 200 s for
    dense, 0 for linear: relaxing a line folds it up), then placed with its CG at
    ``-start_distance * v_hat + lateral_offset * v_perp + altitude * k``, every bird at v_d.
    The pursuer starts at x_cg + pursuer_offset given in (along v_hat, along v_perp, up) m:
    by default 30 m ahead of the flock, between it and the PZ (Section VII's advice). With
    ``n_pursuers`` k > 1 the pursuers start on a line abreast through that point, along v_perp,
    ``pursuer_spacing`` m apart (x_p0 then (k, 3)).

    Args:
      n: number of birds (<= cfg.n_max; padded to cfg.n_max).
      start_distance: along-track distance from the PZ centre to the CG, m (> 0).
    """
    if shape not in SHAPES:
        raise ParameterError(f"shape must be one of {', '.join(SHAPES)}, got {shape!r}")
    n = int(n)
    n_max = n if cfg is None else int(cfg.n_max)
    if n < 1:
        raise ParameterError(f"n must be >= 1, got {n}")
    if n > n_max:
        raise ParameterError(f"n={n} exceeds n_max={n_max}")
    if not (math.isfinite(start_distance) and start_distance > 0):
        raise ParameterError(f"start_distance must be > 0, got {start_distance}")
    flock_params.validate()
    herd_params.validate()
    v_d = np.asarray(flock_params.v_d, dtype=float)
    vh = np.array([v_d[0], v_d[1], 0.0])
    from jaxflock.validate import check_heading

    check_heading(v_d)  # a heading of >= 0.01 m/s: flight times grow as 1/||v_d||
    vh /= np.linalg.norm(vh)
    vp = np.cross([0.0, 0.0, 1.0], vh)
    if shape == "dense":
        sp = float(flock_params.R_safe) if spacing is None else float(spacing)
        x, mask = flocks.dense(n, sp, 0.0, n_max)
        rt = 200.0 if relax_t is None else float(relax_t)
    else:
        sp = 8.0 if spacing is None else float(spacing)
        a = math.radians(linear_angle_deg)
        direction = math.cos(a) * vp + math.sin(a) * vh
        x, mask = flocks.linear(n, sp, tuple(direction), 0.0, n_max)
        rt = 0.0 if relax_t is None else float(relax_t)
    cg = -float(start_distance) * vh + float(lateral_offset) * vp + np.array([0, 0, altitude])
    graph = "undirected" if cfg is None else cfg.graph
    # the start flock is a deterministic function of these: with the command line's cache on,
    # a later run reads it back instead of compiling and running perturb, relax and place
    key = cache.array_key("start", x, mask, int(seed), float(sigma), rt, str(graph), cg,
                          flock_params, sources=START_SOURCES)
    hit = cache.load_arrays("flocks", key) if key is not None else None
    if hit is not None and hit["x"].shape == x.shape:
        x = hit["x"]
    else:
        x = np.asarray(flocks.perturb(jax.random.PRNGKey(int(seed)), jnp.asarray(x), mask,
                                      sigma))
        if rt > 0:
            x, _ = flocks.relax(x, mask, flock_params, t=rt, graph=graph)
            x = np.asarray(x)
        x = np.asarray(flocks.place(x, mask, cg))
        x = np.where(mask[:, None], x, 0.0)
        if key is not None:
            cache.save_arrays("flocks", key, x=x)
    v = np.where(mask[:, None], v_d[None, :], 0.0)
    off = np.asarray(pursuer_offset, dtype=float)
    x_p0 = cg + off[0] * vh + off[1] * vp + np.array([0.0, 0.0, off[2]])
    k = int(n_pursuers)
    if not 1 <= k <= MAX_PURSUERS:
        raise ParameterError(f"n_pursuers must be in 1..{MAX_PURSUERS}, got {n_pursuers}")
    if k > 1:
        if not float(pursuer_spacing) >= 2.0:
            raise ParameterError(f"pursuer_spacing must be >= 2 m, got {pursuer_spacing}")
        lat = (np.arange(k) - 0.5 * (k - 1)) * float(pursuer_spacing)
        x_p0 = x_p0[None, :] + lat[:, None] * vp[None, :]
    return Scenario(flock=flock_params, herd=herd_params, x0=x, v0=v, mask=mask, x_p0=x_p0,
                    pursuer_on=1.0 if pursuer_on else 0.0, response=response, wind=wind,
                    motion=MotionParams.calibrated() if motion is None else motion.validate())
