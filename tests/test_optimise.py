"""Issue 13: the param / mlp policies under the world's filter, the PZ rule, the ES, training
resume after SIGKILL (bit for bit), the eval's interval math and fields."""
from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import time

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import presets
from jaxflock.herding import world
from jaxflock.herding.policies import learned
from jaxflock.optimise import es
from jaxflock.stats import bootstrap_median, wilson

TINY = """
[policy]
name = "param"
[es]
population = 4
generations = 3
sigma = 0.5
lr = 0.2
seed = 3
[scenarios]
n = [2]
flock_seeds = [100]
per_generation = 2
start_distance = [60.0, 70.0]
t_max = 2.0
"""


# ------------------------------------------------------------------------------ interval math
def test_wilson_known_value():
    # 8 successes of 10: the 95 % Wilson score interval is [0.4902, 0.9433] (Wilson 1927;
    # e.g. Brown, Cai & DasGupta 2001)
    lo, hi = wilson(8, 10)
    assert lo == pytest.approx(0.4902, abs=1e-4) and hi == pytest.approx(0.9433, abs=1e-4)
    lo, hi = wilson(0, 10)
    assert lo == 0.0 and hi == pytest.approx(0.2775, abs=1e-4)
    assert wilson(10, 10)[1] == pytest.approx(1.0)


def test_bootstrap_median_brackets_and_ratio():
    a = np.arange(1.0, 21.0)
    lo, hi = bootstrap_median(a, reps=500)
    assert lo <= np.median(a) <= hi and hi - lo < 10
    lo, hi = bootstrap_median(2 * a, a, reps=500)  # paired ratio: exactly 2 every resample
    assert lo == pytest.approx(2.0) and hi == pytest.approx(2.0)


def test_bootstrap_median_matches_a_direct_resampling():
    """bootstrap_median (through analysis.common.bootstrap_ci) against the percentile bootstrap
    written out: default_rng(seed).integers(0, N, (B, N)) resamples, nan-medians, quantiles."""
    import warnings

    rng = np.random.default_rng(7)
    for n, reps, seed, level in ((13, 500, 3, 0.95), (5, 2000, 0, 0.9), (30, 300, 11, 0.99)):
        a, b = rng.normal(100, 30, n), rng.normal(120, 20, n)
        a[rng.random(n) < 0.3] = np.nan
        idx = np.random.default_rng(seed).integers(0, n, (reps, n))
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            m_a, m_b = np.nanmedian(a[idx], axis=1), np.nanmedian(b[idx], axis=1)
        q = [(1 - level) / 2, (1 + level) / 2]
        for got, st in ((bootstrap_median(a, reps=reps, seed=seed, level=level), m_a),
                        (bootstrap_median(a, b, reps=reps, seed=seed, level=level), m_a / m_b)):
            np.testing.assert_allclose(got, np.quantile(st[np.isfinite(st)], q), rtol=1e-12)
    assert all(math.isnan(v) for v in bootstrap_median([np.nan, np.nan]))


# ------------------------------------------------------------------------------------- ES
def test_es_climbs_a_quadratic():
    target = np.array([3.0, -1.0, 0.5, 2.0])
    st = es.init(np.zeros(4))
    for g in range(150):
        eps, pop = es.ask(st, 0, g, 16, 0.3)
        st = es.tell(st, eps, -np.sum((pop - target) ** 2, axis=1), 0.3, 0.1)
    assert np.linalg.norm(st.mean - target) < 0.3


def test_centered_ranks():
    r = es.centered_ranks([5.0, -1.0, 2.0])
    np.testing.assert_array_equal(r, [0.5, -0.5, 0.0])
    # ties: by index (the shipped policy's rule) or shared (their mean rank)
    np.testing.assert_array_equal(es.centered_ranks([1.0, 1.0, 0.0]), [0.0, 0.5, -0.5])
    np.testing.assert_array_equal(es.centered_ranks([1.0, 1.0, 0.0], "average"),
                                  [0.25, 0.25, -0.5])
    with pytest.raises(ValueError):
        es.centered_ranks([1.0], "random")


