"""The D_p,min search (Section VI) against the pulsed-engagement model of eq. (19), where the
least successful start distance has a closed form and Theorem 2 (eq. 20) a known margin."""
import dataclasses
import math

import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock.sweep.dpmin import _update, dpmin_search, n_rounds, theorem2
from jaxflock.sweep.spec import DpminSettings


@dataclasses.dataclass(frozen=True)
class _Cfg:
    n_max: int = 1


class PulsedKind:
    """Eq. (19) with instantaneous switching: engaged for tau_e (CG at angle theta to v_d, speed
    ||v_d|| / cos(theta), so along-track speed ||v_d|| always), then tau_f flying (along v_d).
    Herding succeeds if the lateral shift reaches R_div before the CG comes abeam the PZ, i.e.
    within T = D / ||v_d||."""

    name = "pulsed-eq19"
    supports_dpmin = True

    def build(self, row, cfg):
        return {k: np.float64(row[k]) for k in ("start_distance", "theta", "tau_e", "tau_f",
                                                 "v", "R_div")}

    def run(self, key, x, cfg):
        T = x["start_distance"] / x["v"]
        P = x["tau_e"] + x["tau_f"]
        k = jnp.floor(T / P)
        engaged = k * x["tau_e"] + jnp.minimum(T - k * P, x["tau_e"])
        lateral = x["v"] * jnp.tan(x["theta"]) * engaged
        return dict(success=lateral >= x["R_div"], theta_rad=x["theta"], tau_e_s=x["tau_e"],
                    tau_f_s=x["tau_f"], lateral_m=lateral)

    def R_div(self, row):
        return row["R_div"]


def exact_dpmin(theta, tau_e, tau_f, v, R_div):
    """Least D with lateral shift >= R_div: q = R_div / (v tan(theta) tau_e) engagements,
    ceil(q) - 1 whole periods then the rest of one engagement."""
    q = R_div / (v * math.tan(theta) * tau_e)
    j = math.ceil(q) - 1
    return v * (j * (tau_e + tau_f) + (q - j) * tau_e)


ROWS = [dict(theta=th, tau_e=te, tau_f=tf, v=1.0, R_div=30.0)
        for th, te, tf in [(0.17, 4.0, 4.8), (0.3, 4.0, 1.0), (0.1, 2.0, 6.0), (0.25, 6.0, 0.0),
                           (0.17, 3.0, 3.0)]]


@pytest.mark.parametrize("candidates, tol", [(8, 5.0), (3, 1.0), (2, 0.5)])
def test_search_brackets_the_exact_dpmin_within_tol(candidates, tol):
    settings = DpminSettings(lo=20.0, hi=1500.0, candidates=candidates, tol=tol)
    kind = PulsedKind()
    out = dpmin_search(kind, _Cfg(), ROWS, list(range(len(ROWS))), 0, settings, chunk_size=8,
                       lanes=4)
    for i, r in enumerate(ROWS):
        d_star = exact_dpmin(r["theta"], r["tau_e"], r["tau_f"], r["v"], r["R_div"])
        assert out["dpmin_status"][i] == "ok"
        # D* lies in (dpmin_lo, dpmin]: the reported distance succeeds, the one below fails
        assert out["dpmin_lo_m"][i] < d_star <= out["dpmin_m"][i] + 1e-9
        assert out["dpmin_m"][i] - out["dpmin_lo_m"][i] <= tol + 1e-9
        assert bool(out["success"][i])
        # Theorem 2 from the measured theta, tau_e, tau_f of the run at dpmin: eq. (20) is an
        # upper bound on the pulsed model's D*, conservative by at most ||v_d|| tau_f
        th2 = out["dpmin_theorem2_m"][i]
        assert th2 == pytest.approx(r["R_div"] / math.tan(r["theta"])
                                    * (1 + r["tau_f"] / r["tau_e"]), rel=1e-12)
        assert 0.0 <= th2 - d_star <= r["v"] * r["tau_f"] + 1e-9
    # K-section: K points per round; rounds fixed by the settings
    assert np.all(out["dpmin_evaluations"] <= candidates * (1 + n_rounds(settings)))


def test_search_results_independent_of_neighbours_and_chunk():
    settings = DpminSettings(lo=20.0, hi=1500.0, candidates=4, tol=2.0)
    kind = PulsedKind()
    a = dpmin_search(kind, _Cfg(), ROWS, list(range(5)), 0, settings, chunk_size=4, lanes=2)
    b = dpmin_search(kind, _Cfg(), ROWS[2:3], [2], 0, settings, chunk_size=12, lanes=2)
    assert a["dpmin_m"][2] == b["dpmin_m"][0] and a["dpmin_lo_m"][2] == b["dpmin_lo_m"][0]


