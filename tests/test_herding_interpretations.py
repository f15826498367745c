"""Issue 10: the readings of Algorithms 1-2 (switches), the approach-bound safety filter, the
end-of-run fragmentation check, and the state machine of Alg. 1 in herding runs.

* Alg. 2 against a plain NumPy reference (both selections, both samplings) on fixed uniforms;
* the safety filter against the geometry it promises (every bird beyond R_min after the step);
* one batched float64 run of six small scenarios built to exercise tau_e, the refresh after the
  last node and after t_samp_max, the ENGAGE abort, the eps_1 termination, a pursuer started
  inside the flock (issue 15: no success), and a flock that splits in the block the run ends.
"""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, flocks, presets
from jaxflock.herding import (HerdParams, MWaypointParams, calibrated_parts, geometry, herd_batch,
                              safety, stack_scenarios, waypoints)
from jaxflock.herding.scenario import switch_code, switch_name
from jaxflock.params import ParameterError

P = FlockParams.paper()


# ----------------------------------------------------------------------------------------------
# Algorithm 2: NumPy reference
def _ref_alg2(u, x, mask, x_cg, side, sigma, p, hp, wp, m, n_samples, n_eval, pool, selection,
              sampling):
    """Alg. 2 written out plainly (float64, loops): box draws, X_p test, the first n_eval in
    X_p, rho of eq. (17) with eq. (14) (every bird within R_fear closing), then the selection."""
    x = np.asarray(x, float)
    xb = x[np.asarray(mask)]
    R_fear, R_min = float(p.R_fear), float(hp.R_min)
    lo = xb.min(0) - np.array([R_fear, R_fear, 0.0])
    hi = xb.max(0) + np.array([R_fear, R_fear, 0.0])
    u = np.asarray(u, float)
    s = np.column_stack([lo[0] + u[:, 0] * (hi[0] - lo[0]), lo[1] + u[:, 1] * (hi[1] - lo[1]),
                         np.full(len(u), xb[:, 2].mean())])
    dmin = np.array([np.linalg.norm(xb - q, axis=1).min() for q in s])
    ok = (dmin >= R_min) & (dmin <= R_fear)
    if sampling == "box":
        ok &= np.arange(pool) < n_samples
    S = s[np.flatnonzero(ok)[:n_eval]]
    v_d = np.asarray(p.v_d, float)
    vh = np.array([v_d[0], v_d[1], 0.0]) / np.hypot(v_d[0], v_d[1])
    vp = np.array([-vh[1], vh[0], 0.0])
    rd = side * float(hp.R_PZ + hp.s) * vp + np.array([0, 0, x_cg[2]]) - np.asarray(x_cg)
    rho = []
    for q in S:
        F = np.zeros(3)
        for xi in xb:
            d = np.linalg.norm(xi - q)
            if d < R_fear:
                F += (xi - q) / d**3
        F *= float(p.k_p) / len(xb)
        g = float(p.k_g) * v_d + F
        rho.append(sigma * (rd[0] * g[1] - rd[1] * g[0]))
    rho = np.array(rho)
    dw = float(wp.delta_w)

    def far(i, chosen):
        return all(np.linalg.norm(S[i] - S[j]) > dw for j in chosen)

    if selection == "greedy":
        chosen = []
        for i in np.argsort(-rho, kind="stable"):
            if rho[i] > 0 and far(i, chosen):
                chosen.append(i)
    else:
        acc = [i for i in range(len(S))]
        chosen = []
        for i in acc:
            if rho[i] > 0 and far(i, chosen):
                chosen.append(i)
        chosen = sorted(chosen, key=lambda i: -rho[i])
    chosen = chosen[:m]
    return S[chosen], rho[chosen]


def _random_case(rng, dtype):
    n = int(rng.integers(4, 16))
    x, mask = flocks.dense(n, float(rng.uniform(2.0, 5.0)), n_max=16)
    x = np.asarray(x) + rng.normal(0, 0.8, np.shape(x)) + np.array([-300.0, rng.uniform(-15, 15),
                                                                     0.0])
    x = np.where(np.asarray(mask)[:, None], x, 0.0).astype(dtype)
    cg = x[np.asarray(mask)].astype(float).mean(0)
    return x, np.asarray(mask), cg


