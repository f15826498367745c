"""Herding parameters (traced), herding configuration (static) and one herding scenario (pytree).

``HerdParams`` holds every float of Algorithms 1-2 and of the objective (Section II-C); the paper
gives only m = 5 and the approach bounds 8 m / 5 m, everything else is a documented choice
(docs/parameters.md). ``HerdConfig`` fixes shapes and loop lengths. ``Scenario`` bundles the flock
and herd parameters with the initial state, so a sweep vmaps over (key, Scenario).
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import cache, flocks, struct
from jaxflock.params import FlockParams, ParameterError, StaticConfig

__all__ = ["HerdParams", "HerdConfig", "Scenario", "make_scenario", "SHAPES", "SWITCHES",
           "switch_code", "switch_name"]

SHAPES = ("dense", "linear")

#: the largest number of pursuers (HerdConfig.n_pursuers)
MAX_PURSUERS = 4

#: The readings of Algorithms 1-2 as switches (docs/interpretations.md): name -> (code 0, code 1).
#: Each is a traced HerdParams field holding 0.0 or 1.0 (so a sweep may vary it per row); the
#: names are accepted wherever a value enters (``--set selection=paper``, TOML, sweep axes).
SWITCHES = {
    "selection": ("greedy", "paper"),
    "sampling": ("box", "paper"),
    "node_advance": ("latched", "paper"),
    # FLY between waypoints (m-waypoint): code 0 ``inside`` slides round the flock at the
    # node's clearance; code 1 ``outside`` keeps R_fear + fly_fear_margin from every bird
    "fly_path": ("inside", "outside"),
}

#: the switches' defaults (HerdParams.calibrated and the presets), chosen from the ablation of
#: docs/interpretations.md: the printed algorithms (paper / paper / paper) came out closest to
#: the paper's five numbers; selection is the one switch that moves them beyond the seed spread
DEFAULT_SWITCHES = dict(selection=1.0, sampling=1.0, node_advance=1.0, fly_path=0.0)


def switch_code(key: str, value) -> float:
    """0.0 or 1.0 for a switch given by name (``"paper"``) or code (0/1); ParameterError else."""
    names = SWITCHES[key]
    if isinstance(value, str):
        if value not in names:
            raise ParameterError(f"{key} must be one of {' | '.join(names)}, got {value!r}")
        return float(names.index(value))
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or float(value) not in (0.0, 1.0):
        raise ParameterError(f"{key} must be one of {' | '.join(names)}, got {value!r}")
    return float(value)


def switch_name(key: str, code) -> str:
    return SWITCHES[key][int(round(float(code)))]


@struct.dataclass
class HerdParams:
    """Floats of the herding problem and of Algorithms 1-2 (m, s, m/s). All traced.

    Attributes:
      R_PZ: protected-zone (cylinder) radius, m.
      s: margin of the loci beyond the PZ (R_div = R_PZ + s; the paper asks s > R_F), m.
      tau_e: engagement duration of ENGAGE, s.
      t_samp_max: waypoint-set age after which Alg. 1 refreshes it, s.
      delta_w: least separation of two waypoints (Definition 2), m.
      R_min: approach bound of eq. (13) (the scenario's: 8 m in Fig. 16, R_agg = 5 m in 17-18), m.
      eps_fly: arrival tolerance of FLY (the epsilon of Alg. 1 line 9), m.
      v_p_max: pursuer speed limit, m/s.
      eps_div: Alg. 1 line 3 epsilon_1: herding ends within eps_div of x_div (horizontal), m.
      abort_frac: ENGAGE aborts when two neighbouring birds of N_p are > abort_frac * R_com apart.
      fly_margin: FLY potential-field buffer beyond R_min, m.
      engage_margin: ENGAGE repulsion buffer beyond R_min, m.
      k_rep: potential-field repulsion speed at R_min, m/s.
      k_hold: ENGAGE station-keeping gain, 1/s.
      k_arrive: FLY arrival gain (relative speed <= k_arrive * distance), 1/s.
      z_half: vertical half-extent of Alg. 2's sampling box beyond the flock's altitudes, m
        (0: waypoints at the flock's mean altitude).
      selection: Alg. 2 lines 6-14: 0 ``greedy`` (best rho, drop all within delta_w, m times),
        1 ``paper`` (accept in sample order when rho > 0 and > delta_w from every accepted one,
        then sort by rho and keep m).
      sampling: MaxSampleNumber counts 0 ``box`` draws (``HerdConfig.n_samples``), 1 ``paper``
        samples that lie in X_p (``HerdConfig.n_eval`` of them, from a pool of
        ``HerdConfig.n_pool`` draws: the static-shape equivalent of "draw until").
      node_advance: Alg. 1 lines 9/17: 0 ``latched`` (FLY until within eps_fly, then ENGAGE
        for tau_e, then the next node; the set refreshes when a node ends), 1 ``paper`` (the
        distance is re-tested every control period, ENGAGE only while within eps_fly, the node
        ends tau_e after its first arrival, and line 14's refresh test runs every period).
      fly_path: FLY between waypoints: 0 ``inside`` (slide round the flock at the node's own
        clearance clipped to [R_min, R_min + fly_margin]: the pursuer stays within R_fear of
        the flock and keeps pushing), 1 ``outside`` (leave to R_fear + ``fly_fear_margin`` of
        every bird, slide round the flock at that level, enter only towards the next node: the
        entry is ENGAGE, the node's tau_e runs from the arrival; docs/interpretations.md).
      fly_fear_margin: ``fly_path = outside``: the level beyond R_fear the pursuer keeps, m.
    """

    R_PZ: Any
    s: Any
    tau_e: Any
    t_samp_max: Any
    delta_w: Any
    R_min: Any
    eps_fly: Any
    v_p_max: Any
    eps_div: Any
    abort_frac: Any
    fly_margin: Any
    engage_margin: Any
    k_rep: Any
    k_hold: Any
    k_arrive: Any
    z_half: Any
    selection: Any = DEFAULT_SWITCHES["selection"]
    sampling: Any = DEFAULT_SWITCHES["sampling"]
    node_advance: Any = DEFAULT_SWITCHES["node_advance"]
    fly_path: Any = DEFAULT_SWITCHES["fly_path"]
    fly_fear_margin: Any = 1.0

    @property
    def R_div(self):
        return self.R_PZ + self.s

    @classmethod
    def calibrated(cls, **overrides: float) -> "HerdParams":
        """The calibrated defaults of docs/parameters.md; keyword overrides win."""
        values = dict(
            R_PZ=20.0, s=10.0, tau_e=4.0, t_samp_max=20.0, delta_w=4.0, R_min=8.0, eps_fly=0.5,
            v_p_max=3.0, eps_div=1.0, abort_frac=0.9, fly_margin=2.0, engage_margin=0.5,
            k_rep=2.0, k_hold=2.0, k_arrive=1.0, z_half=0.0, fly_fear_margin=1.0,
            **DEFAULT_SWITCHES,
        )
        unknown = set(overrides) - set(values)
        if unknown:
            raise ParameterError(f"unknown HerdParams field(s): {', '.join(sorted(unknown))}")
        values.update({k: switch_code(k, v) if k in SWITCHES else float(v)
                       for k, v in overrides.items()})
        hp = cls(**values)
        hp.validate()
        return hp

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "HerdParams":
        """Check concrete values; raise ``ParameterError`` naming the first bad field."""
        vals = {}
        for f in dataclasses.fields(self):
            v = np.asarray(getattr(self, f.name), dtype=float)
            if v.ndim != 0 or not math.isfinite(float(v)):
                raise ParameterError(f"{f.name} must be a finite scalar, got {v.tolist()}")
            vals[f.name] = float(v)
        positive = ("R_PZ", "s", "tau_e", "t_samp_max", "R_min", "eps_fly", "v_p_max", "eps_div",
                    "k_hold", "k_arrive")
        for name in positive:
            if vals[name] <= 0:
                raise ParameterError(f"{name} must be > 0, got {vals[name]}")
        for name in ("delta_w", "fly_margin", "engage_margin", "k_rep", "z_half",
                     "fly_fear_margin"):
            if vals[name] < 0:
                raise ParameterError(f"{name} must be >= 0, got {vals[name]}")
        for name in SWITCHES:
            switch_code(name, vals[name])
        if not 0 < vals["abort_frac"] <= 1:
            raise ParameterError(f"abort_frac must be in (0, 1], got {vals['abort_frac']}")
        return self


@dataclasses.dataclass(frozen=True)
class HerdConfig(StaticConfig):
    """Static configuration of a herding rollout (hashable; a jit static argument): the shared
    fields of ``params.StaticConfig`` (n_max, steps, dt, stride, integrator, graph) and these.

    Attributes:
      n_max: bird-axis size (birds padded with a mask).
      steps: maximum number of integration steps (rounded up to whole planning blocks).
      dt: time step, s.
      m: number of waypoints (Alg. 2).
      n_samples: MaxSampleNumber of Alg. 2.
      n_eval: rho is evaluated at the first ``n_eval`` samples that fall in X_p (a uniform
        subset of them; None or >= n_samples: all). rho is Alg. 2's expensive part. With
        ``HerdParams.sampling = paper`` this is MaxSampleNumber counted in X_p.
      n_pool: box draws per Alg. 2 call (None or less than ``n_samples``: ``n_samples``). ``sampling = box`` uses the first
        ``n_samples`` of them; ``sampling = paper`` uses all, keeping the first ``n_eval`` (or
        ``n_samples``) that lie in X_p: "draw until MaxSampleNumber samples lie in X_p" with a
        static cap (the pool), so ``paper`` differs from ``box`` only when n_pool > n_samples.
      block: planning-block length in steps: Alg. 2 runs once per block (its result is used at
        the steps of the block where Alg. 1 requests a refresh).
      stride: record the trajectory every ``stride`` steps (a multiple of ``block``);
        0 or None records nothing (summary only).
      integrator, graph: as in ``SimConfig``.
      early_exit: stop the loop once the scenario (every scenario of a vmapped batch) is done.
      frag_every: check fragmentation (R_com graph components) every this many blocks (a real
        conditional even under vmap: its predicate depends on the block index only).
      sample_3d: Alg. 2 samples in 3-D (box grown by HerdParams.z_half vertically); False
        samples at the flock's mean altitude.
      abort_every: evaluate ENGAGE's abort test every this many control periods (an (n, n) pass).
      control_every: steps per control period: Alg. 1's state machine and the pursuer's command
        run once per period and u_p is held over it (4 steps of 0.05 s: 5 Hz guidance).
      progress: call back to the host after every recorded chunk (the CLI's progress bar;
        leave False under vmap).
      response: the evasion-response model (``jaxflock.response.KINDS``; key ``response``).
      response_tau_max: ``delayed``: the longest reaction delay the ring buffer holds, s (key
        ``response.tau_max``; static: the buffer has round(tau_max / dt) + 1 slots).
      policy: the pursuer policy (``jaxflock.herding.policies`` registry: ``mwaypoint``,
        ``hold``, ``drive``); its parameters are ``Scenario.policy_params``.
      n_pursuers: number of pursuers k (1..4); eq. (5) is summed over them.
      belief_response: the response model the herder *believes* (key ``belief.response``;
        None: the true one, ``response``). m-waypoint's rho (Alg. 2) evaluates F_p (eq. 14)
        with it (``waypoints.select_waypoints``' ``model``); the flock flies ``response``.
      obs_latency: the tracker's latency, s (key ``obs.latency``; static: a ring buffer of
        round(obs_latency / dt) + 1 true states; 0: no buffer). jaxflock.herding.tracker.
    """

    steps: int = 20000
    stride: int | None = 40
    m: int = 5
    n_samples: int = 200
    n_eval: int | None = 64
    n_pool: int | None = 400
    block: int = 40
    early_exit: bool = True
    frag_every: int = 5
    progress: bool = False
    sample_3d: bool = False
    abort_every: int = 2
    control_every: int = 4
    response: str = "paper"
    response_tau_max: float = 1.0
    policy: str = "mwaypoint"
    n_pursuers: int = 1
    belief_response: str | None = None
    obs_latency: float = 0.0

    min_steps: ClassVar[int] = 1

    def check_fields(self) -> None:
        from jaxflock.validate import check_int

        for name in ("m", "n_samples", "block", "frag_every", "abort_every", "control_every",
                     "n_pursuers") + (("n_pool",) if self.n_pool is not None else ()):
            check_int(name, getattr(self, name))  # a count: "x", 1.5, true are one line
        for name in ("m", "n_samples", "block", "frag_every", "abort_every", "control_every"):
            if int(getattr(self, name)) < 1:
                raise ParameterError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.n_pool is not None and int(self.n_pool) < 1:
            raise ParameterError(f"n_pool must be >= 1, got {self.n_pool}")
        from jaxflock.validate import check_cap

        check_cap("n_samples", int(self.n_samples), "n_samples")
        if self.n_pool is not None:
            check_cap("n_pool", int(self.n_pool), "n_pool")
        check_cap("block", int(self.block), "block")
        for name in ("early_exit", "progress", "sample_3d"):
            if not isinstance(getattr(self, name), bool):
                raise ParameterError(f"{name} must be true or false, got {getattr(self, name)!r}")
        if self.n_eval is not None:
            if isinstance(self.n_eval, bool) or int(self.n_eval) < 0:
                raise ParameterError(f"n_eval must be an integer >= 0 (0: all samples), got "
                                     f"{self.n_eval!r}")
            if int(self.n_eval) == 0:  # documented: 0 evaluates rho at every sample
                object.__setattr__(self, "n_eval", None)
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
    def pool(self) -> int:
        """Box draws per Alg. 2 call: n_pool, at least n_samples."""
        return max(int(self.n_samples), int(self.n_pool or 0))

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
      flock: FlockParams. herd: HerdParams.
      x0, v0: (n_max, 3) initial bird positions (m) and velocities (m/s); padded rows zero.
      mask: (n_max,) bool, real birds.
      x_p0: (3,) initial pursuer position (one pursuer) or (k, 3) positions, m.
      pursuer_on: float 1.0 (pursuer active) or 0.0 (--no-pursuer: k_p is switched off).
      response: ``jaxflock.response.ResponseParams`` of the model ``HerdConfig.response``
        (None: the defaults; eq. 5 reads none of them).
      wind: ``jaxflock.wind.WindParams`` (None: calm air).
      policy_params: the pursuer policy's parameters (a pytree; ``()`` for m-waypoint).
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


#: the modules whose code builds ``make_scenario``'s start flock (its cache key)
START_SOURCES = flocks.RELAX_SOURCES + ("herding/scenario",)


def make_scenario(flock_params: FlockParams, herd_params: HerdParams, *, n: int, shape: str,
                  start_distance: float, seed: int = 0, cfg: HerdConfig | None = None,
                  lateral_offset: float = 0.0, altitude: float = 0.0, spacing: float | None = None,
                  sigma: float = 0.5, relax_t: float | None = None,
                  pursuer_offset=(30.0, 0.0, 0.0), linear_angle_deg: float = 0.0,
                  pursuer_on: bool = True, n_pursuers: int = 1,
                  pursuer_spacing: float = 10.0, response=None, wind=None) -> Scenario:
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
                    pursuer_on=1.0 if pursuer_on else 0.0, response=response, wind=wind)
