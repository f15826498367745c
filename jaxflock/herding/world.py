"""The herding world: the flock of eqs. (4)-(5) and k pursuers under a pluggable policy.

One pure function of one scenario, ``herd(key, scenario, cfg)``; ``herd_batch`` vmaps it. The
world owns the flock dynamics, the pursuers' kinematics (the speed limit v_p_max, the
approach-bound safety filter of eq. 13 at every integration step, pursuer-pursuer separation),
the metrics, the termination and the summary. The policy (``cfg.policy``, registry of
``jaxflock.herding.policies``) owns the commanded velocities (policies/base.py has the
interface; POLICY-INTERFACE notes in docs/policies.md).

Loop structure (for speed): an outer loop over planning blocks of ``cfg.block``
steps (``policy.plan`` at the start of each block); inside a block a scan over control periods
of ``cfg.control_every`` steps (``policy.act`` once per period, its u held over the period: a
5 Hz guidance loop by default; ``policy.after`` on the flock at the period's end); inside a
period a scan of dynamics steps that also tracks the least PZ clearance and the least pursuer
distance at every step. That innermost scan is rolled (a loop, not unrolled): unrolled, XLA CPU
fused each step's new state into its consumers (the next step's dynamics and safety filter, the
freeze at the period's end) and so recomputed the step's dynamics in several kernels; rolled,
each step's state is computed once and read from the loop carry (herding / bare throughput about
0.37 -> 0.50 on 2 CPU cores, the benchmarks' RESULTS.md). The recomputed copies were at times
rounded differently from the stored state (fused multiply-adds), so rolling moved results in
their last bits (and the chaotic runs then apart). The clock advances once per period by
``t_period``, dt added ce times in the run's dtype: the constant XLA folded the unrolled loop's
per-step t + dt into, so t is the unrolled loop's bit for bit. The outer loop is a
``lax.while_loop`` that stops once every scenario is done (``cfg.early_exit``) or a fixed-length
``lax.scan``; a ``done`` flag freezes finished scenarios (the policy state too), so results do
not depend on the batch a scenario runs in.

Keys: ``policy.init`` gets the run key, ``policy.plan`` at block b ``fold_in(key, b)``,
``policy.act`` / ``policy.after`` at period j of block b ``fold_in(fold_in(key, b), 2 j + 1)``
/ ``2 j + 2``; keys a policy does not use cost nothing (dead code). ``fold_in(key, 2**31 - 3)``
is the tracker's (``jaxflock.herding.tracker``: measurement g draws from its fold_in with g);
2**31 - 4 and below are free.

Model mismatch: the policy plans with ``Scenario.belief`` (``ctx.p``; the flock flies
``Scenario.flock``) and, with ``Scenario.obs`` or ``cfg.obs_latency > 0``, sees the birds
through the tracker (noise, dropped birds, latency); the safety filter then acts on the
tracker's report, the metrics on the true state (``approach_break_steps``,
``approach_break_fraction``: steps whose true distance broke R_min - APPROACH_TOL).

The flock is advanced with ``jaxflock.integrate.step_T`` on the birds-last (3, n) layout; with
k > 1 pursuers eq. (5) is summed over them (``dynamics.evasion_T`` on (k, 3)).

Termination (Alg. 1 line 3): the CG is within eps_div of x_div or has crossed the line through
x_div parallel to v_d. A run also ends (unsuccessfully) when a bird enters the PZ or the CG has
flown past the PZ (along-track beyond R_PZ + R_div).
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import metrics, struct
from jaxflock import response as resp_mod
from jaxflock import wind as wind_mod
from jaxflock.herding import geometry, pursuer, safety, tracker
from jaxflock.herding.policies import base as pbase
from jaxflock.herding.policies.base import Context, Observation
from jaxflock.herding.scenario import HerdConfig, Scenario
from jaxflock.integrate import step_T

__all__ = ["herd", "herd_batch", "herd_jit", "HerdState", "SUMMARY_FIELDS",
           "TRACE_COUNT", "observe", "PURSUER_SEPARATION_M"]

TRACE_COUNT = {"herd": 0}

#: The summary keys of ``herd`` (the fields of ``jaxflock simulate``, then Theorem 2's inputs).
SUMMARY_FIELDS = (
    "success", "entered_pz", "fragmented", "start_distance_m", "herding_distance_m",
    "min_pz_clearance_m", "initial_radius_m", "max_radius_m", "final_radius_m",
    "min_pursuer_distance_m", "sim_time_s", "reached_line", "side", "theta_rad", "tau_e_s",
    "tau_f_s", "n_engagements", "n_refreshes", "final_lateral_m", "pursuer_entered_pz",
    "min_pursuer_pz_clearance_m", "approach_violation_m", "min_pursuer_separation_m",
    "approach_break_steps", "approach_break_fraction",
    "fly_push_fraction", "nodes_per_refresh_mean", "node_share", "min_bird_spacing_m",
    "max_link_m",
    "max_stress_s",
)

#: ``success`` needs the approach bound kept within this much (m): eq. (13) is a hard constraint
APPROACH_TOL = 0.01
#: least distance between two pursuers the world enforces (k > 1), m
PURSUER_SEPARATION_M = 2.0


@struct.dataclass
class HerdState:
    """What the world evolves (per scenario); the policy's state is carried beside it."""

    xT: Any  # (3, n) m
    vT: Any  # (3, n) m/s
    x_p: Any  # (k, 3) m
    v_p: Any  # (k, 3) m/s, the filtered velocity last applied
    t: Any  # s
    done: Any  # bool
    crossed: Any  # bool: Alg. 1 termination reached
    entered: Any  # bool: a bird was inside the PZ cylinder
    passed: Any  # bool: the CG flew past the PZ
    fragmented: Any  # bool
    min_clear: Any  # least (horizontal bird distance to PZ axis - R_PZ), m
    R_max: Any  # m
    min_pd: Any  # least pursuer-bird distance (over pursuers), m
    min_pclear: Any  # least (horizontal pursuer distance to PZ axis - R_PZ), m
    min_psep: Any  # least pursuer-pursuer distance, m (inf for k = 1)
    theta_sum: Any  # sum of v_cg heading (rad, towards the locus) over engaged periods' steps
    eng_steps: Any  # int32
    fly_steps: Any  # int32
    n_break: Any = 0  # int32: steps whose true least pursuer-bird distance broke R_min - tol
    push_fly: Any = 0  # int32: FLY steps (whole periods) ending with a bird under eq. (5)
    min_sp2: Any = None  # least squared inter-bird distance at the periods' ends, m^2
    max_link2: Any = None  # largest squared nearest-neighbour distance at the periods' ends, m^2
    pbuf: Any = None  # (L, 6) ring buffer of pursuer (x_p, v_p) (response "delayed", k = 1)
    pptr: Any = None  # int32, its write slot
    obuf: Any = None  # (lag + 1, 6, n) ring buffer of the true birds (the tracker's latency)
    optr: Any = None  # int32, its write (and delayed-read) slot
    stress: Any = None  # (n,) each bird's stress, s (response "stress")
    max_stress: Any = None  # the largest stress of any bird so far, s (response "stress")