def test_es_takes_no_step_on_a_tied_generation_with_average_ties():
    st = es.init(np.zeros(3))
    eps, pop = es.ask(st, 0, 0, 8, 0.3)
    tied = np.ones(8)
    np.testing.assert_array_equal(es.tell(st, eps, tied, 0.3, 0.1, ties="average").mean, 0.0)
    # the index rule moves the mean on a tie: the defect "average" removes
    assert np.abs(es.tell(st, eps, tied, 0.3, 0.1).mean).max() > 0.05


# ------------------------------------------------------------------------------------ PZ rule
def test_pz_velocity_and_target():
    R, v, T = 20.0, 3.0, 0.2
    x_p = jnp.asarray([-(R + 1.0), 0.0, 0.0])
    u = jnp.asarray([3.0, 0.0, 0.0])  # straight at the PZ axis
    g = learned.pz_velocity(x_p, u, R, v, T)
    r_hat = -x_p / jnp.linalg.norm(x_p)
    assert float(jnp.dot(g, -r_hat)) >= -1e-12  # no inward component left
    assert float(jnp.linalg.norm(g)) == pytest.approx(3.0)  # speed kept (turned tangential)
    far = jnp.asarray([-(R + learned.PZ_MARGIN + v * T + 0.1), 0.0, 0.0])
    np.testing.assert_array_equal(learned.pz_velocity(far, u, R, v, T), u)
    out = jnp.asarray([-1.0, 0.5, 0.0])  # outward (x_p is on the -x side): unchanged
    np.testing.assert_array_equal(learned.pz_velocity(x_p, out, R, v, T), out)
    t = learned.pz_target(jnp.asarray([3.0, 4.0, 7.0]), R)
    assert float(jnp.hypot(t[0], t[1])) == pytest.approx(R + learned.PZ_MARGIN)
    assert float(t[2]) == 7.0


def _scenario(policy, theta=None, **kw):
    over = dict(n=3, start_distance=60.0, t_max=40.0, stride=0, policy=policy,
                pursuer_along=85.0)  # the pursuer starts beyond the PZ, the flock before it
    over.update(kw)
    if theta is not None:
        over["policy.theta"] = list(theta)
    return presets.build("paper-fig17", over)


@pytest.mark.parametrize("policy", ["param", "mlp"])
def test_policies_keep_out_of_pz_and_the_bounds(policy):
    theta = learned.init_theta(policy, seed=1)
    scen, cfg, info = _scenario(policy, theta)
    x_p0 = np.asarray(scen.x_p0).reshape(-1, 3)[0]
    assert np.hypot(x_p0[0], x_p0[1]) - info["R_PZ"] < 6.0  # starts close to the PZ
    s, _ = world.herd_jit(jax.random.PRNGKey(0), scen, cfg)
    assert float(s["min_pursuer_pz_clearance_m"]) >= 0.0
    assert not bool(s["pursuer_entered_pz"])
    assert float(s["approach_violation_m"]) <= 0.01
    # the act output: one (k, 3) velocity, finite, within v_p_max after the filter's clip
    from jaxflock.herding.policies.base import get

    assert get(policy).make_params(1, None, {"theta": list(theta)})["theta"].shape == \
        (learned.param_dim(policy),)


def test_pz_scenario_is_a_real_test():
    # the same start with ``hold`` (no PZ rule): its straight FLY path crosses the PZ
    scen, cfg, _ = _scenario("hold")
    s, _ = world.herd_jit(jax.random.PRNGKey(0), scen, cfg)
    assert float(s["min_pursuer_pz_clearance_m"]) < 0.0


def test_theta_length_checked():
    from jaxflock.params import ParameterError

    with pytest.raises(ParameterError, match="theta"):
        _scenario("param", [0.0, 1.0])


# ---------------------------------------------------------------------- training and resume
def _spec(tmp_path):
    f = tmp_path / "tiny.toml"
    f.write_text(TINY)
    return f


