"""Model mismatch (issue 14 item 2): the herder plans with its belief, the flock flies the truth.

With belief == truth every summary equals main's recorded float64 numbers bit for bit; a belief
that differs changes Alg. 2's waypoints exactly as a NumPy reference of the planner says; it
never reaches the flock's own dynamics."""
import json
import math

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import policy_fixture as fx
from test_herding_response import RECORDED, _assert_bitwise, _summary
from jaxflock import presets
from jaxflock.herding import HerdParams, MWaypointParams, herd_jit
from jaxflock.herding.waypoints import select_waypoints
from jaxflock.params import PAPER_TABLE_I, FlockParams, ParameterError
from jaxflock.response import ResponseParams

TRUTH = {f"belief.{k}": float(PAPER_TABLE_I[k]) for k in presets.BELIEF_FIELDS}


@pytest.mark.slow  # (the default suite runs it with a perfect tracker: test_tracker.py)
def test_belief_equal_to_truth_is_main_bit_for_bit():
    got = _summary("paper-fig18", t_max=60.0, **TRUTH, **{"belief.response": "paper"})
    _assert_bitwise(got, RECORDED["quick:paper-fig18"], "belief == truth")


@pytest.mark.slow
def test_belief_equal_to_truth_replays_the_mwaypoint_fixture():
    i = fx.FAST[0]
    name, ov = fx.SCENARIOS[i]
    want = json.loads(fx.PATH.read_text())[i]["summary"]
    sc, cfg, _ = presets.build(name, dict(ov, stride=0, **TRUTH))
    assert sc.belief is not None
    s, _ = herd_jit(jax.random.PRNGKey(int(ov["seed"])), sc, cfg)
    got = {k: (None if isinstance(v, float) and math.isnan(v) else v)
           for k, v in ((k, jax.device_get(a).item()) for k, a in s.items())}
    diff = {k: (want[k], got[k]) for k in want if want[k] != got[k]}
    assert not diff, diff


# ------------------------------------------------------------------ the planner, NumPy reference
def _r_dc(x_cg, side, R_div, v_d):
    vh = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
    vp = np.cross([0.0, 0.0, 1.0], vh)
    return side * R_div * vp + np.array([0.0, 0.0, x_cg[2]]) - x_cg


def _reference_greedy(x, s, p, hp, side, sigma, m, model="paper", a_max=None):
    """Alg. 2 (greedy selection, all samples evaluated) in NumPy: X_p (eq. 13) with the
    belief's R_fear, rho (eq. 17) with the belief's k_p, k_g and R_fear, m picks delta_w apart."""
    n = len(x)
    x_cg = x.mean(axis=0)
    d2 = ((s[:, None, :] - x[None, :, :]) ** 2).sum(-1)
    dmin2 = d2.min(1)
    ok = (dmin2 >= hp["R_min"] ** 2) & (dmin2 <= p["R_fear"] ** 2)
    d = np.sqrt(np.maximum(d2, 1e-6))
    w = np.where(d2 < p["R_fear"] ** 2, d ** -3, 0.0)
    if model == "saturated":
        w = w * np.minimum(1.0, a_max / (p["k_p"] / d ** 2))
    F = p["k_p"] / n * (w[:, :, None] * (x[None] - s[:, None])).sum(1)
    rd = _r_dc(x_cg, side, hp["R_PZ"] + hp["s"], p["v_d"])
    G = p["k_g"] * np.asarray(p["v_d"])[None, :2] + F[:, :2]
    rho = sigma * (rd[0] * G[:, 1] - rd[1] * G[:, 0])
    score = np.where(ok & (rho > 0), rho, -np.inf)
    out = []
    for _ in range(m):
        j = int(np.argmax(score))
        if not np.isfinite(score[j]):
            break
        out.append(s[j] - x_cg)
        score = np.where(((s - s[j]) ** 2).sum(1) <= hp["delta_w"] ** 2, -np.inf, score)
    return np.array(out).reshape(-1, 3)


def _planner_case(dtype):
    rng = np.random.default_rng(7)
    n, S = 12, 300
    x = np.c_[rng.normal(0, 4.0, (n, 2)) + [-150.0, 8.0], np.zeros(n)].astype(dtype)
    # the flock heads 20 deg off v_d, away from the locus: the k_g v_d term of rho is negative,
    # so how strong the herder believes F_p to be decides which samples count (rho > 0)
    v_d = (math.cos(math.radians(-25)), math.sin(math.radians(-25)), 0.0)
    u = rng.uniform(size=(S, 2)).astype(dtype)
    return x, u, v_d


def _samples(x, u, R_fear):
    """Alg. 2's box: the birds' bounding box grown by the (believed) R_fear."""
    lo = x[:, :2].min(0) - R_fear
    hi = x[:, :2].max(0) + R_fear
    return np.c_[lo + u * (hi - lo), np.full(len(u), x[:, 2].mean())]