#: host-side progress hook of ``cfg.progress`` (the CLI installs a tqdm bar here)
PROGRESS_HOOK = {"fn": None}


def _progress(t, done):
    fn = PROGRESS_HOOK["fn"]
    if fn is not None:
        fn(float(t), bool(done))


def _cg(xT, maskf, n):
    return jnp.sum(xT * maskf[None, :], axis=1) / n


def _bird_metrics(xT, maskf, mask, n, x_p, R_PZ):
    """(x_cg, v-free metrics): centroid, radius, PZ clearance, least pursuer distance."""
    x_cg = _cg(xT, maskf, n)
    d = xT - x_cg[:, None]
    R_F = jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum(d * d, axis=0), 0.0)))
    h2 = xT[0] * xT[0] + xT[1] * xT[1]
    clear = jnp.sqrt(jnp.min(jnp.where(mask, h2, jnp.inf))) - R_PZ
    pd = jnp.min(jnp.stack([_least_dist(xT, mask, x_p[i]) for i in range(x_p.shape[0])]))
    return x_cg, R_F, clear, pd


def _least_dist(xT, mask, x_p):
    dp = xT - x_p[:, None]
    return jnp.sqrt(jnp.min(jnp.where(mask, jnp.sum(dp * dp, 0), jnp.inf)))


def _least_sep(x_p):
    k = x_p.shape[0]
    if k < 2:
        return jnp.asarray(jnp.inf, x_p.dtype)
    d = [jnp.sqrt(jnp.sum((x_p[i] - x_p[j]) ** 2)) for i in range(k) for j in range(i + 1, k)]
    return jnp.min(jnp.stack(d))


def _pairs(xT, mask):
    """(least squared distance between two birds, largest squared nearest-neighbour distance)
    of one flock: each unordered pair once through the cyclic-shift table of
    ``pursuer.engage_abort`` ((n // 2, n) differences, no (n, n) matrix); a bird's nearest
    neighbour is the least over its pairs i - s (column i) and i + s (column i + s). A bird whose
    nearest neighbour is beyond R_com has lost every link (eq. 12's broken edge). (inf, 0) for
    n < 2."""
    n = xT.shape[-1]
    if n < 2:
        return jnp.asarray(jnp.inf, xT.dtype), jnp.zeros((), xT.dtype)
    s = np.arange(1, n // 2 + 1)[:, None]
    J = (np.arange(n)[None, :] - s) % n
    K = (np.arange(n)[None, :] + s) % n
    dd = xT[:, None, :] - xT[:, J]
    d2 = jnp.where(mask[None, :] & mask[J], jnp.sum(dd * dd, axis=0), jnp.inf)
    nn2 = jnp.minimum(jnp.min(d2, axis=0), jnp.min(jnp.take_along_axis(d2, K, axis=1), axis=0))
    return jnp.min(d2), jnp.max(jnp.where(mask & jnp.isfinite(nn2), nn2, 0.0))


def _pushing(xT, vT, x_p, v_p, mask, R_fear):
    """Some bird is under eq. (5) of some pursuer: within R_fear and closing on it."""
    out = jnp.asarray(False)
    for i in range(x_p.shape[0]):
        r = xT - x_p[i][:, None]
        rd = vT - v_p[i][:, None]
        on = (jnp.sum(r * r, axis=0) < R_fear * R_fear) & (jnp.sum(r * rd, axis=0) < 0) & mask
        out = out | jnp.any(on)
    return out


def _sqrt0(a):
    """sqrt with a finite gradient at 0 (double where); inf stays inf."""
    ok = a > 0
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, a, 1.0)), 0.0)