def test_train_resume_after_sigkill_is_bitwise(tmp_path, monkeypatch):
    from jaxflock.optimise import train as train_mod
    from jaxflock.optimise.train import load_spec, train

    monkeypatch.setattr(train_mod, "_COMPILED", {})  # a fresh cache: the trace counts below
    tr0, h0 = train_mod.TRACE_COUNT["train"], world.TRACE_COUNT["herd"]

    specf = _spec(tmp_path)
    spec = load_spec(specf)
    killed = tmp_path / "killed"
    cmd = [sys.executable, "-m", "jaxflock", "policy", "train", str(specf), "--out", str(killed)]
    env = dict(os.environ, JAX_ENABLE_X64="1")  # as this process (conftest)
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    ck = killed / "ckpt.npz"
    t0 = time.monotonic()
    while time.monotonic() - t0 < 300:  # wait for the first checkpoint, then kill -9
        if ck.is_file() and int(np.load(ck)["gen"]) >= 1:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    if proc.poll() is None:
        os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    z = np.load(ck)
    assert 1 <= int(z["gen"]) <= 3
    killed_at = int(z["gen"])
    # resume in-process, then the uninterrupted reference run (same compiled program)
    r1 = train(spec, killed, progress=False)
    ref = tmp_path / "ref"
    r2 = train(spec, ref, progress=False)
    assert r1["generations"] == r2["generations"] == 3
    a, b = np.load(killed / "ckpt.npz"), np.load(ref / "ckpt.npz")
    for k in ("mean", "m", "v", "best_theta", "best_f", "step", "gen"):
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(a["hist"][:, :5], b["hist"][:, :5])  # all but wall time
    assert json.loads((killed / "policy.json").read_text())["theta"] == \
        json.loads((ref / "policy.json").read_text())["theta"]
    assert (ref / "fitness.png").stat().st_size > 0
    # a resume that stops early and continues gives the same too
    part = tmp_path / "part"
    train(spec, part, progress=False, stop_after=1)
    assert int(np.load(part / "ckpt.npz")["gen"]) == 1
    train(spec, part, progress=False)
    np.testing.assert_array_equal(np.load(part / "ckpt.npz")["mean"], b["mean"])
    del killed_at
    # every generation of the four in-process calls above (3 of them in the reference run) ran
    # the one program, traced once: no retrace per generation or per call
    assert train_mod.TRACE_COUNT["train"] - tr0 == 1
    assert world.TRACE_COUNT["herd"] - h0 == 1
    # es.select = "final": the same ES run, policy.json holds its final mean
    fin = tmp_path / "fin"
    train(dict(spec, es=dict(spec["es"], select="final")), fin, progress=False)
    np.testing.assert_array_equal(np.load(fin / "ckpt.npz")["mean"], b["mean"])
    rec = json.loads((fin / "policy.json").read_text())
    assert rec["select"] == "final" and rec["theta"] == [float(t) for t in b["mean"]]


def test_train_folder_locked_exit_2(tmp_path, capsys):
    """A second ``policy train`` on a folder another run holds exits 2 naming the holder,
    before writing anything; once the holder lets go, the folder is free again."""
    from jaxflock.cli import main
    from jaxflock.sweep.store import lock_folder

    out = tmp_path / "o"
    out.mkdir()
    held = lock_folder(str(out))  # as a running train holds it (a separate open: flock conflicts)
    try:
        rc = main(["policy", "train", str(_spec(tmp_path)), "--out", str(out)])
    finally:
        held.close()
    err = capsys.readouterr().err
    assert rc == 2
    assert "in use by another run" in err and f"pid {os.getpid()}" in err
    assert not (out / "ckpt.npz").exists() and not (out / "spec.json").exists()
    lock_folder(str(out)).close()  # released: a later run may take it


def test_train_rejects_other_spec_in_folder(tmp_path):
    from jaxflock.optimise.train import check_spec, train
    from jaxflock.params import ParameterError

    out = tmp_path / "o"
    out.mkdir()
    np.savez(out / "ckpt.npz", spec_hash=np.asarray("x"))
    spec = check_spec({"es": {"population": 2, "generations": 1}})
    with pytest.raises(ParameterError, match="different spec"):
        train(spec, out, progress=False)
    with pytest.raises(ParameterError, match="population"):
        check_spec({"es": {"population": 3}})
    with pytest.raises(ParameterError, match="unknown key"):
        check_spec({"es": {"popsize": 4}})
    with pytest.raises(ParameterError, match="es.ties"):
        check_spec({"es": {"ties": "random"}})
    with pytest.raises(ParameterError, match="es.select"):
        check_spec({"es": {"select": "last"}})