@pytest.mark.parametrize("selection", ["greedy", "paper"])
@pytest.mark.parametrize("sampling", ["box", "paper"])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_select_waypoints_matches_numpy_reference(selection, sampling, dtype):
    rng = np.random.default_rng({"greedy": 1, "paper": 2}[selection] + 10 * (sampling == "box"))
    n_samples, n_eval, pool, m = 120, 40, 240, 5
    compared = 0
    for case in range(6):
        x, mask, cg = _random_case(rng, dtype)
        parts = calibrated_parts(R_min=float(rng.choice([5.0, 8.0])), selection=selection,
                                 sampling=sampling, delta_w=float(rng.choice([2.0, 4.0])))
        hp, wp = parts["herd"], parts["policy_params"]
        side = float(geometry.choose_side(jnp.asarray(cg), jnp.asarray(P.v_d)))
        sig = float(geometry.sigma0(jnp.asarray(cg), side, float(hp.R_div), jnp.asarray(P.v_d)))
        u = rng.uniform(size=(pool, 2)).astype(dtype)
        W, valid, rho = waypoints.select_waypoints(
            None, jnp.asarray(x), jnp.asarray(mask), jnp.asarray(cg, dtype), side, sig, P, hp,
            wp, m, n_samples, False, u=jnp.asarray(u), n_eval=n_eval, n_pool=pool)
        W = np.asarray(W, float) + cg
        valid, rho = np.asarray(valid), np.asarray(rho, float)
        Wr, rr = _ref_alg2(u, x, mask, cg, side, sig, P, hp, wp, m, n_samples, n_eval, pool,
                           selection, sampling)
        k = len(rr)
        assert valid.sum() == k and valid[:k].all()
        tol = dict(rtol=1e-9, atol=1e-9) if dtype == np.float64 else dict(rtol=2e-4, atol=2e-3)
        np.testing.assert_allclose(W[:k], Wr, **tol)
        np.testing.assert_allclose(rho[:k], rr, rtol=tol["rtol"] * 10, atol=tol["atol"])
        compared += k
    assert compared >= 12  # real sets were compared


def test_the_two_selections_differ_and_greedy_starts_at_the_best_sample():
    """The greedy set's first waypoint is the arg-max of sigma rho over the eligible samples;
    the printed scan keeps a set whose best rho is no larger (and on these flocks smaller)."""
    rng = np.random.default_rng(7)
    lower = 0
    for _ in range(8):
        x, mask, cg = _random_case(rng, np.float64)
        side = float(geometry.choose_side(jnp.asarray(cg), jnp.asarray(P.v_d)))
        hp_g = HerdParams.calibrated(R_min=5.0)
        wp_g = MWaypointParams.calibrated(selection="greedy")
        wp_p = MWaypointParams.calibrated(selection="paper")
        sig = float(geometry.sigma0(jnp.asarray(cg), side, float(hp_g.R_div), jnp.asarray(P.v_d)))
        u = rng.uniform(size=(200, 2))
        s, ok, _ = waypoints.sample_X_p(None, jnp.asarray(x), jnp.asarray(mask), 5.0, P.R_fear,
                                        200, u=jnp.asarray(u))
        s, ok = np.asarray(s), np.asarray(ok)
        first = np.flatnonzero(ok)[:64]
        r = sig * np.asarray(geometry.rho(jnp.asarray(s[first]), jnp.asarray(x), jnp.asarray(mask),
                                          jnp.asarray(cg), side, float(hp_g.R_div), P.v_d, P.k_g,
                                          P.k_p, P.R_fear))
        if not (r > 0).any():
            continue
        args = (None, jnp.asarray(x), jnp.asarray(mask), jnp.asarray(cg), side, sig, P)
        Wg, vg, rg = waypoints.select_waypoints(*args, hp_g, wp_g, 5, 200, u=jnp.asarray(u),
                                                n_eval=64)
        Wp, vp, rp = waypoints.select_waypoints(*args, hp_g, wp_p, 5, 200, u=jnp.asarray(u),
                                                n_eval=64)
        best = int(np.argmax(np.where(r > 0, r, -np.inf)))
        np.testing.assert_allclose(np.asarray(Wg)[0] + cg, s[first][best], atol=1e-9)
        assert float(rg[0]) == pytest.approx(float(r[best]), rel=1e-9)
        assert float(rp[0]) <= float(rg[0]) + 1e-12
        lower += float(np.sum(rp)) < float(np.sum(rg)) - 1e-9
    assert lower >= 3


def test_switch_names_and_codes():
    hp = MWaypointParams.calibrated(selection="paper", sampling="box", node_advance=1)
    assert (float(hp.selection), float(hp.sampling), float(hp.node_advance)) == (1.0, 0.0, 1.0)
    assert switch_name("selection", hp.selection) == "paper"
    assert switch_code("node_advance", "latched") == 0.0
    with pytest.raises(ParameterError, match="selection must be one of greedy | paper"):
        MWaypointParams.calibrated(selection="best")
    with pytest.raises(ParameterError, match="sampling"):
        presets.build("paper-fig18", {"sampling": 0.5})
    _, cfg, info = presets.build("paper-fig18", {"node_advance": "paper", "n_pool": 400,
                                                 "t_max": 1.0})
    assert info["node_advance"] == "paper" and cfg.policy_config.pool == 400
    _, cfg, _ = presets.build("paper-fig18", {"n_pool": 100, "t_max": 1.0})
    assert cfg.policy_config.pool == cfg.policy_config.n_samples == 200  # at least the box draws