def _cast(tree, dtype):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), tree)


def observe(c: HerdState, x_cg, v_cg, side, sigma, ctx: Context, b, j, birds=None) -> Observation:
    """The policy's observation of the world state ``c``.

    ``birds``: None, the true birds (``c.xT``, ``c.vT``, the mask); else the tracker's report
    (xT, vT, seen) (``jaxflock.herding.tracker``: noise, dropped birds, latency), whose centroid
    the caller passes as x_cg, v_cg. The pursuer's own state is always the true one. The world's
    metrics never read the Observation.
    """
    xT, vT, seen = (c.xT, c.vT, ctx.maskf > 0) if birds is None else birds
    return Observation(
        xT=xT, vT=vT, mask=seen, x_cg=x_cg, v_cg=v_cg, x_p=c.x_p, v_p=c.v_p,
        x_div=geometry.x_div(side, ctx.R_div, ctx.v_d, x_cg[2]), side=side, sigma=sigma, t=c.t,
        block=b, period=j)


def _filter(x_p, u, xT, vT, mask, hp, dt):
    """Each pursuer's velocity through the safety filter: the speed limit, >= 2 m from the other
    pursuers (their proposed velocities predicted), then the approach bound (hard, last)."""
    k = x_p.shape[0]
    if k == 1:
        return safety.filter_velocity_T(x_p[0], u[0], xT, mask, hp.R_min, dt, vT=vT,
                                        v_max=hp.v_p_max)[None]
    out = []
    for i in range(k):
        others = [j for j in range(k) if j != i]
        xo = jnp.stack([x_p[j] for j in others], axis=1)  # (3, k - 1)
        uo = jnp.stack([u[j] for j in others], axis=1)
        ui = safety.filter_velocity_T(x_p[i], u[i], xo, jnp.ones(k - 1, bool),
                                      PURSUER_SEPARATION_M, dt, vT=uo, v_max=hp.v_p_max)
        out.append(safety.filter_velocity_T(x_p[i], ui, xT, mask, hp.R_min, dt, vT=vT,
                                            v_max=hp.v_p_max))
    return jnp.stack(out)


class _StepCarry(NamedTuple):
    """What one integration step of a control period carries: the birds, the pursuers, the
    per-step least distances and the ring buffers (``HerdState``'s fields of those names)."""

    xT: Any
    vT: Any
    x_p: Any
    v_p: Any
    min_clear: Any
    min_pd: Any
    min_pclear: Any
    min_psep: Any
    n_break: Any
    pbuf: Any
    pptr: Any
    obuf: Any
    optr: Any
    stress: Any


@dataclasses.dataclass(frozen=True)
class _Run:
    """The constants of one herding run (built once by ``_setup``, read by every step): the
    policy and its parameters, the flock's and the world's parameters in the run's dtype, the
    bird mask, the response model, the wind, the tracker, the loop's shape and the objective's
    side. Not a pytree: the steps close over it."""

    key: Any
    cfg: HerdConfig
    policy: Any
    params: Any
    ctx: Context
    k: int
    dt_: Any
    p: Any
    p_dyn: Any
    hp: Any  # the world's (scored) bounds
    hp_h: Any  # the herder's: R_min widened by margin_per_sigma * obs.sigma
    mask: Any
    maskf: Any
    n: Any
    on: Any
    mask_on: Any
    R_div: Any
    v_hat: Any
    v_perp: Any
    v_d: Any
    resp: Any
    rp: Any
    wind: Any
    delayed: bool
    n_buf: int
    d_buf: Any
    lag: int
    track: bool
    op: Any
    per_block: int
    ce: int
    t_period: Any
    side: Any = None
    sigma: Any = None


