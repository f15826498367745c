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

import functools
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np

from jaxflock import metrics, struct
from jaxflock import response as resp_mod
from jaxflock import wind as wind_mod
from jaxflock.herding import geometry, safety, tracker
from jaxflock.herding.policies import base as pbase
from jaxflock.herding.policies.base import Context, Observation
from jaxflock.herding.scenario import HerdConfig, Scenario
from jaxflock.integrate import step_T

__all__ = ["herd", "herd_batch", "herd_jit", "HerdState", "SUMMARY_FIELDS", "TRACE_COUNT",
           "observe", "PURSUER_SEPARATION_M"]

TRACE_COUNT = {"herd": 0}

#: The summary keys of ``herd`` (the fields of ``jaxflock simulate``, then Theorem 2's inputs).
SUMMARY_FIELDS = (
    "success", "entered_pz", "fragmented", "start_distance_m", "herding_distance_m",
    "min_pz_clearance_m", "initial_radius_m", "max_radius_m", "final_radius_m",
    "min_pursuer_distance_m", "sim_time_s", "reached_line", "side", "theta_rad", "tau_e_s",
    "tau_f_s", "n_engagements", "n_refreshes", "final_lateral_m", "pursuer_entered_pz",
    "min_pursuer_pz_clearance_m", "approach_violation_m", "min_pursuer_separation_m",
    "approach_break_steps", "approach_break_fraction",
    "fly_push_fraction", "nodes_per_refresh_mean", "min_bird_spacing_m", "max_link_m",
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


def herd(key, scenario: Scenario, cfg: HerdConfig, params=None):
    """Herd one flock with the policy ``cfg.policy`` and ``cfg.n_pursuers`` pursuers.

    Args:
      key: PRNG key (the policy's keys derive from it: module docstring).
      scenario: Scenario (initial flock, FlockParams, HerdParams, pursuer starts, pursuer_on,
        policy_params).
      cfg: HerdConfig (static).
      params: the policy's parameters (a pytree); None: ``scenario.policy_params``.
    Returns:
      (summary, traj): ``summary`` a dict of scalar arrays (``SUMMARY_FIELDS``); ``traj`` None
      when ``cfg.stride`` is falsy, else a dict with ``t`` (R,), ``x``, ``v`` (R, n_max, 3),
      ``x_p`` (R, 3) (pursuer 0), ``x_ps`` (R, k, 3) (every pursuer), ``mode`` (R,),
      ``valid`` (R,) (False after the run ended), sampled every ``cfg.stride`` steps from t = 0.
    """
    TRACE_COUNT["herd"] += 1
    policy = pbase.get(cfg.policy)
    k = int(cfg.n_pursuers)
    params = scenario.policy_params if params is None else params
    x0 = jnp.asarray(scenario.x0)
    if not jnp.issubdtype(x0.dtype, jnp.floating):
        x0 = x0.astype(jnp.result_type(float))
    dt_ = x0.dtype
    p = _cast(scenario.flock, dt_)
    hp = _cast(scenario.herd, dt_)
    mask = jnp.asarray(scenario.mask, bool)
    maskf = mask.astype(dt_)
    n = jnp.maximum(jnp.sum(maskf), 1.0)
    on = jnp.asarray(scenario.pursuer_on, dt_)
    p_dyn = p.replace(k_p=p.k_p * on)  # --no-pursuer: eq. (5) switched off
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
    ctx = Context(cfg=cfg, k=k, dtype=dt_, p=p_belief, hp=hp, v_d=v_d, v_hat=v_hat,
                  v_perp=v_perp, R_div=R_div, n=n, maskf=maskf, pursuer_on=on,
                  response=cfg.planning_response, rp=rp)
    resp = None if cfg.response == "paper" else resp_mod.make(cfg.response, rp, key, mask)
    wind = None if scenario.wind is None else wind_mod.velocity(_cast(scenario.wind, dt_), dt_)
    delayed = cfg.response == "delayed"
    n_buf = resp_mod.buffer_length(cfg.response_tau_max, dt) if delayed else 0
    d_buf = resp_mod.delay_steps(rp, dt, n_buf) if delayed else None
    # the tracker (None: the policy and the safety filter see the true birds, as before)
    lag = tracker.latency_steps(cfg.obs_latency, dt)
    track = scenario.obs is not None or lag > 0
    op = _cast(tracker.ObsParams.defaults() if scenario.obs is None else scenario.obs, dt_)
    per_block = cfg.block // cfg.control_every

    xT0 = x0.T
    vT0 = jnp.asarray(scenario.v0, dt_).T
    x_p0 = jnp.asarray(scenario.x_p0, dt_).reshape(-1, 3)
    if x_p0.shape[0] != k:
        raise ValueError(f"scenario has {x_p0.shape[0]} pursuer start(s), cfg.n_pursuers={k}")
    x_cg0, R0, clear0, pd0 = _bird_metrics(xT0, maskf, mask, n, x_p0, hp.R_PZ)
    side = geometry.choose_side(x_cg0, v_d)
    sigma = geometry.sigma0(x_cg0, side, R_div, v_d)
    ce = cfg.control_every
    # the clock advances once per period by dt + ... + dt (ce terms, summed in the run's dtype):
    # the constant XLA folded the unrolled loop's per-step t + dt into (the same t bit for bit)
    t_period = np.zeros((), np.dtype(dt_))
    for _ in range(ce):
        t_period = t_period + np.asarray(dt, np.dtype(dt_))
    i32 = jnp.int32
    plan = policy.plan
    after = policy.after
    mask_on = mask & (on > 0)

    def delayed_birds(xT, vT, obuf, optr):
        """The true birds the tracker reports on: ``lag`` steps old (now when lag = 0)."""
        return tracker.buffer_read(obuf, optr) if lag else (xT, vT)

    def view(c, g, b, j):
        """(Observation, tracker error of measurement g or None) of the state ``c``."""
        if not track:
            return observe(c, _cg(c.xT, maskf, n), _cg(c.vT, maskf, n), side, sigma, ctx, b,
                           j), None
        err = tracker.measurement_error(key, g, mask, op, dt_)
        xs, vs = delayed_birds(c.xT, c.vT, c.obuf, c.optr)
        e, ev, seen = err
        xo, vo = xs + e, vs + ev
        sf = seen.astype(dt_)
        ns = jnp.maximum(jnp.sum(sf), 1.0)
        return observe(c, _cg(xo, sf, ns), _cg(vo, sf, ns), side, sigma, ctx, b, j,
                       birds=(xo, vo, seen)), err

    def step(carry, j, b, kb):
        c, ps = carry
        g = b * per_block + j  # the tracker's measurement index (global control period)
        obs, err = view(c, g, b, j)
        u, ps1 = policy.act(jax.random.fold_in(kb, 2 * j + 1), ps, obs, params, ctx)
        u = jnp.asarray(u, dt_).reshape(k, 3)

        # the control period: u held (zero-order hold), eq. (4)-(5) stepped by integrate.step_T
        def dyn(d, _):
            xT, vT, x_p, v_p, mc, mpd, mpc, msep, nbr, buf, ptr, obuf, optr = d
            # the approach bound (eq. 13) at every integration step (safety.filter_velocity),
            # on the birds the tracker reports (the true ones without a tracker)
            if track:
                e, ev, seen = err
                xs, vs = delayed_birds(xT, vT, obuf, optr)
                u_s = _filter(x_p, u, xs + e, vs + ev, seen & mask_on, hp, dt)
            else:
                u_s = _filter(x_p, u, xT, vT, mask_on, hp, dt)
            if k == 1:
                seen = None
                if delayed:  # the birds see the pursuer of d_buf steps ago (response "delayed")
                    buf, ptr, xs, vs = resp_mod.buffer_push_read(buf, ptr, x_p[0], u_s[0], d_buf)
                    seen = (xs, vs)
                xT, vT, xp = step_T(xT, vT, x_p[0], u_s[0], p_dyn, dt, mask, cfg.graph,
                                    cfg.integrator, response=resp, wind=wind, seen=seen)
                x_p = xp[None]
            else:  # (HerdConfig refuses response models other than eq. 5 for k > 1)
                xT, vT, x_p = step_T(xT, vT, x_p, u_s, p_dyn, dt, mask, cfg.graph,
                                     cfg.integrator, wind=wind)
            if lag:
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
            broke = (functools.reduce(jnp.minimum, pdi) < hp.R_min - APPROACH_TOL) & (on > 0)
            nbr = nbr + broke.astype(i32)
            return (xT, vT, x_p, u_s, mc, mpd, mpc, msep, nbr, buf, ptr, obuf, optr), None

        (xT, vT, x_p, v_p, min_clear, min_pd, min_pclear, min_psep, n_break, pbuf, pptr,
         obuf, optr), _ = jax.lax.scan(
            dyn, (c.xT, c.vT, c.x_p, c.v_p, c.min_clear, c.min_pd, c.min_pclear,
                  c.min_psep, c.n_break, c.pbuf, c.pptr, c.obuf, c.optr),
            None, length=ce)  # rolled: see the module docstring
        t = c.t + t_period
        c1 = c.replace(xT=xT, vT=vT, x_p=x_p, v_p=v_p, t=t, n_break=n_break, pbuf=pbuf,
                       pptr=pptr, obuf=obuf, optr=optr)
        x_cg1 = _cg(xT, maskf, n)
        v_cg1 = _cg(vT, maskf, n)
        if after is not None:  # (the tracker's next measurement, g + 1, at the period's end)
            ps1 = after(jax.random.fold_in(kb, 2 * j + 2), ps1, view(c1, g + 1, b, j)[0],
                        params, ctx)
        inf = policy.info(ps1)
        engaged = inf.engaged
        # metrics and termination on the new state
        dr = xT - x_cg1[:, None]
        R_F = jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum(dr * dr, axis=0), 0.0)))
        lat = geometry.lateral_to_line(x_cg1, side, R_div, v_d)
        dv = x_cg1 - geometry.x_div(side, R_div, v_d, x_cg1[2])
        crossed = (lat <= 0.0) | (dv[0] * dv[0] + dv[1] * dv[1] <= hp.eps_div ** 2)
        entered = c.entered | (min_clear < 0.0)
        passed = jnp.dot(x_cg1, v_hat) > hp.R_PZ + R_div
        v_g = v_cg1 if wind is None else v_cg1 + wind  # theta of Theorem 2: the ground track
        heading = jnp.arctan2(side * jnp.dot(v_g, v_perp), jnp.dot(v_g, v_hat))
        # Theorem 2's premise (no stimulus while flying) and eqs. (11)-(12)'s purpose (spacing,
        # links), sampled at the period's end: O(k n) and one (n // 2, n) pass per period
        push = _pushing(xT, vT, x_p, v_p, mask, p.R_fear) & (on > 0)
        sp2, ln2 = _pairs(xT, mask)
        new = c1.replace(
            done=c.done | crossed | entered | passed,
            crossed=crossed, entered=entered, passed=passed,
            min_clear=min_clear, R_max=jnp.maximum(c.R_max, R_F), min_pd=min_pd,
            min_pclear=min_pclear, min_psep=min_psep,
            theta_sum=c.theta_sum + jnp.where(engaged, ce * heading, 0.0),
            eng_steps=c.eng_steps + ce * engaged.astype(i32),
            fly_steps=c.fly_steps + ce * inf.flying.astype(i32),
            push_fly=c.push_fly + ce * (inf.flying & push).astype(i32),
            min_sp2=jnp.minimum(c.min_sp2, sp2), max_link2=jnp.maximum(c.max_link2, ln2),
        )
        # freeze a finished scenario; leaves the period left untouched (the same tracer, e.g.
        # a policy's constant tables) are not copied through a select
        out = jax.tree_util.tree_map(lambda a, b_: a if a is b_ else jnp.where(c.done, a, b_),
                                     (c, ps), (new, ps1))
        return out, None

    def block(carry, b):
        c, ps = carry
        kb = jax.random.fold_in(key, b)
        if plan is not None:
            zero_j = jnp.zeros((), i32)
            ps = plan(kb, ps, view(c, b * per_block, b, zero_j)[0], params, ctx)
        (c, ps), _ = jax.lax.scan(lambda cc, j: step(cc, j, b, kb), (c, ps),
                                  jnp.arange(cfg.block // ce))
        frag = jax.lax.cond(
            (b % cfg.frag_every) == cfg.frag_every - 1,
            lambda: metrics.n_components(c.xT.T, p.R_com, mask) > 1,
            lambda: jnp.asarray(False))
        # (a finished scenario is frozen, so a check after its end sees its final flock)
        return (c.replace(fragmented=c.fragmented | frag), ps), None

    zero = jnp.zeros((), dt_)
    c0 = HerdState(
        xT=xT0, vT=vT0, x_p=x_p0, v_p=jnp.zeros_like(x_p0), t=zero, done=jnp.asarray(False),
        crossed=jnp.asarray(False), entered=clear0 < 0.0, passed=jnp.asarray(False),
        fragmented=metrics.n_components(x0, p.R_com, mask) > 1, min_clear=clear0,
        R_max=R0, min_pd=pd0,
        min_pclear=jnp.min(jnp.sqrt(x_p0[:, 0] * x_p0[:, 0] + x_p0[:, 1] * x_p0[:, 1]) - hp.R_PZ),
        min_psep=_least_sep(x_p0), theta_sum=zero, eng_steps=jnp.zeros((), i32),
        fly_steps=jnp.zeros((), i32), n_break=jnp.zeros((), i32), push_fly=jnp.zeros((), i32),
        min_sp2=_pairs(xT0, mask)[0], max_link2=_pairs(xT0, mask)[1],
        **(dict(zip(("pbuf", "pptr"), resp_mod.buffer_init(x_p0[0], n_buf))) if delayed else {}),
        **(dict(zip(("obuf", "optr"), tracker.buffer_init(xT0, vT0, lag))) if lag else {}),
    )
    z_i = jnp.zeros((), i32)
    ps0 = policy.init(key, view(c0, z_i, z_i, z_i)[0], params, ctx)

    n_blocks = cfg.n_blocks
    per_rec = (int(cfg.stride) // cfg.block) if cfg.record else 1
    n_chunks = -(-n_blocks // per_rec)

    def rec_of(c, ps, valid):
        return (c.t, c.xT.T, c.vT.T, c.x_p, policy.info(ps).mode, valid)

    def chunk(carry, j):
        carry, _ = jax.lax.scan(block, carry, j * per_rec + jnp.arange(per_rec))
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

    x_cg1, R_F, _, _ = _bird_metrics(c.xT, maskf, mask, n, c.x_p, hp.R_PZ)
    inf = policy.info(ps)
    # the end of the run is checked too: a flock that split in its last block is fragmented
    fragmented = c.fragmented | (metrics.n_components(c.xT.T, p.R_com, mask) > 1)
    violation = jnp.where(on > 0, jnp.maximum(hp.R_min - c.min_pd, 0.0), 0.0)
    success = c.crossed & ~c.entered & ~fragmented & (violation <= APPROACH_TOL)
    start = -jnp.dot(x_cg0, v_hat)
    herd_dist = jnp.dot(x_cg1 - x_cg0, v_hat)
    nan = jnp.asarray(jnp.nan, dt_)
    n_eng = inf.n_engagements
    n_e = jnp.maximum(n_eng, 1).astype(dt_)
    summary = dict(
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
        side=side,
        theta_rad=jnp.where((c.eng_steps > 0) & (on > 0),
                            c.theta_sum / jnp.maximum(c.eng_steps, 1), nan),
        tau_e_s=jnp.where((n_eng > 0) & (on > 0), c.eng_steps * dt / n_e, nan),
        tau_f_s=jnp.where((n_eng > 0) & (on > 0), c.fly_steps * dt / n_e, nan),
        n_engagements=jnp.where(on > 0, n_eng, 0),
        n_refreshes=inf.n_refreshes,
        final_lateral_m=geometry.lateral_to_line(x_cg1, side, R_div, v_d),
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
        # eqs. (11)-(12): least inter-bird distance and longest nearest-neighbour link over the
        # run (sampled at every control period's end and at the start; NaN for one bird)
        min_bird_spacing_m=jnp.where(jnp.isfinite(c.min_sp2), _sqrt0(c.min_sp2), nan),
        max_link_m=jnp.where(jnp.isfinite(c.min_sp2), _sqrt0(c.max_link2), nan),
    )
    return summary, traj


herd_jit = jax.jit(herd, static_argnames="cfg")
#: vmap over (key, scenario) with a shared static cfg: ``herd_batch(keys, scenarios, cfg)``.
herd_batch = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnames="cfg")