def test_policy_folder_through_set(tmp_path):
    d = tmp_path / "pol"
    d.mkdir()
    theta = [0.3, -0.2, 0.1, 0.0]
    (d / "policy.json").write_text(json.dumps({"policy": "param", "theta": theta}))
    scen, cfg, _ = presets.build("paper-fig17", dict(n=3, t_max=1.0, policy=str(d)))
    assert cfg.policy == "param"
    np.testing.assert_allclose(np.asarray(scen.policy_params["theta"]), theta)


@pytest.mark.slow
def test_policy_eval_cli_fields(tmp_path):
    """The eval's CONTRACT fields on a tiny problem (n = 3, two seeds, a coarse search)."""
    from jaxflock.cli import main

    d = tmp_path / "pol"
    d.mkdir()
    (d / "policy.json").write_text(json.dumps({"policy": "param", "theta": [0.0] * 4}))
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["policy", "eval", str(d), "--preset", "paper-fig17", "--n", "3", "--seeds",
                   "2", "--seed0", "1000", "--lo", "40", "--hi", "200", "--candidates", "3",
                   "--tol", "40", "--json"])
    assert rc == 0
    r = json.loads(buf.getvalue())
    for k in ("dpmin_m", "dpmin_mwaypoint_m", "dpmin_ratio", "success_rate",
              "success_rate_mwaypoint", "min_pursuer_distance_m", "approach_violation_m",
              "min_pursuer_pz_clearance_m"):
        assert k in r
    assert r["dpmin_ratio"] == pytest.approx(r["dpmin_m"] / r["dpmin_mwaypoint_m"])
    assert 0.0 <= r["success_rate"] <= 1.0
    lo, hi = r["success_rate_ci"]
    assert lo <= r["success_rate"] <= hi
    assert r["approach_violation_m"] <= 0.01 and r["min_pursuer_pz_clearance_m"] >= 0.0
    assert math.isfinite(r["min_pursuer_distance_m"])
    # reference checks that can fail: m-waypoint's per-seed D_p,min is what the project's search
    # (sweep.dpmin.dpmin_search) gives on rows and a config built here from the documented
    # inputs -- preset, n = 3, the seed; t_max = ceil((hi + 2 R_div) / |v_d| * 1.5) =
    # ceil((200 + 60) / 1 * 1.5) = 390 s; herding key fold_in(PRNGKey(0), seed) -- and the world
    # itself (world.herd_jit, no batch engine) succeeds from it and fails from D - tol (these
    # settings leave the search's last bracket [D - 40, D]). Not ``jaxflock dpmin --seed S``:
    # its herding key is fold_in(PRNGKey(S), 0), and m-waypoint's run depends on the key (seed
    # 1001 at 120 m fails under the eval's key, succeeds under dpmin's).
    from types import SimpleNamespace

    from jaxflock.sweep.dpmin import dpmin_search
    from jaxflock.sweep.herding_kind import DEFAULT_V_D
    from jaxflock.sweep.registry import KINDS

    kind = KINDS["herding"]
    seeds = [1000, 1001]
    rows = [kind.resolve_row({"preset": "paper-fig17", "n": 3, "seed": s}) for s in seeds]
    v_d = rows[0].get("v_d", DEFAULT_V_D)
    assert kind.R_div(rows[0]) == 30.0 and math.hypot(float(v_d[0]), float(v_d[1])) == 1.0
    cfg = kind.make_config({"policy": "mwaypoint", "t_max": 390.0}, 3)
    ref = dpmin_search(kind, cfg, rows, seeds, 0,
                       SimpleNamespace(lo=40.0, hi=200.0, candidates=3, tol=40.0), 4, lanes=4)
    assert r["dpmin_mwaypoint_per_seed_m"] == [float(x) for x in ref["dpmin_m"]]
    assert r["dpmin_mwaypoint_status"] == ["ok", "ok"]
    for s, row, D in zip(seeds, rows, r["dpmin_mwaypoint_per_seed_m"]):
        key = jax.random.fold_in(jax.random.PRNGKey(0), s)
        for d, want in ((D, True), (D - 40.0, False)):
            summ, _ = world.herd_jit(key, kind.build(dict(row, start_distance=d), cfg), cfg)
            assert bool(summ["success"]) is want, (s, d)


def test_policy_eval_bad_folder_exit_2(tmp_path, capsys):
    from jaxflock.cli import main

    rc = main(["policy", "eval", str(tmp_path), "--preset", "paper-fig17"])
    assert rc == 2
    assert "not a trained policy folder" in capsys.readouterr().err