def _setup(key, scenario: Scenario, cfg: HerdConfig, params) -> _Run:
    """The run's constants (``_Run``) from the scenario and the static config."""
    policy = pbase.get(cfg.policy)
    k = int(cfg.n_pursuers)
    x0 = jnp.asarray(scenario.x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(jnp.result_type(float))
    dt_ = x0.dtype
    p = _cast(scenario.flock, dt_)
    hp = _cast(scenario.herd, dt_)
    op = _cast(tracker.ObsParams.defaults() if scenario.obs is None else scenario.obs, dt_)
    # the herder's bound (the safety filter's and the policy's): R_min widened by its margin
    # for the tracker's noise; the run is scored against R_min (hp)
    hp_h = hp.replace(R_min=hp.R_min + hp.margin_per_sigma * op.sigma)
    mask = jnp.asarray(scenario.mask, bool)
    maskf = mask.astype(dt_)
    n = jnp.maximum(jnp.sum(maskf), 1.0)
    on = jnp.asarray(scenario.pursuer_on, dt_)
    dt = cfg.dt
    R_div = hp.R_PZ + hp.s
    v_hat, v_perp = geometry.unit_axes(p.v_d)
    v_d = jnp.asarray(p.v_d, dt_)
    # the evasion-response model (None: eq. 5 exactly as before) and the wind (None: calm)
    rp = resp_mod.ResponseParams.defaults() if scenario.response is None else scenario.response
    rp = _cast(rp, dt_)
    # model mismatch: the policy plans with the belief (gains, radii, response model), the
    # flock flies the truth (p, cfg.response); no belief: the truth
    p_belief = p if scenario.belief is None else _cast(scenario.belief, dt_)
    motion = _cast(pursuer.MotionParams.calibrated() if scenario.motion is None
                   else scenario.motion, dt_)
    ctx = Context(cfg=cfg, k=k, dtype=dt_, p=p_belief, hp=hp_h, motion=motion, v_d=v_d,
                  v_hat=v_hat, v_perp=v_perp, R_div=R_div, n=n, maskf=maskf, pursuer_on=on,
                  response=cfg.planning_response, rp=rp)
    delayed = cfg.response == "delayed"
    n_buf = resp_mod.buffer_length(cfg.response_tau_max, dt) if delayed else 0
    lag = tracker.latency_steps(cfg.obs_latency, dt)
    ce = cfg.control_every
    # the clock advances once per period by dt + ... + dt (ce terms, summed in the run's dtype):
    # the constant XLA folded the unrolled loop's per-step t + dt into (the same t bit for bit)
    t_period = np.zeros((), np.dtype(dt_))
    for _ in range(ce):
        t_period = t_period + np.asarray(dt, np.dtype(dt_))
    return _Run(
        key=key, cfg=cfg, policy=policy, params=params, ctx=ctx, k=k, dt_=dt_, p=p,
        p_dyn=p.replace(k_p=p.k_p * on),  # --no-pursuer: eq. (5) switched off
        hp=hp, hp_h=hp_h, mask=mask, maskf=maskf, n=n, on=on, mask_on=mask & (on > 0),
        R_div=R_div,
        v_hat=v_hat, v_perp=v_perp, v_d=v_d,
        resp=None if cfg.response == "paper" else resp_mod.make(cfg.response, rp, key, mask),
        rp=rp,
        wind=None if scenario.wind is None else wind_mod.velocity(_cast(scenario.wind, dt_),
                                                                  dt_),
        delayed=delayed, n_buf=n_buf, d_buf=resp_mod.delay_steps(rp, dt, n_buf) if delayed
        else None,
        # the tracker (None: the policy and the safety filter see the true birds, as before)
        lag=lag, track=scenario.obs is not None or lag > 0,
        op=op, per_block=cfg.block // cfg.control_every, ce=ce, t_period=t_period)


def _delayed_birds(run: _Run, xT, vT, obuf, optr):
    """The true birds the tracker reports on: ``lag`` steps old (now when lag = 0)."""
    return tracker.buffer_read(obuf, optr) if run.lag else (xT, vT)


def _view(run: _Run, c: HerdState, g, b, j):
    """Observe: (the policy's Observation, the tracker's error of measurement g or None) of
    the state ``c``."""
    if not run.track:
        return observe(c, _cg(c.xT, run.maskf, run.n), _cg(c.vT, run.maskf, run.n), run.side,
                       run.sigma, run.ctx, b, j), None
    err = tracker.measurement_error(run.key, g, run.mask, run.op, run.dt_)
    xs, vs = _delayed_birds(run, c.xT, c.vT, c.obuf, c.optr)
    e, ev, seen = err
    xo, vo = xs + e, vs + ev
    sf = seen.astype(run.dt_)
    ns = jnp.maximum(jnp.sum(sf), 1.0)
    return observe(c, _cg(xo, sf, ns), _cg(vo, sf, ns), run.side, run.sigma, run.ctx, b, j,
                   birds=(xo, vo, seen)), err


def _integration_step(run: _Run, u, err, d: _StepCarry) -> _StepCarry:
    """Filter, integrate, measure: one integration step of a control period. The commanded
    velocity ``u`` (k, 3) through the safety filter (the approach bound of eq. 13, on the birds
    the tracker reports: the true ones without a tracker), the flock stepped by
    ``integrate.step_T`` (eqs. 4-5), the least distances updated on the true state."""
    hp, mask, k, dt, cfg = run.hp, run.mask, run.k, run.cfg.dt, run.cfg
    xT, vT, x_p, v_p, mc, mpd, mpc, msep, nbr, buf, ptr, obuf, optr, stress = d
    resp = run.resp if stress is None else run.resp.replace(stress=stress)
    if run.track:
        e, ev, seen = err
        xs, vs = _delayed_birds(run, xT, vT, obuf, optr)
        u_s = _filter(x_p, u, xs + e, vs + ev, seen & run.mask_on, run.hp_h, dt)
    else:
        u_s = _filter(x_p, u, xT, vT, run.mask_on, run.hp_h, dt)
    if k == 1:
        seen = None
        if run.delayed:  # the birds see the pursuer of d_buf steps ago (response "delayed")
            buf, ptr, xs, vs = resp_mod.buffer_push_read(buf, ptr, x_p[0], u_s[0], run.d_buf)
            seen = (xs, vs)
        xT, vT, xp = step_T(xT, vT, x_p[0], u_s[0], run.p_dyn, dt, mask, cfg.graph,
                            cfg.integrator, response=resp, wind=run.wind, seen=seen)
        x_p = xp[None]
        if stress is not None:  # response "stress": each bird's exposure integrated
            stress = jnp.where(run.on > 0, resp_mod.stress_step(stress, xT, x_p, run.p, run.rp,
                                                                dt, mask), stress)
    else:  # (HerdConfig refuses response models other than eq. 5 for k > 1)
        xT, vT, x_p = step_T(xT, vT, x_p, u_s, run.p_dyn, dt, mask, cfg.graph,
                             cfg.integrator, wind=run.wind)
    if run.lag:
        obuf, optr = tracker.buffer_push(obuf, optr, xT, vT)
    h2 = xT[0] * xT[0] + xT[1] * xT[1]
    mc = jnp.minimum(mc, jnp.sqrt(jnp.min(jnp.where(mask, h2, jnp.inf))) - hp.R_PZ)
    pdi = [_least_dist(xT, mask, x_p[i]) for i in range(k)]  # true distances
    for i in range(k):
        mpd = jnp.minimum(mpd, pdi[i])
        mpc = jnp.minimum(mpc, jnp.sqrt(x_p[i, 0] * x_p[i, 0] + x_p[i, 1] * x_p[i, 1])
                          - hp.R_PZ)
    if k > 1:
        msep = jnp.minimum(msep, _least_sep(x_p))
    broke = (functools.reduce(jnp.minimum, pdi) < hp.R_min - APPROACH_TOL) & (run.on > 0)
    nbr = nbr + broke.astype(jnp.int32)
    return _StepCarry(xT, vT, x_p, u_s, mc, mpd, mpc, msep, nbr, buf, ptr, obuf, optr, stress)


def _measure_and_terminate(run: _Run, c: HerdState, c1: HerdState, d: _StepCarry, inf):
    """Measure and terminate at a control period's end: the radius, Alg. 1's termination
    (line 3), the PZ and passing tests, Theorem 2's heading and premise, eqs. (11)-(12)'s
    spacing and links, accumulated into the new state."""
    hp, mask, ce, i32 = run.hp, run.mask, run.ce, jnp.int32
    xT, vT, x_p, v_p = d.xT, d.vT, d.x_p, d.v_p
    x_cg1 = _cg(xT, run.maskf, run.n)
    v_cg1 = _cg(vT, run.maskf, run.n)
    engaged = inf.engaged
    dr = xT - x_cg1[:, None]
    R_F = jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum(dr * dr, axis=0), 0.0)))
    lat = geometry.lateral_to_line(x_cg1, run.side, run.R_div, run.v_d)
    dv = x_cg1 - geometry.x_div(run.side, run.R_div, run.v_d, x_cg1[2])
    crossed = (lat <= 0.0) | (dv[0] * dv[0] + dv[1] * dv[1] <= hp.eps_div ** 2)
    entered = c.entered | (d.min_clear < 0.0)
    passed = jnp.dot(x_cg1, run.v_hat) > hp.R_PZ + run.R_div
    v_g = v_cg1 if run.wind is None else v_cg1 + run.wind  # theta of Theorem 2: ground track
    heading = jnp.arctan2(run.side * jnp.dot(v_g, run.v_perp), jnp.dot(v_g, run.v_hat))
    # Theorem 2's premise (no stimulus while flying) and eqs. (11)-(12)'s purpose (spacing,
    # links), sampled at the period's end: O(k n) and one (n // 2, n) pass per period
    push = _pushing(xT, vT, x_p, v_p, mask, run.p.R_fear) & (run.on > 0)
    sp2, ln2 = _pairs(xT, mask)
    return c1.replace(
        done=c.done | crossed | entered | passed,
        crossed=crossed, entered=entered, passed=passed,
        min_clear=d.min_clear, R_max=jnp.maximum(c.R_max, R_F), min_pd=d.min_pd,
        min_pclear=d.min_pclear, min_psep=d.min_psep,
        theta_sum=c.theta_sum + jnp.where(engaged, ce * heading, 0.0),
        eng_steps=c.eng_steps + ce * engaged.astype(i32),
        fly_steps=c.fly_steps + ce * inf.flying.astype(i32),
        push_fly=c.push_fly + ce * (inf.flying & push).astype(i32),
        min_sp2=jnp.minimum(c.min_sp2, sp2), max_link2=jnp.maximum(c.max_link2, ln2),
    )