def test_out_of_bracket_is_flagged_not_guessed():
    kind = PulsedKind()
    rows = [dict(ROWS[0]), dict(ROWS[0])]
    d_star = exact_dpmin(0.17, 4.0, 4.8, 1.0, 30.0)
    lo_high = DpminSettings(lo=d_star + 10, hi=d_star + 100, candidates=3, tol=5.0)
    out = dpmin_search(kind, _Cfg(), rows, [0, 1], 0, lo_high, 4, lanes=2)
    assert list(out["dpmin_status"]) == ["below_lo", "below_lo"]
    assert out["dpmin_m"][0] == lo_high.lo
    hi_low = DpminSettings(lo=10.0, hi=d_star - 10, candidates=3, tol=5.0)
    out = dpmin_search(kind, _Cfg(), rows, [0, 1], 0, hi_low, 4, lanes=2)
    assert out["dpmin_status"][0] == "above_hi" and math.isnan(out["dpmin_m"][0])
    assert math.isnan(out["dpmin_theorem2_m"][0])


def test_bracket_update_takes_the_last_failure():
    """D_p,min means 'herding from beyond it succeeds': a lucky success below a failure does
    not count."""
    c = np.array([10.0, 20.0, 30.0, 40.0, 50.0])
    assert _update(c, np.array([False, True, False, True, True]), 0.0, 60.0) == (30.0, 40.0, 3)
    assert _update(c, np.array([True] * 5), 0.0, 60.0) == (0.0, 10.0, 0)
    assert _update(c, np.array([True, True, True, True, False]), 0.0, 60.0) == (50.0, 60.0, -1)


def test_theorem2_eq20_and_degenerate_measurements():
    assert theorem2(30.0, math.pi / 4, 4.0, 4.0) == pytest.approx(60.0)
    assert theorem2(30.0, math.pi / 2, 4.0, 0.0) == pytest.approx(0.0, abs=1e-12)
    for bad in [(30.0, float("nan"), 4.0, 4.0), (30.0, 0.0, 4.0, 1.0), (30.0, 0.2, 0.0, 1.0),
                (30.0, -0.1, 4.0, 1.0)]:
        assert math.isnan(theorem2(*bad))


def _full_rounds(kind, cfg, rows, ids, settings, chunk_size, lanes):
    """The search run the long way: every candidate of every round, all scenarios' rounds in
    lock step (the reference the top-down search must match bit for bit)."""
    from jaxflock.sweep.batch import evaluate

    K, S = settings.candidates, len(rows)
    f, s = np.full(S, np.nan), np.full(S, np.nan)
    status, best = ["ok"] * S, [None] * S

    def run(cands, which):
        inputs = [kind.build(dict(rows[i], start_distance=float(d)), cfg)
                  for i, c in zip(which, cands) for d in c]
        rid = [ids[i] for i, c in zip(which, cands) for _ in c]
        r = evaluate(kind, cfg, inputs, rid, 0, chunk_size, lanes=lanes)
        return {k: v.reshape(len(which), K) for k, v in r.items()}

    bracket = np.linspace(settings.lo, settings.hi, K)
    res = run([bracket] * S, list(range(S)))
    for i in range(S):
        fail = np.flatnonzero(~res["success"][i].astype(bool))
        if len(fail) == 0:
            status[i], s[i], best[i] = "below_lo", settings.lo, {k: v[i, 0] for k, v in res.items()}
        elif fail[-1] == K - 1:
            status[i], f[i] = "above_hi", settings.hi
        else:
            j = fail[-1]
            f[i], s[i], best[i] = bracket[j], bracket[j + 1], {k: v[i, j + 1] for k, v in res.items()}
    for _ in range(n_rounds(settings)):
        active = [i for i in range(S) if status[i] == "ok" and s[i] - f[i] > settings.tol]
        if not active:
            break
        cands = [f[i] + (s[i] - f[i]) * np.arange(1, K + 1) / (K + 1) for i in active]
        res = run(cands, active)
        for a, i in enumerate(active):
            f[i], s[i], j = _update(cands[a], res["success"][a].astype(bool), f[i], s[i])
            if j >= 0:
                best[i] = {k: v[a, j] for k, v in res.items()}
    return f, s, status, best


def _assert_same_search(out, ref):
    f, s, status, best = ref
    np.testing.assert_array_equal(out["dpmin_lo_m"], f)
    np.testing.assert_array_equal(out["dpmin_m"], s)
    assert list(out["dpmin_status"]) == status
    for i, b in enumerate(best):
        for k in ("theta_rad", "tau_e_s", "tau_f_s", "lateral_m"):
            got = out[k][i]
            assert (np.isnan(got) if b is None else got == float(b[k])), (i, k)