# ----------------------------------------------------------------------------------------------
# the safety filter
def test_safety_filter_keeps_every_bird_beyond_R_min():
    rng = np.random.default_rng(5)
    R_min, dt, v_max = 5.0, 0.05, 3.0
    hit = 0
    f = jax.jit(lambda xp, u, x, m, v: safety.filter_velocity(xp, u, x, m, R_min, dt, v=v,
                                                              v_max=v_max))
    for _ in range(300):
        n = int(rng.integers(1, 10))
        x = rng.normal(0, 3.0, (12, 3)) * np.array([1, 1, 0.2])
        mask = np.arange(12) < n
        v = rng.normal(0, 0.5, (12, 3)) + np.array([1.0, 0, 0])
        # a pursuer just outside the bound of one bird, heading in at full speed
        i = int(rng.integers(0, n))
        dirn = rng.normal(size=3)
        dirn /= np.linalg.norm(dirn)
        xp = x[i] + (R_min + rng.uniform(0.0, 0.2)) * dirn
        d_now = np.linalg.norm(x[mask] - xp, axis=1)
        if d_now.min() < R_min:  # started inside another bird's bound: not a feasible case
            continue
        u = -v_max * dirn + rng.normal(0, 0.5, 3)
        u = u * min(1.0, v_max / np.linalg.norm(u))
        uf = np.asarray(f(xp, u, x, mask, v))
        assert np.linalg.norm(uf) <= v_max * (1 + 1e-9)
        d_next = np.linalg.norm((x + dt * v)[mask] - (xp + dt * uf), axis=1)
        assert d_next.min() >= R_min + safety.MARGIN - 1e-9
        hit += np.linalg.norm(uf - u) > 1e-6
    assert hit > 100  # the filter acted on most of these
    # far from every bird the command passes unchanged
    x = np.zeros((3, 3))
    u = np.array([3.0, 0.0, 0.0])
    out = np.asarray(f(np.array([50.0, 0, 0]), u, x, np.ones(3, bool), np.zeros((3, 3))))
    np.testing.assert_array_equal(out, u)


# ----------------------------------------------------------------------------------------------
# herding runs of Alg. 1 (one batched compile, float64)
CP = 0.2  # the control period (4 steps of 0.05 s)


def _frag_scenario(base):
    """Two birds 14 m apart (< R_com = 15 m) flying apart at 6 m/s, their CG 0.5 m before the
    line through x_div: the run ends in its first block (line crossed) with a split flock."""
    n_max = base.x0.shape[0]
    R_div = float(base.herd.R_PZ + base.herd.s)
    x0 = np.zeros((n_max, 3))
    v0 = np.zeros((n_max, 3))
    mask = np.zeros(n_max, bool)
    mask[:2] = True
    x0[0] = [-300.0, R_div - 0.5 - 7.0, 0.0]
    x0[1] = [-300.0, R_div - 0.5 + 7.0, 0.0]
    v0[0] = [1.0, 0.5 - 3.0, 0.0]
    v0[1] = [1.0, 0.5 + 3.0, 0.0]
    return base.replace(x0=x0, v0=v0, mask=mask, x_p0=np.array([-400.0, 0.0, 0.0]),
                        pursuer_on=0.0)


@pytest.fixture(scope="module")
def runs():
    common = dict(n_max=8, stride=0)
    specs = {
        "tau_e": dict(tau_e=3.0, t_samp_max=1e9),
        "stale": dict(t_samp_max=6.0),
        "abort": dict(abort_frac=0.1),
        "eps1": dict(eps_div=360.0),
        "inside": dict(pursuer_along=0.0),
        "frag": dict(),
    }
    scs, cfg = [], None
    for name, over in specs.items():
        sc, c, _ = presets.build("paper-fig18", dict(common, **over))
        if name == "frag":
            sc = _frag_scenario(sc)
        scs.append(sc)
        assert cfg is None or c == cfg
        cfg = c
    keys = jnp.stack([jax.random.PRNGKey(0)] * len(scs))
    s, _ = herd_batch(keys, stack_scenarios(scs), cfg)
    s = jax.tree_util.tree_map(np.asarray, s)
    return {name: {k: v[i] for k, v in s.items()} for i, name in enumerate(specs)}


def test_engagement_lasts_tau_e(runs):
    s = runs["tau_e"]
    assert s["success"] and s["n_engagements"] >= 5
    assert abs(float(s["tau_e_s"]) - 3.0) <= CP  # mean engagement = tau_e within one period


