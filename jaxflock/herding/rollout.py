"""The herding rollout: the flock of eq. (4)-(5) under the m-waypoint algorithm (Algs. 1-2).

One pure function of one scenario, ``herd(key, scenario, cfg)``; ``herd_batch`` vmaps it.

Loop structure (performance; STYLE.md 5): an outer loop over planning blocks of ``cfg.block``
steps; inside a block a scan over control periods of ``cfg.control_every`` steps (Alg. 1's state
machine and the FLY/ENGAGE command run once per period, u_p is held over it: a 5 Hz guidance loop
by default), and inside a period a scan of dynamics steps that also tracks the least PZ
clearance and the least pursuer distance at every step. Alg. 2 runs once per block, at its start,
on the block's initial flock (waypoints stored relative to x_cg); the state machine of Alg. 1
takes that fresh set only at the steps where it requests a refresh (after the last node, after
t_samp_max, or when the current set is empty). So under vmap, where both branches of a cond run,
resampling costs one Alg. 2 per block instead of one per step; the set it delivers is at most
one block old. The outer loop is a ``lax.while_loop`` that stops once every scenario is done
(``cfg.early_exit``) or a fixed-length ``lax.scan``; a ``done`` flag freezes finished scenarios
either way, so results do not depend on the batch a scenario runs in.

The flock is advanced with ``jaxflock.integrate.step_T`` on the birds-last (3, n) layout (eq. 4 is
not re-implemented here); the pursuer moves at the commanded u_p during each step.

Termination (Alg. 1 line 3): the CG is within eps_div of x_div or has crossed the line through
x_div parallel to v_d. A run also ends (unsuccessfully) when a bird enters the PZ or the CG has
flown past the PZ (along-track beyond R_PZ + R_div).
"""
from __future__ import annotations

import functools
from typing import Any

import jax
import jax.numpy as jnp

from jaxflock import metrics, struct
from jaxflock.herding import geometry, pursuer
from jaxflock.herding.scenario import HerdConfig, Scenario
from jaxflock.herding.waypoints import select_waypoints
from jaxflock.integrate import step_T

__all__ = ["herd", "herd_batch", "HerdState", "SUMMARY_FIELDS", "TRACE_COUNT", "FLY", "ENGAGE"]

FLY, ENGAGE = 0, 1
TRACE_COUNT = {"herd": 0}

#: The summary keys of ``herd`` (CONTRACT.md's simulate fields, then Theorem 2's inputs).
SUMMARY_FIELDS = (
    "success", "entered_pz", "fragmented", "start_distance_m", "herding_distance_m",
    "min_pz_clearance_m", "initial_radius_m", "max_radius_m", "final_radius_m",
    "min_pursuer_distance_m", "sim_time_s", "reached_line", "side", "theta_rad", "tau_e_s",
    "tau_f_s", "n_engagements", "n_refreshes", "final_lateral_m", "pursuer_entered_pz",
    "min_pursuer_pz_clearance_m",
)


@struct.dataclass
class HerdState:
    """What evolves in the herding scan (all per scenario)."""

    xT: Any  # (3, n) m
    vT: Any  # (3, n) m/s
    x_p: Any  # (3,) m
    t: Any  # s
    W: Any  # (m, 3) waypoints relative to x_cg, m
    Wv: Any  # (m,) bool
    node: Any  # int32, current node of W
    mode: Any  # int32, FLY or ENGAGE
    t_eng0: Any  # start of the current engagement, s
    t_last: Any  # time of the last waypoint refresh, s
    need_refresh: Any  # bool
    done: Any  # bool
    crossed: Any  # bool: Alg. 1 termination reached
    entered: Any  # bool: a bird was inside the PZ cylinder
    passed: Any  # bool: the CG flew past the PZ
    fragmented: Any  # bool
    min_clear: Any  # least (horizontal bird distance to PZ axis - R_PZ), m
    R_max: Any  # m
    min_pd: Any  # least pursuer-bird distance, m
    min_pclear: Any  # least (horizontal pursuer distance to PZ axis - R_PZ), m
    theta_sum: Any  # sum of v_cg heading (rad, towards the locus) over ENGAGE steps
    eng_steps: Any  # int32
    fly_steps: Any  # int32
    n_eng: Any  # int32
    n_ref: Any  # int32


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
    dp = xT - x_p[:, None]
    pd = jnp.sqrt(jnp.min(jnp.where(mask, jnp.sum(dp * dp, axis=0), jnp.inf)))
    return x_cg, R_F, clear, pd