class PulsedArithmeticKind(PulsedKind):
    """PulsedKind with tan(theta) taken on the host: only +, *, floor and min on the device,
    which round alike in every vmap width (XLA:CPU's vector tan and its scalar tan differ in
    the last bit, so the vmap width of a program computing tan can show in its results)."""

    name = "pulsed-eq19-arithmetic"

    def build(self, row, cfg):
        return dict(super().build(row, cfg), tan=np.float64(math.tan(row["theta"])))

    def run(self, key, x, cfg):
        T = x["start_distance"] / x["v"]
        P = x["tau_e"] + x["tau_f"]
        k = jnp.floor(T / P)
        engaged = k * x["tau_e"] + jnp.minimum(T - k * P, x["tau_e"])
        lateral = x["v"] * x["tan"] * engaged
        return dict(success=lateral >= x["R_div"], theta_rad=x["theta"], tau_e_s=x["tau_e"],
                    tau_f_s=x["tau_f"], lateral_m=lateral)


ROWS_MIXED = ROWS + [dict(ROWS[0], R_div=1e4), dict(ROWS[1], R_div=1e-3)]  # above_hi, below_lo


@pytest.mark.parametrize("chunk_size, lanes, depth", [(8, 4, 2), (3, 1, 1), (2, 2, 3), (12, 4, 1),
                                                      (1, 1, 2), (4, 4, 1)])
def test_top_down_search_matches_every_candidate_run(chunk_size, lanes, depth):
    """Candidates run from the top down and those below a known failure are skipped; rounds of
    different scenarios overlap. The answer is that of running every candidate of every round,
    bit for bit, whatever the chunk size, lanes or chunks in flight, with fewer rollouts."""
    settings = DpminSettings(lo=20.0, hi=1500.0, candidates=5, tol=1.0)
    kind, ids = PulsedArithmeticKind(), list(range(len(ROWS_MIXED)))
    ref = _full_rounds(kind, _Cfg(), ROWS_MIXED, ids, settings, 8, 4)
    out = dpmin_search(kind, _Cfg(), ROWS_MIXED, ids, 0, settings, chunk_size=chunk_size,
                       lanes=lanes, depth=depth)
    _assert_same_search(out, ref)
    assert list(out["dpmin_status"][-2:]) == ["above_hi", "below_lo"]
    full = 5 * (1 + n_rounds(settings))
    assert np.all(out["dpmin_evaluations"] <= full)
    if chunk_size == 1 and depth == 1:  # strictly one at a time: nothing below a failure runs
        assert out["dpmin_evaluations"][:5].sum() < 5 * full
        assert out["dpmin_evaluations"][5] == 1  # above_hi: the top candidate failed


def test_lanes_and_chunk_do_not_change_a_rollout():
    """One rollout's numbers whatever the lanes (one included) and the chunk around it."""
    from jaxflock.sweep.batch import evaluate

    kind = PulsedArithmeticKind()
    inputs = [kind.build(dict(ROWS[1], start_distance=float(d)), _Cfg())
              for d in np.linspace(20, 1500, 13)]
    ref = evaluate(kind, _Cfg(), inputs, [1] * 13, 0, 8, lanes=4)
    for lanes, chunk in [(1, 3), (1, 8), (2, 4), (3, 6), (4, 12)]:
        got = evaluate(kind, _Cfg(), inputs, [1] * 13, 0, chunk, lanes=lanes)
        for k in ref:
            np.testing.assert_array_equal(got[k], ref[k], err_msg=f"{k} lanes={lanes} "
                                          f"chunk={chunk}")


def test_a_flock_that_starts_in_pieces_is_flagged_not_searched():
    """A line of 5 birds 40 m apart (R_com = 15 m, hardly relaxed) is fragmented at t = 0: every
    run would count as fragmented, so the search reports start_fragmented with no rollout
    (not above_hi, which would read as a herding result); the presets' own flock is one group."""
    import json
    import subprocess
    import sys

    from jaxflock import presets
    from jaxflock.sweep.dpmin import start_fragmented
    from jaxflock.sweep.herding_kind import HerdingKind

    r = subprocess.run([sys.executable, "-m", "jaxflock", "dpmin", "--preset", "paper-fig17",
                        "--set", "n=5", "--set", "shape=linear", "--set", "spacing=40",
                        "--set", "relax_t=1", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr[-2000:]
    out = json.loads(r.stdout)
    assert out["dpmin_status"] == "start_fragmented" and out["evaluations"] == 0
    assert out["dpmin_m"] is None and "several groups" in r.stderr
    kind = HerdingKind()
    row = dict(preset="paper-fig17", n=5, seed=0)
    cfg = kind.make_config({"t_max": 1.0}, 8)
    assert not start_fragmented(kind, cfg, row)
    assert start_fragmented(kind, cfg, dict(row, shape="linear", spacing=40.0, relax_t=1.0))