def test_refresh_after_the_last_node(runs):
    """t_samp_max = 1e9: a set is refreshed only once all its nodes are done, so the number of
    sets is the number of engagements over m (rounded up), plus at most the one being taken."""
    s = runs["tau_e"]
    n_eng, n_ref = int(s["n_engagements"]), int(s["n_refreshes"])
    assert -(-n_eng // 5) <= n_ref <= -(-n_eng // 5) + 1, (n_eng, n_ref)


def test_refresh_after_t_samp_max(runs):
    """t_samp_max = 6 s: a set lives at most t_samp_max + one engagement (+ a period), so there
    are at least sim_time / (6 + 4 + 0.2) refreshes, more than one set per five nodes."""
    s = runs["stale"]
    n_eng, n_ref = int(s["n_engagements"]), int(s["n_refreshes"])
    assert n_ref >= float(s["sim_time_s"]) / (6.0 + 4.0 + CP) - 1
    assert n_ref > -(-n_eng // 5) + 2


def test_engage_abort(runs):
    """abort_frac = 0.1: two neighbours of N_p more than 1.5 m apart end the engagement at the
    first abort test (every 2 control periods, so within 3), far short of tau_e = 4 s."""
    s = runs["abort"]
    assert s["n_engagements"] >= 5
    assert float(s["tau_e_s"]) <= 3 * CP + 1e-9  # arrival period + 2 to the test
    assert float(runs["tau_e"]["tau_e_s"]) > 2.5  # the same flock without the abort


def test_eps1_termination(runs):
    """Alg. 1 line 3's eps_1 branch: the run ends once the CG is within eps_div = 360 m of x_div (the CG starts 401 m from it),
    before it crosses the line through x_div (lateral distance still > 0)."""
    s = runs["eps1"]
    assert s["reached_line"] and s["success"]
    assert float(s["final_lateral_m"]) > 0.0
    base = runs["tau_e"]  # the same flock run to the line takes longer
    assert float(s["sim_time_s"]) < float(base["sim_time_s"])
    # the CG's horizontal distance to x_div at the end: sqrt(along^2 + lateral^2) <= eps_div
    along = float(s["start_distance_m"]) - float(s["herding_distance_m"])
    assert np.hypot(along, float(s["final_lateral_m"])) <= 360.0 + 1.0


def test_pursuer_started_inside_the_flock_is_no_success(runs):
    """Issue 15: a run that broke the approach bound by more than 1 cm is not a success."""
    s = runs["inside"]
    assert float(s["approach_violation_m"]) > 1.0
    assert float(s["approach_violation_m"]) == pytest.approx(
        5.0 - float(s["min_pursuer_distance_m"]))
    assert not s["success"]
    for name in ("tau_e", "stale", "eps1"):
        assert float(runs[name]["approach_violation_m"]) <= 0.01, name


def test_fragmentation_in_the_last_block(runs):
    s = runs["frag"]
    assert s["reached_line"] and not s["entered_pz"]
    assert float(s["sim_time_s"]) <= 2.0  # ended in its first (and last) block
    assert s["fragmented"] and not s["success"]


def test_fragmentation_uses_the_r_com_graph_on_knn_runs():
    """On a knn:1 run, two pairs of birds 10 m apart (< R_com = 15 m) are two components of the
    knn graph but one of the R_com graph: not fragmented (docs/interpretations.md); moved 20 m
    apart they are fragmented."""
    from jaxflock.herding import HerdConfig, herd_jit

    cfg = HerdConfig(n_max=4, steps=80, stride=None, graph="knn:1")
    base, _, _ = presets.build("paper-fig18", dict(n_max=4, n=4, t_max=4.0))
    R_div = float(base.herd.R_PZ + base.herd.s)
    out = {}
    for gap in (10.0, 20.0):
        y = R_div - 0.5 + np.array([-gap / 2 - 0.5, -gap / 2 + 0.5, gap / 2 - 0.5, gap / 2 + 0.5])
        x0 = np.column_stack([np.full(4, -300.0), y, np.zeros(4)])
        v0 = np.tile([1.0, 0.5, 0.0], (4, 1))
        sc = base.replace(x0=x0, v0=v0, mask=np.ones(4, bool), x_p0=np.array([-400.0, 0, 0]),
                          pursuer_on=0.0)
        s, _ = herd_jit(jax.random.PRNGKey(0), sc, cfg)
        out[gap] = jax.tree_util.tree_map(np.asarray, s)
    # the knn:1 graph (each bird's nearest, made undirected) has two components either way
    d = np.abs(np.subtract.outer(y, y)) + np.eye(4) * 1e9
    nearest = d.argmin(1)
    assert set(map(frozenset, enumerate(nearest))) == {frozenset({0, 1}), frozenset({2, 3})}
    assert out[10.0]["reached_line"] and not out[10.0]["fragmented"] and out[10.0]["success"]
    assert out[20.0]["fragmented"] and not out[20.0]["success"]