def _control_period(run: _Run, carry, j, b, kb):
    """One control period: observe, act (the policy's command, held over the period),
    filter and integrate ``ce`` steps, the policy's ``after``, measure and terminate; a finished
    scenario is frozen (its policy state too)."""
    c, ps = carry
    policy, params, ctx = run.policy, run.params, run.ctx
    g = b * run.per_block + j  # the tracker's measurement index (global control period)
    obs, err = _view(run, c, g, b, j)
    u, ps1 = policy.act(jax.random.fold_in(kb, 2 * j + 1), ps, obs, params, ctx)
    u = jnp.asarray(u, run.dt_).reshape(run.k, 3)
    d, _ = jax.lax.scan(
        lambda dd, _: (_integration_step(run, u, err, dd), None),
        _StepCarry(c.xT, c.vT, c.x_p, c.v_p, c.min_clear, c.min_pd, c.min_pclear,
                   c.min_psep, c.n_break, c.pbuf, c.pptr, c.obuf, c.optr, c.stress),
        None, length=run.ce)  # rolled: see the module docstring
    c1 = c.replace(xT=d.xT, vT=d.vT, x_p=d.x_p, v_p=d.v_p, t=c.t + run.t_period,
                   n_break=d.n_break, pbuf=d.pbuf, pptr=d.pptr, obuf=d.obuf, optr=d.optr)
    if d.stress is not None:
        c1 = c1.replace(stress=d.stress, max_stress=jnp.maximum(
            c.max_stress, jnp.max(jnp.where(run.mask, d.stress, 0.0))))
    if policy.after is not None:  # (the tracker's next measurement, g + 1, at the period's end)
        ps1 = policy.after(jax.random.fold_in(kb, 2 * j + 2), ps1, _view(run, c1, g + 1, b, j)[0],
                           params, ctx)
    new = _measure_and_terminate(run, c, c1, d, policy.info(ps1))
    # freeze a finished scenario; leaves the period left untouched (the same tracer, e.g.
    # a policy's constant tables) are not copied through a select
    out = jax.tree_util.tree_map(lambda a, b_: a if a is b_ else jnp.where(c.done, a, b_),
                                 (c, ps), (new, ps1))
    return out, None