@pytest.mark.parametrize("dtype,tol", [(np.float32, 1e-3), (np.float64, 1e-9)])
@pytest.mark.parametrize("belief", [dict(k_p=20.0), dict(k_p=2.5), dict(R_fear=13.0),
                                    dict(k_g=0.4), dict(k_p=40.0, model="saturated")])
def test_planner_uses_the_belief_as_the_numpy_reference(dtype, tol, belief):
    x, u, v_d = _planner_case(dtype)
    hp = HerdParams.calibrated(R_min=5.0)
    wp = MWaypointParams.calibrated(selection="greedy")
    hpd = {k: float(getattr(hp, k)) for k in ("R_min", "R_PZ", "s")}
    hpd["delta_w"] = float(wp.delta_w)
    belief = dict(belief)
    model = belief.pop("model", "paper")
    truth = FlockParams.paper(v_d=v_d)
    bel = truth.replace(**belief)
    rp = ResponseParams.defaults(a_max=1.0)
    mask = np.ones(len(x), bool)
    x_cg = x.mean(0)
    side, sigma = 1.0, 1.0
    m = 5

    def plan(p, mdl):
        pj = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), p)
        hj = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), hp)
        wj = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), wp)
        W, valid, _ = select_waypoints(None, jnp.asarray(x), jnp.asarray(mask), jnp.asarray(x_cg),
                                       jnp.asarray(side, dtype), jnp.asarray(sigma, dtype), pj,
                                       hj, wj, m, len(u), u=jnp.asarray(u), n_eval=None,
                                       model=mdl, rp=jax.tree_util.tree_map(
                                           lambda a: jnp.asarray(a, dtype), rp))
        return np.asarray(W)[np.asarray(valid)]

    def ref(p, mdl):
        pd = {k: float(getattr(p, k)) for k in ("k_p", "k_g", "R_fear")}
        pd["v_d"] = v_d
        x64 = x.astype(np.float64)
        s = _samples(x64, u.astype(np.float64), pd["R_fear"])
        return _reference_greedy(x64, s, pd, hpd, side, sigma, m, mdl, a_max=1.0)

    W_truth, W_bel = plan(truth, "paper"), plan(bel, model)
    R_truth, R_bel = ref(truth, "paper"), ref(bel, model)
    assert W_truth.shape == R_truth.shape and W_bel.shape == R_bel.shape
    np.testing.assert_allclose(W_truth, R_truth, atol=tol * 10)
    np.testing.assert_allclose(W_bel, R_bel, atol=tol * 10)
    # the belief moved the plan
    assert W_bel.shape != W_truth.shape or np.max(np.abs(W_bel - W_truth)) > 0.1


@pytest.mark.slow
def test_belief_never_reaches_the_flock():
    """hold reads no gain (only the approach bound): a wrong belief leaves its run, the flock's
    dynamics included, bit for bit as it was (m-waypoint's changes: the slow test below)."""
    wrong = dict(TRUTH, **{"belief.k_p": 20.0, "belief.k_s": 0.01, "belief.R_fear": 14.0,
                           "belief.k_g": 0.4})
    a = _summary("paper-fig18", t_max=30.0, policy="hold", **TRUTH)
    b = _summary("paper-fig18", t_max=30.0, policy="hold", **wrong)
    assert all((a[k] == b[k]) or (math.isnan(a[k]) and math.isnan(b[k])) for k in a), (a, b)


@pytest.mark.slow
def test_wrong_belief_changes_the_mwaypoint_run():
    wrong = dict(TRUTH, **{"belief.k_p": 20.0, "belief.k_s": 0.01, "belief.R_fear": 14.0,
                           "belief.k_g": 0.4})
    c = _summary("paper-fig18", t_max=30.0, **TRUTH)
    d = _summary("paper-fig18", t_max=30.0, **wrong)
    assert any(c[k] != d[k] for k in ("final_lateral_m", "min_pursuer_distance_m"))


def test_approach_bound_from_the_belief():
    # eq. (11) at Table I: 5.345 m (paper: 5.34); k_p x 2: x sqrt 2; a belief below R_agg: R_agg
    assert presets.approach_bound("eq11", {}) == pytest.approx(5.3452, abs=1e-3)
    assert presets.approach_bound("eq11", {"belief.k_p": 20.0}) == pytest.approx(
        5.3452 * math.sqrt(2), abs=1e-3)
    assert presets.approach_bound("eq11", {"belief.k_p": 5.0}) == 5.0
    assert presets.approach_bound("eq12", {}) == pytest.approx(6.379, abs=1e-3)
    _, _, info = presets.build("paper-fig17", {"R_min": "eq11", "belief.k_p": 20.0, "t_max": 1})
    assert info["R_min"] == pytest.approx(7.559, abs=1e-3) and info["belief.k_p"] == 20.0
    with pytest.raises(ParameterError, match="R_min"):
        presets.build("paper-fig17", {"R_min": "eq99"})
    with pytest.raises(ParameterError, match="belief"):
        presets.build("paper-fig17", {"belief.R_fear": -1.0})
    with pytest.raises(ParameterError, match="belief.response"):
        presets.build("paper-fig17", {"belief.response": "psychic"})
