"""m-waypoint (Algorithms 1-2 of the paper) behind the policy interface.

``plan`` runs Alg. 2 once per planning block, at its start, on the block's initial flock
(waypoints relative to x_cg); ``act`` is Alg. 1's state machine (take the fresh set where a
refresh was requested, FLY/ENGAGE, lines 9-13) and the FLY/ENGAGE command (``pursuer.command``);
``after`` is the end-of-period part of Alg. 1 (the ENGAGE end after tau_e or on the abort test of
Section V-C, node advance, line 14's refresh request) on the flock after the period's dynamics.
Under vmap, where both sides of a cond run, resampling so costs one Alg. 2 per block; the set
Alg. 1 takes is at most one block old.

Parameters: the floats of Algs. 1-2 are ``MWaypointParams`` (traced, the policy's ``params``:
``Scenario.policy_params``), the sample counts ``MWaypointConfig`` (static,
``HerdConfig.policy_config``); both are filled from the key table's ``mwaypoint`` group (plain
names: ``--set tau_e=6``, ``m = 3`` in a sweep's [config]). The motion primitives' floats are
the policies' shared ``pursuer.MotionParams`` (``ctx.motion``); the world's bounds
(R_min, v_p_max) ``ctx.hp``.

Tuning (``policy.theta``, optional; the trainer's flat vector): 6 log-multipliers on the
calibrated values of (tau_e, t_samp_max, delta_w, fly_margin, engage_margin, eps_fly):
value_i = base_i * exp(theta_i), base_i the run's value (the key table's, or ``--set``). Absent
(the default) the printed algorithm runs; theta = 0 runs it bit for bit (x * exp(0) = x). Traced:
an ES population vmaps over it (``jaxflock policy train`` with ``[policy] name =
"mwaypoint"``; ``learned.param_dim`` / ``init_theta``: zeros).

Samples: a (pool, 2|3) uniform table drawn at ``init`` from ``fold_in(key, 2**31 - 1)`` (and
``2**31 - 2`` for the pool's extra draws), rotated at block b by a shift drawn from the plan key
``fold_in(key, b)``. The numbers are those of the pre-interface rollout (bit-identical in
float64: tests/test_policies.py).

FLY between nodes has two readings (``MotionParams.fly_path``, docs/interpretations.md): ``inside``
slides round the flock at the node's clearance; ``outside`` keeps R_fear + fly_fear_margin from
every bird and enters the node from its gate as ENGAGE (``pursuer.outside_gate``; the flag
``MWState.clear`` allows one entry per pass outside).

k pursuers (the paper gives k = 1): one Alg. 2 call selects k*m waypoints (the same
rho and delta_w separation), node i of the sorted set belongs to pursuer i mod k, so every
pursuer gets m nodes interleaved in rho order; each pursuer runs its own Alg. 1 state machine on
its nodes (docs/model.md).
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import struct
from jaxflock.errors import ParameterError
from jaxflock.herding import pursuer
from jaxflock.herding.policies.base import Policy, PolicyInfo, parse_overrides, register
from jaxflock.herding.switches import (DEFAULT_SWITCHES, SWITCHES, calibrated_values,
                                       check_scalars, switch_code)
from jaxflock.herding.waypoints import select_waypoints

__all__ = ["MWAYPOINT", "MWState", "MWaypointParams", "MWaypointConfig", "FLY", "ENGAGE",
           "THETA_FIELDS", "THETA_DIM", "tuned"]

FLY, ENGAGE = 0, 1

#: ``policy.theta``: the values it scales (value = base * exp(theta_i)), in its order, and the
#: structure each lives in (``MWaypointParams`` or the shared ``pursuer.MotionParams``)
THETA_FIELDS = (("tau_e", "mwaypoint"), ("t_samp_max", "mwaypoint"), ("delta_w", "mwaypoint"),
                ("fly_margin", "motion"), ("engage_margin", "motion"), ("eps_fly", "mwaypoint"))
THETA_DIM = len(THETA_FIELDS)


@struct.dataclass
class MWaypointParams:
    """Floats of Algorithms 1-2 (s, m). All traced.

    Attributes:
      tau_e: engagement duration of ENGAGE, s.
      t_samp_max: waypoint-set age after which Alg. 1 refreshes it, s.
      delta_w: least separation of two waypoints (Definition 2), m.
      eps_fly: arrival tolerance of FLY (the epsilon of Alg. 1 line 9), m.
      abort_frac: ENGAGE aborts when two neighbouring birds of N_p are > abort_frac * R_com apart.
      z_half: vertical half-extent of Alg. 2's sampling box beyond the flock's altitudes, m
        (0: waypoints at the flock's mean altitude).
      selection: Alg. 2 lines 6-14: 0 ``greedy`` (best rho, drop all within delta_w, m times),
        1 ``paper`` (accept in sample order when rho > 0 and > delta_w from every accepted one,
        then sort by rho and keep m).
      sampling: MaxSampleNumber counts 0 ``box`` draws (``MWaypointConfig.n_samples``), 1
        ``paper`` samples that lie in X_p (``n_eval`` of them, from a pool of ``n_pool`` draws:
        the static-shape equivalent of "draw until").
      node_advance: Alg. 1 lines 9/17: 0 ``latched`` (FLY until within eps_fly, then ENGAGE
        for tau_e, then the next node; the set refreshes when a node ends), 1 ``paper`` (the
        distance is re-tested every control period, ENGAGE only while within eps_fly, the node
        ends tau_e after its first arrival, and line 14's refresh test runs every period).
      theta: None (the printed algorithm) or the (6,) log-multipliers of ``policy.theta`` (the
        module docstring; not a key of the table: the policy's own ``policy.theta``).
    """

    tau_e: Any
    t_samp_max: Any
    delta_w: Any
    eps_fly: Any
    abort_frac: Any
    z_half: Any
    selection: Any = DEFAULT_SWITCHES["selection"]
    sampling: Any = DEFAULT_SWITCHES["sampling"]
    node_advance: Any = DEFAULT_SWITCHES["node_advance"]
    theta: Any = None

    @classmethod
    def calibrated(cls, **overrides: float) -> "MWaypointParams":
        """The calibrated defaults of docs/parameters.md; keyword overrides win."""
        values = calibrated_values(
            dict(tau_e=4.0, t_samp_max=20.0, delta_w=4.0, eps_fly=0.5, abort_frac=0.9,
                 z_half=0.0, **{k: DEFAULT_SWITCHES[k]
                                for k in ("selection", "sampling", "node_advance")}),
            overrides, "MWaypointParams")
        return cls(**values).validate()

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        """The floats (the key table's traced ``mwaypoint`` keys; ``theta`` is not one)."""
        return tuple(f.name for f in dataclasses.fields(cls) if f.name != "theta")

    def validate(self) -> "MWaypointParams":
        """Check concrete values; raise ``ParameterError`` naming the first bad field."""
        vals = check_scalars(self, self.field_names())
        for name in ("tau_e", "t_samp_max", "eps_fly"):
            if vals[name] <= 0:
                raise ParameterError(f"{name} must be > 0, got {vals[name]}")
        for name in ("delta_w", "z_half"):
            if vals[name] < 0:
                raise ParameterError(f"{name} must be >= 0, got {vals[name]}")
        for name in SWITCHES:
            if name in vals:
                switch_code(name, vals[name])
        if not 0 < vals["abort_frac"] <= 1:
            raise ParameterError(f"abort_frac must be in (0, 1], got {vals['abort_frac']}")
        return self


@dataclasses.dataclass(frozen=True)
class MWaypointConfig:
    """m-waypoint's static configuration (hashable: ``HerdConfig.policy_config``).

    Attributes:
      m: number of waypoints (Alg. 2).
      n_samples: MaxSampleNumber of Alg. 2.
      n_eval: rho is evaluated at the first ``n_eval`` samples that fall in X_p (a uniform
        subset of them; None, 0 or >= n_samples: all). rho is Alg. 2's expensive part. With
        ``MWaypointParams.sampling = paper`` this is MaxSampleNumber counted in X_p.
      n_pool: box draws per Alg. 2 call (None or less than ``n_samples``: ``n_samples``).
        ``sampling = box`` uses the first ``n_samples`` of them; ``sampling = paper`` uses all,
        keeping the first ``n_eval`` (or ``n_samples``) that lie in X_p: "draw until
        MaxSampleNumber samples lie in X_p" with a static cap (the pool), so ``paper`` differs
        from ``box`` only when n_pool > n_samples.
      sample_3d: Alg. 2 samples in 3-D (box grown by MWaypointParams.z_half vertically); False
        samples at the flock's mean altitude.
      abort_every: evaluate ENGAGE's abort test every this many control periods (an (n, n) pass).
    """

    m: int = 5
    n_samples: int = 200
    n_eval: int | None = 64
    n_pool: int | None = 400
    sample_3d: bool = False
    abort_every: int = 2

    def __post_init__(self) -> None:
        from jaxflock.validate import check_cap, check_int

        for name in ("m", "n_samples", "abort_every") + (
                ("n_pool",) if self.n_pool is not None else ()):
            check_int(name, getattr(self, name))  # a count: "x", 1.5, true are one line
        for name in ("m", "n_samples", "abort_every"):
            if int(getattr(self, name)) < 1:
                raise ParameterError(f"{name} must be >= 1, got {getattr(self, name)}")
        if self.n_pool is not None and int(self.n_pool) < 1:
            raise ParameterError(f"n_pool must be >= 1, got {self.n_pool}")
        check_cap("n_samples", int(self.n_samples), "n_samples")
        if self.n_pool is not None:
            check_cap("n_pool", int(self.n_pool), "n_pool")
        if not isinstance(self.sample_3d, bool):
            raise ParameterError(f"sample_3d must be true or false, got {self.sample_3d!r}")
        if self.n_eval is not None:
            if isinstance(self.n_eval, bool) or int(self.n_eval) < 0:
                raise ParameterError(f"n_eval must be an integer >= 0 (0: all samples), got "
                                     f"{self.n_eval!r}")
            if int(self.n_eval) == 0:  # documented: 0 evaluates rho at every sample
                object.__setattr__(self, "n_eval", None)

    @property
    def pool(self) -> int:
        """Box draws per Alg. 2 call: n_pool, at least n_samples."""
        return max(int(self.n_samples), int(self.n_pool or 0))

    def replace(self, **changes: Any) -> "MWaypointConfig":
        return dataclasses.replace(self, **changes)


def _config(ctx) -> MWaypointConfig:
    pc = ctx.cfg.policy_config
    return MWaypointConfig() if pc is None else pc


def _cast(tree, dtype):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), tree)


def tuned(params: MWaypointParams, motion, dtype):
    """(MWaypointParams, MotionParams) in ``dtype`` with ``params.theta`` applied (value = base *
    exp(theta_i) for ``THETA_FIELDS``); as they are (cast) when theta is None."""
    if not isinstance(params, MWaypointParams):  # () / None: the calibrated defaults
        params = MWaypointParams.calibrated()
    wp, mp = _cast(params, dtype), _cast(motion, dtype)
    if wp.theta is None:
        return wp, mp
    th = wp.theta
    mult = {name: jnp.exp(th[i]) for i, (name, _) in enumerate(THETA_FIELDS)}
    wp = wp.replace(theta=None, **{n: getattr(wp, n) * mult[n] for n, where in THETA_FIELDS
                                   if where == "mwaypoint"})
    mp = mp.replace(**{n: getattr(mp, n) * mult[n] for n, where in THETA_FIELDS
                       if where == "motion"})
    return wp, mp


@struct.dataclass
class MWState:
    """Alg. 1's state per pursuer (leading axis k) and the block's fresh Alg. 2 set."""

    U0: Any  # (pool, dims) uniform table of Alg. 2's samples
    W_new: Any  # (k, m, 3) the set Alg. 2 delivered at this block's start
    Wv_new: Any  # (k, m) bool
    W: Any  # (k, m, 3) the set in use, relative to x_cg, m
    Wv: Any  # (k, m) bool
    node: Any  # (k,) int32 current node
    mode: Any  # (k,) int32 FLY / ENGAGE
    started: Any  # (k,) bool: the engagement of the current node has begun
    t_eng0: Any  # (k,) start of the current engagement, s
    t_last: Any  # (k,) time of the last refresh, s
    need_refresh: Any  # (k,) bool
    engaged: Any  # (k,) bool: ENGAGE this period (set by act)
    has: Any  # (k,) bool: a node was available this period (set by act)
    n_eng: Any  # (k,) int32
    n_ref: Any  # (k,) int32
    # fly_path = outside: the pursuer has been outside R_fear + fly_fear_margin of every bird
    # since its last node ended (only then may it enter the next node)
    clear: Any = None  # (k,) bool
    n_nodes: Any = None  # (k,) int32: waypoints handed out, summed over the refreshes taken
    n_with: Any = None  # (k,) int32: control periods in which the pursuer had a node
    n_act: Any = None  # (k,) int32: control periods run


def _theta(value):
    vals = list(value) if isinstance(value, (list, tuple, np.ndarray)) else [value]
    if len(vals) != THETA_DIM or not all(isinstance(v, (int, float, np.floating)) and
                                         not isinstance(v, bool) and np.isfinite(v)
                                         for v in vals):
        raise ParameterError(f"policy.theta of 'mwaypoint' must be a list of {THETA_DIM} finite "
                             f"numbers (log-multipliers of "
                             f"{', '.join(n for n, _ in THETA_FIELDS)}), got {len(vals)} value(s)")
    return jnp.asarray(np.asarray(vals, dtype=float))


def make_params(k, hp, overrides, values=None):
    """MWaypointParams from the key table's ``mwaypoint`` keys of ``values`` (their target
    ``MWaypointParams.FIELD``; absent: the calibrated default) and ``policy.theta``."""
    from jaxflock.settings import fields_of

    o = parse_overrides(MWAYPOINT, overrides)
    wp = MWaypointParams.calibrated(**fields_of(values or {}, "MWaypointParams"))
    return wp if "theta" not in o else wp.replace(theta=_theta(o["theta"]))


def make_config(values=None) -> MWaypointConfig:
    """MWaypointConfig from the key table's static ``mwaypoint`` keys of ``values`` (their
    target ``MWaypointConfig.FIELD``; absent: the default; n_eval / n_pool None or 0: unset)."""
    from jaxflock.settings import fields_of
    from jaxflock.validate import check_int

    values = values or {}
    kw = fields_of(values, "MWaypointConfig")
    for k in ("m", "n_samples"):
        if k in kw:
            kw[k] = check_int(k, kw[k])
    for k in ("n_eval", "n_pool"):
        if k in values:
            kw[k] = check_int(k, values[k]) if values[k] else None
    return MWaypointConfig(**kw)


def init(key, obs, params, ctx):
    cfg, dt_ = _config(ctx), ctx.dtype
    k, m = ctx.k, cfg.m
    dims = 3 if cfg.sample_3d else 2
    U0 = jax.random.uniform(jax.random.fold_in(key, 2**31 - 1), (cfg.n_samples, dims), dtype=dt_)
    if cfg.pool > cfg.n_samples:  # the extra draws of sampling = paper (box's stay as they are)
        U0 = jnp.concatenate([U0, jax.random.uniform(jax.random.fold_in(key, 2**31 - 2),
                                                     (cfg.pool - cfg.n_samples, dims), dtype=dt_)])
    zf = jnp.zeros((k,), dt_)
    zi = jnp.zeros((k,), jnp.int32)
    zb = jnp.zeros((k,), bool)
    W0 = jnp.zeros((k, m, 3), dt_)
    return MWState(U0=U0, W_new=W0, Wv_new=jnp.zeros((k, m), bool), W=W0,
                   Wv=jnp.zeros((k, m), bool), node=zi, mode=jnp.full((k,), FLY, jnp.int32),
                   started=zb, t_eng0=zf, t_last=zf, need_refresh=jnp.ones((k,), bool),
                   engaged=zb, has=zb, n_eng=zi, n_ref=zi, clear=jnp.ones((k,), bool),
                   n_nodes=zi, n_with=zi, n_act=zi)


def plan(key, s: MWState, obs, params, ctx):
    cfg, k = _config(ctx), ctx.k
    m = cfg.m
    wp, _ = tuned(params, ctx.motion, ctx.dtype)
    dims = s.U0.shape[1]
    # uniforms of this block: one table per run, Cranley-Patterson rotated by a per-block
    # random shift (each sample stays uniform in the box; 2-3 random numbers per block)
    shift = jax.random.uniform(key, (dims,), dtype=ctx.dtype)
    u = jnp.mod(s.U0 + shift[None, :], 1.0)
    W, Wv, _ = select_waypoints(None, obs.xT.T, obs.mask, obs.x_cg, obs.side, obs.sigma, ctx.p,
                                ctx.hp, wp, k * m, cfg.n_samples, cfg.sample_3d, u=u,
                                n_eval=cfg.n_eval, n_pool=cfg.pool, model=ctx.response,
                                rp=ctx.rp)
    # node i (in rho order) to pursuer i mod k; each pursuer's valid nodes stay first
    W = W.reshape(m, k, 3).transpose(1, 0, 2)
    Wv = Wv.reshape(m, k).T
    return s.replace(W_new=W, Wv_new=Wv)


def _act1(s, i, x_p, obs, ctx, wp, mp):
    """Alg. 1 up to the command for pursuer i (the rollout's step before its dynamics)."""
    hp, m = ctx.hp, _config(ctx).m
    x_cg, v_cg = obs.x_cg, obs.v_cg
    x = obs.xT.T
    i32 = jnp.int32
    r = s.need_refresh[i]
    W = jnp.where(r, s.W_new[i], s.W[i])
    Wv = jnp.where(r, s.Wv_new[i], s.Wv[i])
    node = jnp.where(r, 0, s.node[i])
    mode = jnp.where(r, FLY, s.mode[i])
    started = s.started[i] & ~r
    t_last = jnp.where(r, obs.t, s.t_last[i])
    cnt = jnp.sum(Wv.astype(i32))
    kk = jnp.minimum(node, m - 1)
    has = Wv[kk] & (node < cnt)
    target = x_cg + W[kk]
    e = x_p - target
    e2 = jnp.sum(e * e)
    near = has & (e2 < wp.eps_fly ** 2)
    # fly_path = outside: the entry from the node's gate is ENGAGE (the pursuer is within R_fear:
    # a stimulus), once the pursuer has been outside R_fear + margin since the last node ended;
    # the node's tau_e still runs from its arrival within eps_fly, as with inside
    d_p, gate = pursuer.outside_gate(x_p, target, x, obs.mask, ctx.p.R_fear, mp)
    clear = s.clear[i] | (d_p >= ctx.p.R_fear + mp.fly_fear_margin - pursuer.CLEAR_TOL)
    gate_in = (mp.fly_path > 0.5) & has & clear & (e2 < gate * gate)
    # Alg. 1 lines 9-13. latched: FLY until within eps_fly, then ENGAGE until the node ends.
    # paper: the distance is re-tested every period (ENGAGE only while within eps_fly); the
    # node's engagement time runs from its first arrival
    arrive = near & ~started
    paper_adv = wp.node_advance > 0.5
    mode = jnp.where(paper_adv, jnp.where(near | gate_in, ENGAGE, FLY),
                     jnp.where(arrive | gate_in, ENGAGE, mode))
    started = started | arrive
    t_eng0 = jnp.where(arrive, obs.t, s.t_eng0[i])
    n_eng = s.n_eng[i] + arrive.astype(i32)
    engaged = (mode == ENGAGE) & has
    u_cmd = pursuer.command(x_p, target, x, obs.mask, v_cg, hp, mp, engaged,
                            R_fear=ctx.p.R_fear)
    u_p = jnp.where(has, u_cmd, pursuer.clip_speed(v_cg, hp.v_p_max))
    n_ref = s.n_ref[i] + r.astype(i32)
    n_nodes = s.n_nodes[i] + jnp.where(r, cnt, 0).astype(i32)
    new = dict(W=W, Wv=Wv, node=node, mode=mode, started=started, t_eng0=t_eng0, t_last=t_last,
               engaged=engaged, has=has, n_eng=n_eng, n_ref=n_ref, clear=clear,
               n_nodes=n_nodes, n_with=s.n_with[i] + has.astype(i32), n_act=s.n_act[i] + 1)
    return u_p, new


def _stack(rows):
    return {key: jnp.stack([r[key] for r in rows]) for key in rows[0]}


def act(key, s: MWState, obs, params, ctx):
    wp, mp = tuned(params, ctx.motion, ctx.dtype)
    outs = [_act1(s, i, obs.x_p[i], obs, ctx, wp, mp) for i in range(ctx.k)]
    u = jnp.stack([o[0] for o in outs])
    return u, s.replace(**_stack([o[1] for o in outs]))


def after(key, s: MWState, obs, params, ctx):
    """End of the control period (obs: the flock after its dynamics, t at the period's end)."""
    cfg, p = _config(ctx), ctx.p
    wp, _ = tuned(params, ctx.motion, ctx.dtype)
    i32 = jnp.int32
    paper_adv = wp.node_advance > 0.5
    t = obs.t
    rows = []
    for i in range(ctx.k):
        x_p = obs.x_p[i]
        # ENGAGE ends after tau_e or on the abort condition (Section V-C); the (n, n) abort
        # test runs on a schedule (unbatched predicate: only one side runs, even under vmap)
        abort = jax.lax.cond(
            (obs.period % cfg.abort_every) == 0,
            lambda: pursuer.engage_abort(obs.xT.T, obs.mask, x_p, p.R_fear, p.R_com,
                                         wp.abort_frac),
            lambda: jnp.asarray(False))
        started, has, engaged = s.started[i], s.has[i], s.engaged[i]
        # (paper node advance: the node ends tau_e after its first arrival, in FLY or ENGAGE)
        # (latched: ENGAGE implies arrived, except on an outside entry before the arrival)
        live = jnp.where(paper_adv, started & has, engaged & started)
        eng_end = live & ((t - s.t_eng0[i] >= wp.tau_e - 0.5 * ctx.cfg.dt) | abort)
        node = s.node[i] + eng_end.astype(i32)
        mode = jnp.where(eng_end, FLY, s.mode[i])
        started = started & ~eng_end
        stale = t - s.t_last[i] > wp.t_samp_max
        cnt = jnp.sum(s.Wv[i].astype(i32))
        # line 14. latched: after a node ends when it was the last or the set is stale, and
        # during FLY when stale. paper: the test runs every period (stale refreshes at once)
        need = jnp.where(paper_adv, (eng_end & (node >= cnt)) | stale,
                         (eng_end & ((node >= cnt) | stale))
                         | (((mode == FLY) | ~started) & stale)) | ~has
        # (latched: an outside entry not yet arrived counts as flying for the stale refresh;
        # otherwise ENGAGE implies arrived and the test is the one above)
        rows.append(dict(node=node, mode=mode, started=started, need_refresh=need,
                         clear=s.clear[i] & ~eng_end))
    return s.replace(**_stack(rows))


def info(s: MWState) -> PolicyInfo:
    """Pursuer 0's mode for the record; engaged / flying of any pursuer; counters summed."""
    return PolicyInfo(mode=s.mode[0], engaged=jnp.any(s.engaged),
                      flying=jnp.any(s.has & ~s.engaged) & ~jnp.any(s.engaged),
                      n_engagements=jnp.sum(s.n_eng), n_refreshes=jnp.sum(s.n_ref),
                      n_nodes=jnp.sum(s.n_nodes), n_with_node=jnp.sum(s.n_with),
                      n_periods=jnp.sum(s.n_act))


MWAYPOINT = register(Policy(
    name="mwaypoint", init=init, act=act, make_params=make_params, plan=plan, after=after,
    info=info, keys=("theta",), group="mwaypoint", make_config=make_config,
    doc="Algorithms 1-2 (m waypoints, FLY/ENGAGE); k pursuers share one Alg. 2 set of k*m nodes"))