def _planning_block(run: _Run, carry, b):
    """Plan, then the block's control periods; the fragmentation check every
    ``cfg.frag_every`` blocks."""
    c, ps = carry
    cfg = run.cfg
    kb = jax.random.fold_in(run.key, b)
    if run.policy.plan is not None:
        zero_j = jnp.zeros((), jnp.int32)
        ps = run.policy.plan(kb, ps, _view(run, c, b * run.per_block, b, zero_j)[0], run.params,
                             run.ctx)
    (c, ps), _ = jax.lax.scan(lambda cc, j: _control_period(run, cc, j, b, kb), (c, ps),
                              jnp.arange(cfg.block // run.ce))
    frag = jax.lax.cond(
        (b % cfg.frag_every) == cfg.frag_every - 1,
        lambda: metrics.n_components(c.xT.T, run.p.R_com, run.mask) > 1,
        lambda: jnp.asarray(False))
    # (a finished scenario is frozen, so a check after its end sees its final flock)
    return (c.replace(fragmented=c.fragmented | frag), ps), None


def _initial_state(run: _Run, x0, vT0, x_p0, clear0, R0, pd0) -> HerdState:
    """The world at t = 0 (every accumulator at its neutral value)."""
    i32, mask, p, hp = jnp.int32, run.mask, run.p, run.hp
    xT0 = x0.T
    zero = jnp.zeros((), run.dt_)
    return HerdState(
        xT=xT0, vT=vT0, x_p=x_p0, v_p=jnp.zeros_like(x_p0), t=zero, done=jnp.asarray(False),
        crossed=jnp.asarray(False), entered=clear0 < 0.0, passed=jnp.asarray(False),
        fragmented=metrics.n_components(x0, p.R_com, mask) > 1, min_clear=clear0,
        R_max=R0, min_pd=pd0,
        min_pclear=jnp.min(jnp.sqrt(x_p0[:, 0] * x_p0[:, 0] + x_p0[:, 1] * x_p0[:, 1]) - hp.R_PZ),
        min_psep=_least_sep(x_p0), theta_sum=zero, eng_steps=jnp.zeros((), i32),
        fly_steps=jnp.zeros((), i32), n_break=jnp.zeros((), i32), push_fly=jnp.zeros((), i32),
        min_sp2=_pairs(xT0, mask)[0], max_link2=_pairs(xT0, mask)[1],
        **(dict(zip(("pbuf", "pptr"), resp_mod.buffer_init(x_p0[0], run.n_buf)))
           if run.delayed else {}),
        **(dict(zip(("obuf", "optr"), tracker.buffer_init(xT0, vT0, run.lag)))
           if run.lag else {}),
        **(dict(stress=jnp.zeros(mask.shape, run.dt_), max_stress=zero)
           if run.cfg.response in resp_mod.STRESS_KINDS else {}),
    )


def _run_loop(run: _Run, c0: HerdState, ps0):
    """The planning blocks in chunks of one record each: a while loop that stops once the
    scenario is done (``cfg.early_exit``) or a fixed-length scan. Returns ((c, ps), traj)."""
    cfg, i32 = run.cfg, jnp.int32
    n_blocks = cfg.n_blocks
    per_rec = (int(cfg.stride) // cfg.block) if cfg.record else 1
    n_chunks = -(-n_blocks // per_rec)

    def rec_of(c, ps, valid):
        return (c.t, c.xT.T, c.vT.T, c.x_p, run.policy.info(ps).mode, valid)

    def chunk(carry, j):
        carry, _ = jax.lax.scan(lambda cc, b: _planning_block(run, cc, b), carry,
                                j * per_rec + jnp.arange(per_rec))
        c, ps = carry
        if cfg.progress:
            jax.debug.callback(_progress, c.t, c.done)
        return carry, rec_of(c, ps, ~c.done)

    if cfg.early_exit:
        recs0 = None
        if cfg.record:
            recs0 = jax.tree_util.tree_map(
                lambda a: jnp.zeros((n_chunks,) + a.shape, a.dtype),
                rec_of(c0, ps0, jnp.asarray(True)))

        def cond(state):
            (c, _), j, _ = state
            return (j < n_chunks) & ~c.done

        def body(state):
            carry, j, recs = state
            carry, rec = chunk(carry, j)
            if recs is not None:
                recs = jax.tree_util.tree_map(lambda buf, r: buf.at[j].set(r), recs, rec)
            return carry, j + 1, recs

        (c, ps), _, recs = jax.lax.while_loop(cond, body, ((c0, ps0), jnp.zeros((), i32), recs0))
    else:
        (c, ps), recs = jax.lax.scan(chunk, (c0, ps0), jnp.arange(n_chunks))
    traj = None
    if cfg.record:
        fr = rec_of(c0, ps0, jnp.asarray(True))
        t, xs, vs, xps, modes, valid = [jnp.concatenate([a[None], b]) for a, b in zip(fr, recs)]
        # a record is valid if the run was still going at the end of the previous chunk
        valid = jnp.concatenate([jnp.ones(1, bool), valid[:-1]])
        traj = dict(t=t, x=xs, v=vs, x_p=xps[:, 0], x_ps=xps, mode=modes, valid=valid)
    return (c, ps), traj


def _summary(run: _Run, c: HerdState, ps, x_cg0, R0) -> dict:
    """The run's summary (``SUMMARY_FIELDS``) from the final state."""
    hp, mask, p, on, k, dt, dt_ = run.hp, run.mask, run.p, run.on, run.k, run.cfg.dt, run.dt_
    x_cg1, R_F, _, _ = _bird_metrics(c.xT, run.maskf, mask, run.n, c.x_p, hp.R_PZ)
    inf = run.policy.info(ps)
    # the end of the run is checked too: a flock that split in its last block is fragmented
    fragmented = c.fragmented | (metrics.n_components(c.xT.T, p.R_com, mask) > 1)
    violation = jnp.where(on > 0, jnp.maximum(hp.R_min - c.min_pd, 0.0), 0.0)
    success = c.crossed & ~c.entered & ~fragmented & (violation <= APPROACH_TOL)
    start = -jnp.dot(x_cg0, run.v_hat)
    herd_dist = jnp.dot(x_cg1 - x_cg0, run.v_hat)
    nan = jnp.asarray(jnp.nan, dt_)
    n_eng = inf.n_engagements
    n_e = jnp.maximum(n_eng, 1).astype(dt_)
    return dict(
        success=success,
        entered_pz=c.entered,
        fragmented=fragmented,
        start_distance_m=start,
        herding_distance_m=jnp.where(success, herd_dist, nan),
        min_pz_clearance_m=c.min_clear,
        initial_radius_m=R0,
        max_radius_m=c.R_max,
        final_radius_m=R_F,
        min_pursuer_distance_m=jnp.where(on > 0, c.min_pd, nan),
        sim_time_s=c.t,
        reached_line=c.crossed,
        side=run.side,
        theta_rad=jnp.where((c.eng_steps > 0) & (on > 0),
                            c.theta_sum / jnp.maximum(c.eng_steps, 1), nan),
        tau_e_s=jnp.where((n_eng > 0) & (on > 0), c.eng_steps * dt / n_e, nan),
        tau_f_s=jnp.where((n_eng > 0) & (on > 0), c.fly_steps * dt / n_e, nan),
        n_engagements=jnp.where(on > 0, n_eng, 0),
        n_refreshes=inf.n_refreshes,
        final_lateral_m=geometry.lateral_to_line(x_cg1, run.side, run.R_div, run.v_d),
        # Section VIII: "the pursuer itself may end up intruding into PZ" (Fig. 16)
        pursuer_entered_pz=(on > 0) & (c.min_pclear < 0.0),
        min_pursuer_pz_clearance_m=jnp.where(on > 0, c.min_pclear, nan),
        # eq. (13): the largest (R_min - least pursuer-bird distance) over the run, 0 if kept
        approach_violation_m=violation,
        # k > 1: the least distance between two pursuers (NaN for one pursuer)
        min_pursuer_separation_m=jnp.where(k > 1, c.min_psep, nan),
        # the steps (and their fraction of the run) whose *true* least pursuer-bird distance
        # was below R_min - APPROACH_TOL: with a tracker the filter acts on what it reports
        approach_break_steps=c.n_break,
        approach_break_fraction=c.n_break / jnp.maximum(jnp.round(c.t / dt), 1.0),
        # Theorem 2's premise: the share of FLY time (periods ending) with a bird under eq. (5)
        fly_push_fraction=jnp.where((c.fly_steps > 0) & (on > 0),
                                    c.push_fly / jnp.maximum(c.fly_steps, 1), nan),
        # Alg. 2: waypoints handed out per refresh taken (NaN: a policy without waypoint sets)
        nodes_per_refresh_mean=nan if inf.n_nodes is None else jnp.where(
            inf.n_refreshes > 0, inf.n_nodes / jnp.maximum(inf.n_refreshes, 1), nan),
        # the share of control periods in which a pursuer had a node (mean over pursuers)
        node_share=nan if inf.n_with_node is None else jnp.where(
            inf.n_periods > 0, inf.n_with_node / jnp.maximum(inf.n_periods, 1), nan),
        # eqs. (11)-(12): least inter-bird distance and longest nearest-neighbour link over the
        # run (sampled at every control period's end and at the start; NaN for one bird)
        min_bird_spacing_m=jnp.where(jnp.isfinite(c.min_sp2), _sqrt0(c.min_sp2), nan),
        max_link_m=jnp.where(jnp.isfinite(c.min_sp2), _sqrt0(c.max_link2), nan),
        # response "stress": the largest stress any bird reached (s; s_th is where it bolts)
        max_stress_s=nan if c.max_stress is None else c.max_stress,
    )


def herd(key, scenario: Scenario, cfg: HerdConfig, params=None):
    """Herd one flock with the policy ``cfg.policy`` and ``cfg.n_pursuers`` pursuers.

    The named steps: ``_setup`` (the run's constants), ``_initial_state``, then
    ``_run_loop`` over planning blocks (``_planning_block``: plan, then control periods,
    ``_control_period``: observe (``_view``), act, filter and integrate
    (``_integration_step``), measure and terminate (``_measure_and_terminate``)), and
    ``_summary``.

    Args:
      key: PRNG key (the policy's keys derive from it: module docstring).
      scenario: Scenario (initial flock, FlockParams, HerdParams, pursuer starts, pursuer_on,
        policy_params, motion).
      cfg: HerdConfig (static).
      params: the policy's parameters (a pytree); None: ``scenario.policy_params``.
    Returns:
      (summary, traj): ``summary`` a dict of scalar arrays (``SUMMARY_FIELDS``); ``traj`` None
      when ``cfg.stride`` is falsy, else a dict with ``t`` (R,), ``x``, ``v`` (R, n_max, 3),
      ``x_p`` (R, 3) (pursuer 0), ``x_ps`` (R, k, 3) (every pursuer), ``mode`` (R,),
      ``valid`` (R,) (False after the run ended), sampled every ``cfg.stride`` steps from t = 0.
    """
    TRACE_COUNT["herd"] += 1
    params = scenario.policy_params if params is None else params
    run = _setup(key, scenario, cfg, params)
    x0 = jnp.asarray(scenario.x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(jnp.result_type(float))
    vT0 = jnp.asarray(scenario.v0, run.dt_).T
    x_p0 = jnp.asarray(scenario.x_p0, run.dt_).reshape(-1, 3)
    if x_p0.shape[0] != run.k:
        raise ValueError(f"scenario has {x_p0.shape[0]} pursuer start(s), "
                         f"cfg.n_pursuers={run.k}")
    x_cg0, R0, clear0, pd0 = _bird_metrics(x0.T, run.maskf, run.mask, run.n, x_p0, run.hp.R_PZ)
    side = geometry.choose_side(x_cg0, run.v_d)
    run = dataclasses.replace(run, side=side,
                              sigma=geometry.sigma0(x_cg0, side, run.R_div, run.v_d))
    c0 = _initial_state(run, x0, vT0, x_p0, clear0, R0, pd0)
    z_i = jnp.zeros((), jnp.int32)
    ps0 = run.policy.init(key, _view(run, c0, z_i, z_i, z_i)[0], params, run.ctx)
    (c, ps), traj = _run_loop(run, c0, ps0)
    return _summary(run, c, ps, x_cg0, R0), traj


herd_jit = jax.jit(herd, static_argnames="cfg")
#: vmap over (key, scenario) with a shared static cfg: ``herd_batch(keys, scenarios, cfg)``.
herd_batch = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnames="cfg")