def _cast(tree, dtype):
    return jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype=dtype), tree)


def herd(key, scenario: Scenario, cfg: HerdConfig):
    """Herd one flock with the m-waypoint algorithm.

    Args:
      key: PRNG key of Alg. 2's samples: a (n_samples, 2|3) uniform table from
        ``fold_in(key, 2**31 - 1)``, rotated at block b by a shift drawn from ``fold_in(key, b)``.
      scenario: Scenario (initial flock, FlockParams, HerdParams, pursuer start, pursuer_on).
      cfg: HerdConfig (static).
    Returns:
      (summary, traj): ``summary`` a dict of scalar arrays (``SUMMARY_FIELDS``); ``traj`` None
      when ``cfg.stride`` is falsy, else a dict with ``t`` (R,), ``x``, ``v`` (R, n_max, 3),
      ``x_p`` (R, 3), ``mode`` (R,), ``valid`` (R,) (False after the run ended), sampled every
      ``cfg.stride`` steps from t = 0.
    """
    TRACE_COUNT["herd"] += 1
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

    xT0 = x0.T
    vT0 = jnp.asarray(scenario.v0, dt_).T
    x_p0 = jnp.asarray(scenario.x_p0, dt_)
    x_cg0, R0, clear0, pd0 = _bird_metrics(xT0, maskf, mask, n, x_p0, hp.R_PZ)
    side = geometry.choose_side(x_cg0, v_d)
    sigma = geometry.sigma0(x_cg0, side, R_div, v_d)
    m = cfg.m
    ce = cfg.control_every
    dims = 3 if cfg.sample_3d else 2
    U0 = jax.random.uniform(jax.random.fold_in(key, 2**31 - 1), (cfg.n_samples, dims), dtype=dt_)
    i32 = jnp.int32

    def step(c: HerdState, W_new, Wv_new, j):
        x_cg = _cg(c.xT, maskf, n)
        v_cg = _cg(c.vT, maskf, n)
        x = c.xT.T
        r = c.need_refresh
        W = jnp.where(r, W_new, c.W)
        Wv = jnp.where(r, Wv_new, c.Wv)
        node = jnp.where(r, 0, c.node)
        mode = jnp.where(r, FLY, c.mode)
        t_last = jnp.where(r, c.t, c.t_last)
        cnt = jnp.sum(Wv.astype(i32))
        k = jnp.minimum(node, m - 1)
        has = Wv[k] & (node < cnt)
        target = x_cg + W[k]
        e = c.x_p - target
        arrive = (mode == FLY) & has & (jnp.sum(e * e) < hp.eps_fly ** 2)
        mode = jnp.where(arrive, ENGAGE, mode)
        t_eng0 = jnp.where(arrive, c.t, c.t_eng0)
        n_eng = c.n_eng + arrive.astype(i32)
        engaged = (mode == ENGAGE) & has
        u_cmd = pursuer.command(c.x_p, target, x, mask, v_cg, hp, engaged)
        u_p = jnp.where(has, u_cmd, pursuer.clip_speed(v_cg, hp.v_p_max))

        # the control period: u_p held (zero-order hold), eq. (4)-(5) stepped by integrate.step_T
        def dyn(d, _):
            xT, vT, x_p, t, mc, mpd, mpc = d
            xT, vT, x_p = step_T(xT, vT, x_p, u_p, p_dyn, dt, mask, cfg.graph, cfg.integrator)
            h2 = xT[0] * xT[0] + xT[1] * xT[1]
            mc = jnp.minimum(mc, jnp.sqrt(jnp.min(jnp.where(mask, h2, jnp.inf))) - hp.R_PZ)
            dp = xT - x_p[:, None]
            mpd = jnp.minimum(mpd, jnp.sqrt(jnp.min(jnp.where(mask, jnp.sum(dp * dp, 0), jnp.inf))))
            mpc = jnp.minimum(mpc, jnp.sqrt(x_p[0] * x_p[0] + x_p[1] * x_p[1]) - hp.R_PZ)
            return (xT, vT, x_p, t + dt, mc, mpd, mpc), None

        (xT, vT, x_p, t, min_clear, min_pd, min_pclear), _ = jax.lax.scan(
            dyn, (c.xT, c.vT, c.x_p, c.t, c.min_clear, c.min_pd, c.min_pclear), None, length=ce,
            unroll=True)
        # ENGAGE ends after tau_e or on the abort condition (Section V-C); the (n, n) abort test
        # runs on a schedule (unbatched predicate: a real branch even under vmap)
        abort = jax.lax.cond(
            (j % cfg.abort_every) == 0,
            lambda: pursuer.engage_abort(xT.T, mask, x_p, p.R_fear, p.R_com, hp.abort_frac),
            lambda: jnp.asarray(False))
        eng_end = engaged & ((t - t_eng0 >= hp.tau_e - 0.5 * dt) | abort)
        node = node + eng_end.astype(i32)
        mode = jnp.where(eng_end, FLY, mode)
        stale = t - t_last > hp.t_samp_max
        need = (eng_end & ((node >= cnt) | stale)) | ((mode == FLY) & stale) | ~has
        n_ref = c.n_ref + r.astype(i32)
        # metrics and termination on the new state
        x_cg1 = _cg(xT, maskf, n)
        dr = xT - x_cg1[:, None]
        R_F = jnp.sqrt(jnp.max(jnp.where(mask, jnp.sum(dr * dr, axis=0), 0.0)))
        v_cg1 = _cg(vT, maskf, n)
        lat = geometry.lateral_to_line(x_cg1, side, R_div, v_d)
        dv = x_cg1 - geometry.x_div(side, R_div, v_d, x_cg1[2])
        crossed = (lat <= 0.0) | (dv[0] * dv[0] + dv[1] * dv[1] <= hp.eps_div ** 2)
        entered = c.entered | (min_clear < 0.0)
        passed = jnp.dot(x_cg1, v_hat) > hp.R_PZ + R_div
        heading = jnp.arctan2(side * jnp.dot(v_cg1, v_perp), jnp.dot(v_cg1, v_hat))
        new = HerdState(
            xT=xT, vT=vT, x_p=x_p, t=t, W=W, Wv=Wv, node=node, mode=mode, t_eng0=t_eng0,
            t_last=t_last, need_refresh=need, done=c.done | crossed | entered | passed,
            crossed=crossed, entered=entered, passed=passed, fragmented=c.fragmented,
            min_clear=min_clear, R_max=jnp.maximum(c.R_max, R_F), min_pd=min_pd,
            min_pclear=min_pclear,
            theta_sum=c.theta_sum + jnp.where(engaged, ce * heading, 0.0),
            eng_steps=c.eng_steps + ce * engaged.astype(i32),
            fly_steps=c.fly_steps + ce * (has & ~engaged).astype(i32), n_eng=n_eng, n_ref=n_ref,
        )
        out = jax.tree_util.tree_map(lambda a, b: jnp.where(c.done, a, b), c, new)
        return out, None

    def block(c: HerdState, b):
        x = c.xT.T
        x_cg = _cg(c.xT, maskf, n)
        # uniforms of block b: one table per run, Cranley-Patterson rotated by a per-block
        # random shift (each sample stays uniform in the box; 2-3 random numbers per block)
        shift = jax.random.uniform(jax.random.fold_in(key, b), (dims,), dtype=dt_)
        u = jnp.mod(U0 + shift[None, :], 1.0)
        W_new, Wv_new, _ = select_waypoints(None, x, mask, x_cg, side, sigma, p, hp, m,
                                            cfg.n_samples, cfg.sample_3d, u=u, n_eval=cfg.n_eval)
        c, _ = jax.lax.scan(lambda cc, j: step(cc, W_new, Wv_new, j), c,
                            jnp.arange(cfg.block // ce))
        frag = jax.lax.cond(
            (b % cfg.frag_every) == cfg.frag_every - 1,
            lambda: metrics.n_components(c.xT.T, p.R_com, mask) > 1,
            lambda: jnp.asarray(False))
        return c.replace(fragmented=c.fragmented | (frag & ~c.done)), None

    zero = jnp.zeros((), dt_)
    c0 = HerdState(
        xT=xT0, vT=vT0, x_p=x_p0, t=zero, W=jnp.zeros((m, 3), dt_), Wv=jnp.zeros(m, bool),
        node=jnp.zeros((), i32), mode=jnp.asarray(FLY, i32), t_eng0=zero, t_last=zero,
        need_refresh=jnp.asarray(True), done=jnp.asarray(False), crossed=jnp.asarray(False),
        entered=clear0 < 0.0, passed=jnp.asarray(False),
        fragmented=metrics.n_components(x0, p.R_com, mask) > 1, min_clear=clear0,
        R_max=R0, min_pd=pd0, min_pclear=jnp.sqrt(x_p0[0] * x_p0[0] + x_p0[1] * x_p0[1]) - hp.R_PZ,
        theta_sum=zero, eng_steps=jnp.zeros((), i32),
        fly_steps=jnp.zeros((), i32), n_eng=jnp.zeros((), i32), n_ref=jnp.zeros((), i32),
    )

    n_blocks = cfg.n_blocks
    per_rec = (int(cfg.stride) // cfg.block) if cfg.record else 1
    n_chunks = -(-n_blocks // per_rec)

    def chunk(c, j):
        c, _ = jax.lax.scan(block, c, j * per_rec + jnp.arange(per_rec))
        if cfg.progress:
            jax.debug.callback(_progress, c.t, c.done)
        rec = (c.t, c.xT.T, c.vT.T, c.x_p, c.mode, ~c.done)
        return c, rec

    def first_rec(c):
        return (c.t, c.xT.T, c.vT.T, c.x_p, c.mode, jnp.asarray(True))

    if cfg.early_exit:
        recs0 = None
        if cfg.record:
            recs0 = jax.tree_util.tree_map(
                lambda a: jnp.zeros((n_chunks,) + a.shape, a.dtype), first_rec(c0))

        def cond(state):
            c, j, _ = state
            return (j < n_chunks) & ~c.done

        def body(state):
            c, j, recs = state
            c, rec = chunk(c, j)
            if recs is not None:
                recs = jax.tree_util.tree_map(lambda buf, r: buf.at[j].set(r), recs, rec)
            return c, j + 1, recs

        c, _, recs = jax.lax.while_loop(cond, body, (c0, jnp.zeros((), i32), recs0))
    else:
        c, recs = jax.lax.scan(chunk, c0, jnp.arange(n_chunks))
    traj = None
    if cfg.record:
        fr = first_rec(c0)
        t, xs, vs, xps, modes, valid = [jnp.concatenate([a[None], b]) for a, b in zip(fr, recs)]
        # a record is valid if the run was still going at the end of the previous chunk
        valid = jnp.concatenate([jnp.ones(1, bool), valid[:-1]])
        traj = dict(t=t, x=xs, v=vs, x_p=xps, mode=modes, valid=valid)

    x_cg1, R_F, _, _ = _bird_metrics(c.xT, maskf, mask, n, c.x_p, hp.R_PZ)
    success = c.crossed & ~c.entered & ~c.fragmented
    start = -jnp.dot(x_cg0, v_hat)
    herd_dist = jnp.dot(x_cg1 - x_cg0, v_hat)
    nan = jnp.asarray(jnp.nan, dt_)
    n_e = jnp.maximum(c.n_eng, 1).astype(dt_)
    summary = dict(
        success=success,
        entered_pz=c.entered,
        fragmented=c.fragmented,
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
        tau_e_s=jnp.where((c.n_eng > 0) & (on > 0), c.eng_steps * dt / n_e, nan),
        tau_f_s=jnp.where((c.n_eng > 0) & (on > 0), c.fly_steps * dt / n_e, nan),
        n_engagements=jnp.where(on > 0, c.n_eng, 0),
        n_refreshes=c.n_ref,
        final_lateral_m=geometry.lateral_to_line(x_cg1, side, R_div, v_d),
        # Section VIII: "the pursuer itself may end up intruding into PZ" (Fig. 16)
        pursuer_entered_pz=(on > 0) & (c.min_pclear < 0.0),
        min_pursuer_pz_clearance_m=jnp.where(on > 0, c.min_pclear, nan),
    )
    return summary, traj


herd_jit = jax.jit(herd, static_argnames="cfg")
#: vmap over (key, scenario) with a shared static cfg: ``herd_batch(keys, scenarios, cfg)``.
herd_batch = jax.jit(jax.vmap(herd, in_axes=(0, 0, None)), static_argnames="cfg")