class _Stop(Exception):
    pass


def test_policy_eval_sets_reach_the_config(tmp_path, monkeypatch, capsys):
    """``--set`` HerdConfig keys (response, dt, n_pursuers, graph, m) reach the eval's config
    for both policies, scenario keys its rows; keys the eval fixes itself exit 2 naming them."""
    import jaxflock.sweep.dpmin as dpmin_mod
    from jaxflock.cli import main

    seen = []

    def fake_search(kind, cfg, rows, *a, **kw):
        seen.append((cfg, rows))
        if len(seen) == 2:
            raise _Stop
        return {"dpmin_m": np.full(len(rows), 50.0)}

    monkeypatch.setattr(dpmin_mod, "dpmin_search", fake_search)
    d = tmp_path / "pol"
    d.mkdir()
    (d / "policy.json").write_text(json.dumps({"policy": "param", "theta": [0.0] * 4}))
    from jaxflock.commands._shared import parse_sets
    from jaxflock.optimise.evaluate import evaluate_policy

    rec = {"policy": "param", "theta": [0.0] * 4}
    with pytest.raises(_Stop):
        evaluate_policy(rec, "paper-fig17", 3, 2, 1000, sets=parse_sets(
            ["response=delayed", "dt=0.1", "m=3", "graph=knn:4", "v_d=[0.0, 4.0]"]))
    assert [c.policy for c, _ in seen] == ["param", "mwaypoint"]
    for cfg, rows in seen:
        assert (cfg.response, cfg.dt, cfg.graph) == ("delayed", 0.1, "knn:4")
        # m is m-waypoint's own (its MWaypointConfig): it reaches m-waypoint's config
        assert cfg.policy_config.m == 3 if cfg.policy == "mwaypoint" else cfg.policy_config is None
        assert all(list(r["v_d"]) == [0.0, 4.0] for r in rows)  # a scenario key: the rows
    seen.clear()
    with pytest.raises(_Stop):
        evaluate_policy(rec, "paper-fig17", 3, 2, 1000, sets={"n_pursuers": 2})
    assert [c.n_pursuers for c, _ in seen] == [2, 2]
    capsys.readouterr()
    for bad in ("seed=3", "t_max=30", "policy=hold", "start_distance=50", "policy.theta=1"):
        rc = main(["policy", "eval", str(d), "--set", bad])
        assert rc == 2
        assert f"--set {bad.split('=')[0]} is not allowed" in capsys.readouterr().err


def test_policy_eval_when_the_policy_never_succeeds(monkeypatch):
    """A policy whose every search is above --hi: D_p,min is +inf (ranked above every measured
    one, as analysis.policies ranks it), not a crash and not a median of the others; the
    constraint figures come from its runs at m-waypoint's D_p,min. m-waypoint above --hi on
    most seeds is a ParameterError (raise --hi)."""
    import jaxflock.sweep.batch as batch_mod
    import jaxflock.sweep.dpmin as dpmin_mod
    from jaxflock.optimise.evaluate import evaluate_policy
    from jaxflock.params import ParameterError

    S = 3
    mw_status = {"value": ["ok"] * S}

    def fake_search(kind, cfg, rows, *a, **kw):
        if cfg.policy == "mwaypoint":
            st = np.asarray(mw_status["value"])
            return dict(dpmin_m=np.where(st == "ok", 100.0, np.nan), dpmin_status=st,
                        min_pursuer_distance_m=np.full(S, 5.2),
                        approach_violation_m=np.zeros(S),
                        min_pursuer_pz_clearance_m=np.full(S, 3.0), theta_rad=np.full(S, 0.2))
        # never succeeds: no run at D_p,min, so no metric columns
        return dict(dpmin_m=np.full(S, np.nan), dpmin_status=np.asarray(["above_hi"] * S))

    def fake_eval(kind, cfg, inputs, *a, **kw):
        return dict(success=np.zeros(len(inputs), bool), fragmented=np.zeros(len(inputs), bool),
                    min_pursuer_distance_m=np.full(len(inputs), 6.0),
                    approach_violation_m=np.zeros(len(inputs)),
                    min_pursuer_pz_clearance_m=np.full(len(inputs), 1.5))

    monkeypatch.setattr(dpmin_mod, "dpmin_search", fake_search)
    monkeypatch.setattr(batch_mod, "evaluate", fake_eval)
    rec = {"policy": "param", "theta": [0.0] * 4}
    r = evaluate_policy(rec, "paper-fig17", 3, S, 1000)
    assert r["dpmin_m"] == np.inf and r["dpmin_above_hi"] == S and r["dpmin_ratio"] == np.inf
    assert r["dpmin_mwaypoint_m"] == 100.0
    assert r["min_pursuer_distance_m"] == 6.0 and r["min_pursuer_pz_clearance_m"] == 1.5
    assert r["success_rate"] == 0.0
    mw_status["value"] = ["above_hi", "above_hi", "ok"]
    with pytest.raises(ParameterError, match="raise --hi"):
        evaluate_policy(rec, "paper-fig17", 3, S, 1000)


