"""m-waypoint (Algorithms 1-2 of the paper) behind the policy interface.

``plan`` runs Alg. 2 once per planning block, at its start, on the block's initial flock
(waypoints relative to x_cg); ``act`` is Alg. 1's state machine (take the fresh set where a
refresh was requested, FLY/ENGAGE, lines 9-13) and the FLY/ENGAGE command (``pursuer.command``);
``after`` is the end-of-period part of Alg. 1 (the ENGAGE end after tau_e or on the abort test of
Section V-C, node advance, line 14's refresh request) on the flock after the period's dynamics.
Under vmap, where both sides of a cond run, resampling so costs one Alg. 2 per block; the set
Alg. 1 takes is at most one block old. Every float of Algs. 1-2 is a HerdParams field (the
policy's ``params`` is empty: it reads ``ctx.hp``).

Samples: a (pool, 2|3) uniform table drawn at ``init`` from ``fold_in(key, 2**31 - 1)`` (and
``2**31 - 2`` for the pool's extra draws), rotated at block b by a shift drawn from the plan key
``fold_in(key, b)``. The numbers are those of the pre-interface rollout (bit-identical in
float64: tests/test_policies.py).

FLY between nodes has two readings (``HerdParams.fly_path``, docs/interpretations.md): ``inside``
slides round the flock at the node's clearance; ``outside`` keeps R_fear + fly_fear_margin from
every bird and enters the node from its gate as ENGAGE (``pursuer.outside_gate``; the flag
``MWState.clear`` allows one entry per pass outside).

k pursuers (the paper gives k = 1): one Alg. 2 call selects k*m waypoints (the same
rho and delta_w separation), node i of the sorted set belongs to pursuer i mod k, so every
pursuer gets m nodes interleaved in rho order; each pursuer runs its own Alg. 1 state machine on
its nodes (docs/model.md).
"""
from __future__ import annotations

from typing import Any

import jax
import jax.numpy as jnp

from jaxflock import struct
from jaxflock.herding import pursuer
from jaxflock.herding.policies.base import Policy, PolicyInfo, parse_overrides, register
from jaxflock.herding.waypoints import select_waypoints

__all__ = ["MWAYPOINT", "MWState", "FLY", "ENGAGE"]

FLY, ENGAGE = 0, 1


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


def make_params(k, hp, overrides):
    parse_overrides(MWAYPOINT, overrides)
    return ()


def init(key, obs, params, ctx):
    cfg, dt_ = ctx.cfg, ctx.dtype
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
                   n_nodes=zi)


def plan(key, s: MWState, obs, params, ctx):
    cfg, k, m = ctx.cfg, ctx.k, ctx.cfg.m
    dims = s.U0.shape[1]
    # uniforms of this block: one table per run, Cranley-Patterson rotated by a per-block
    # random shift (each sample stays uniform in the box; 2-3 random numbers per block)
    shift = jax.random.uniform(key, (dims,), dtype=ctx.dtype)
    u = jnp.mod(s.U0 + shift[None, :], 1.0)
    W, Wv, _ = select_waypoints(None, obs.xT.T, obs.mask, obs.x_cg, obs.side, obs.sigma, ctx.p,
                                ctx.hp, k * m, cfg.n_samples, cfg.sample_3d, u=u,
                                n_eval=cfg.n_eval, n_pool=cfg.pool, model=ctx.response,
                                rp=ctx.rp)
    # node i (in rho order) to pursuer i mod k; each pursuer's valid nodes stay first
    W = W.reshape(m, k, 3).transpose(1, 0, 2)
    Wv = Wv.reshape(m, k).T
    return s.replace(W_new=W, Wv_new=Wv)