# ------------------------------------------------------- CMA-ES and the wide training distribution
WIDE = TINY.replace("seed = 3\n", "seed = 3\nmethod = \"cma\"\n").replace(
    "population = 4", "population = 5").replace("per_generation = 2", """per_generation = 4
generators = ["hex", "line"]
responses = ["paper", "escape+stress"]
obs_sigma = [0.0, 0.5]
belief_spread = 0.2
random_heading = true""")


def test_cma_resume_replays_to_the_same_state(tmp_path):
    """es.method = "cma" (the ``cma`` package) on the wide distribution (two generators, eq. 5
    and escape+stress, tracker noise, belief errors, random headings): stopped after one
    generation and resumed, it ends where the uninterrupted run ends, bit for bit."""
    from jaxflock.optimise.train import check_spec, train
    import tomllib

    spec = check_spec(tomllib.loads(WIDE))
    ref, part = tmp_path / "ref", tmp_path / "part"
    r = train(spec, ref, progress=False)
    assert r["generations"] == 3
    train(spec, part, progress=False, stop_after=1)
    assert int(np.load(part / "ckpt.npz")["gen"]) == 1
    train(spec, part, progress=False)
    a, b = np.load(part / "ckpt.npz"), np.load(ref / "ckpt.npz")
    for k in ("mean", "best_theta", "best_f", "gen", "cma_told"):
        np.testing.assert_array_equal(a[k], b[k])
    np.testing.assert_array_equal(a["hist"][:, :5], b["hist"][:, :5])
    assert b["cma_told"].shape == (3, 5)
    assert not np.array_equal(b["mean"], np.zeros(4))  # it moved


def test_wide_distribution_draws_what_it_says():
    """Each program (graph x response) gets its share of scenarios; the draws set the tracker
    noise and the belief per scenario; a plain spec keeps its one program."""
    import tomllib

    from jaxflock.optimise.train import _Problem, check_spec

    spec = check_spec(tomllib.loads(WIDE))
    prob = _Problem(spec)
    assert [(c.graph, c.response) for c, _, _ in prob.programs] == [
        ("undirected", "paper"), ("undirected", "escape+stress")]
    draws = prob.scenarios(3, 0, 4, spec["scenarios"])
    assert [len(l0) for _, _, l0 in draws] == [2, 2]
    sig = np.concatenate([np.asarray(b.obs.sigma) for _, b, _ in draws])
    assert np.all((sig >= 0) & (sig <= 0.5)) and np.ptp(sig) > 0
    kp = np.concatenate([np.asarray(b.belief.k_p) for _, b, _ in draws])
    assert np.ptp(kp) > 0
    heads = {tuple(np.round(np.asarray(sc.flock.v_d), 6)) for sc in prob.programs[0][2]}
    assert len(heads) == 2  # hex and line bases, each with its own heading
    plain = _Problem(check_spec(tomllib.loads(TINY)))
    assert len(plain.programs) == 1 and plain.programs[0][0].response == "paper"
    from jaxflock.errors import ParameterError

    with pytest.raises(ParameterError, match="multiple"):
        check_spec(tomllib.loads(WIDE.replace("per_generation = 4", "per_generation = 3")))
    with pytest.raises(ParameterError, match="generators"):
        check_spec(tomllib.loads(WIDE.replace('"hex", "line"', '"hexx"')))