def _act1(s, i, x_p, obs, ctx):
    """Alg. 1 up to the command for pursuer i (the rollout's step before its dynamics)."""
    hp, m = ctx.hp, ctx.cfg.m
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
    near = has & (e2 < hp.eps_fly ** 2)
    # fly_path = outside: the entry from the node's gate is ENGAGE (the pursuer is within R_fear:
    # a stimulus), once the pursuer has been outside R_fear + margin since the last node ended;
    # the node's tau_e still runs from its arrival within eps_fly, as with inside
    d_p, gate = pursuer.outside_gate(x_p, target, x, obs.mask, ctx.p.R_fear, hp)
    clear = s.clear[i] | (d_p >= ctx.p.R_fear + hp.fly_fear_margin - pursuer.CLEAR_TOL)
    gate_in = (hp.fly_path > 0.5) & has & clear & (e2 < gate * gate)
    # Alg. 1 lines 9-13. latched: FLY until within eps_fly, then ENGAGE until the node ends.
    # paper: the distance is re-tested every period (ENGAGE only while within eps_fly); the
    # node's engagement time runs from its first arrival
    arrive = near & ~started
    paper_adv = hp.node_advance > 0.5
    mode = jnp.where(paper_adv, jnp.where(near | gate_in, ENGAGE, FLY),
                     jnp.where(arrive | gate_in, ENGAGE, mode))
    started = started | arrive
    t_eng0 = jnp.where(arrive, obs.t, s.t_eng0[i])
    n_eng = s.n_eng[i] + arrive.astype(i32)
    engaged = (mode == ENGAGE) & has
    u_cmd = pursuer.command(x_p, target, x, obs.mask, v_cg, hp, engaged, R_fear=ctx.p.R_fear)
    u_p = jnp.where(has, u_cmd, pursuer.clip_speed(v_cg, hp.v_p_max))
    n_ref = s.n_ref[i] + r.astype(i32)
    n_nodes = s.n_nodes[i] + jnp.where(r, cnt, 0).astype(i32)
    new = dict(W=W, Wv=Wv, node=node, mode=mode, started=started, t_eng0=t_eng0, t_last=t_last,
               engaged=engaged, has=has, n_eng=n_eng, n_ref=n_ref, clear=clear,
               n_nodes=n_nodes)
    return u_p, new


def _stack(rows):
    return {key: jnp.stack([r[key] for r in rows]) for key in rows[0]}


def act(key, s: MWState, obs, params, ctx):
    outs = [_act1(s, i, obs.x_p[i], obs, ctx) for i in range(ctx.k)]
    u = jnp.stack([o[0] for o in outs])
    return u, s.replace(**_stack([o[1] for o in outs]))


def after(key, s: MWState, obs, params, ctx):
    """End of the control period (obs: the flock after its dynamics, t at the period's end)."""
    hp, cfg, p = ctx.hp, ctx.cfg, ctx.p
    i32 = jnp.int32
    paper_adv = hp.node_advance > 0.5
    t = obs.t
    rows = []
    for i in range(ctx.k):
        x_p = obs.x_p[i]
        # ENGAGE ends after tau_e or on the abort condition (Section V-C); the (n, n) abort
        # test runs on a schedule (unbatched predicate: only one side runs, even under vmap)
        abort = jax.lax.cond(
            (obs.period % cfg.abort_every) == 0,
            lambda: pursuer.engage_abort(obs.xT.T, obs.mask, x_p, p.R_fear, p.R_com,
                                         hp.abort_frac),
            lambda: jnp.asarray(False))
        started, has, engaged = s.started[i], s.has[i], s.engaged[i]
        # (paper node advance: the node ends tau_e after its first arrival, in FLY or ENGAGE)
        # (latched: ENGAGE implies arrived, except on an outside entry before the arrival)
        live = jnp.where(paper_adv, started & has, engaged & started)
        eng_end = live & ((t - s.t_eng0[i] >= hp.tau_e - 0.5 * cfg.dt) | abort)
        node = s.node[i] + eng_end.astype(i32)
        mode = jnp.where(eng_end, FLY, s.mode[i])
        started = started & ~eng_end
        stale = t - s.t_last[i] > hp.t_samp_max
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
                      n_nodes=jnp.sum(s.n_nodes))


MWAYPOINT = register(Policy(
    name="mwaypoint", init=init, act=act, make_params=make_params, plan=plan, after=after,
    info=info, keys=(),
    doc="Algorithms 1-2 (m waypoints, FLY/ENGAGE); k pursuers share one Alg. 2 set of k*m nodes"))
