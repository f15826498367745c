"""Hostile input (issue 15): one test per row of the issue's tables.

Fits that cannot answer say so; every bad value is one line and exit 2 before any work; what
cannot run is refused from an estimate; a sweep folder has one writer; a damaged part is set
aside and recomputed; one top-level error path. All in-process and rejected before any compile
unless the row needs a run.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from jaxflock import cli, validate
from jaxflock.identify.step_response import fit_step_response
from jaxflock.identify.synthetic import EGRET, egret_cg_track
from jaxflock.identify.tracks import PointTrack, birds_to_frame, point_to_frame
from jaxflock.params import FlockParams, ParameterError


from cli_helpers import refused, run, tree_hash  # noqa: E402,F401


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("hostile")
    t, x = egret_cg_track()
    point_to_frame(t, x).to_csv(d / "egret.csv", index=False)
    point_to_frame(t + 1.7e9, x).to_csv(d / "epoch.csv", index=False)
    tc = np.arange(100) * 0.1
    xc = np.column_stack([300 + 3 * tc, -2 * tc, 0 * tc])
    point_to_frame(tc, xc).to_csv(d / "const.csv", index=False)
    xn = xc + np.random.default_rng(0).normal(0, 0.1, xc.shape)
    point_to_frame(tc, xn).to_csv(d / "const_noisy.csv", index=False)
    rng = np.random.default_rng(1)
    tb = np.arange(60) * 0.1
    xb = rng.normal(0, 3, (1, 4, 3)) + tb[:, None, None] * np.array([1.0, 0.5, 0.0])
    birds_to_frame(tb, xb).to_csv(d / "tracks.csv", index=False)
    (d / "file.txt").write_text("a file\n")
    (d / "binary.toml").write_bytes(bytes(range(256)))
    (d / "latin1.toml").write_bytes(b"k_p = 1.0 # \xe9\xff\n")
    (d / "folder").mkdir()
    (d / "smoke.toml").write_text('[sweep]\nrepeats = 2\n[base]\npreset = "paper-fig18"\n'
                                  '[config]\nt_max = 50.0\n')
    (d / "flock.toml").write_text('[sweep]\nkind = "flock"\nchunk_size = 4\n[config]\n'
                                  't = 0.5\n[grid]\nn = [2, 3]\n')
    return d


# ---------------------------------------------------------------- silently wrong science
def test_step_response_epoch_seconds_gives_the_same_fit():
    t, x = egret_cg_track()
    a = fit_step_response(PointTrack(t, x), 15.0)
    for offset in (1e6, 1.7e9):
        b = fit_step_response(PointTrack(t + offset, x), 15.0)
        assert b.identifiable
        assert b.k_g == pytest.approx(a.k_g, rel=1e-6) == pytest.approx(math.log(2), rel=1e-6)
        np.testing.assert_allclose(b.v_d, EGRET["v_d"], atol=1e-5)
        assert b.t_engage == pytest.approx(offset + EGRET["t_engage"], abs=1e-5)


def test_step_response_epoch_csv_cli(files):
    rc, out, _ = run(["fit", "step-response", files / "epoch.csv", "--pursuer-distance", "15",
                      "--json"])
    r = json.loads(out)
    assert rc == 0 and r["k_g"] == pytest.approx(math.log(2), rel=1e-4)
    np.testing.assert_allclose(r["v_d"], EGRET["v_d"], atol=1e-3)


@pytest.mark.parametrize("name", ["const.csv", "const_noisy.csv"])
def test_step_response_without_a_step_is_not_identifiable(files, name):
    refused(["fit", "step-response", files / name], "not identifiable")
    rc, out, err = run(["fit", "step-response", files / name, "--json"])
    r = json.loads(out)
    assert rc == 0 and r["identifiable"] is False and r["k_g"] is None and r["v_d"] is None
    assert "not identifiable" in r["reason"] and r["stderr"]["k_g"] is None


def test_step_response_noisy_step_stays_identifiable():
    t, x = egret_cg_track(noise=0.05, seed=2)
    r = fit_step_response(PointTrack(t, x), 15.0)
    assert r.identifiable and r.step_sigmas > 5 and r.rms_line_residual_m > 3 * r.rms_residual_m


def test_step_response_singular_standard_errors_are_null():
    from jaxflock.identify.step_response import singular_parameters

    J = np.array([[1.0, 2.0, 0.0], [2.0, 4.0, 0.0], [0.0, 0.0, 1.0], [1.0, 2.0, 3.0]])
    # columns 0 and 1 are proportional: their errors are undefined, column 2 is fine
    assert singular_parameters(J).tolist() == [True, True, False]


def test_lstsq_constant_velocity_gives_null_k_g_not_a_confident_zero():
    """Birds out of each other's range at one constant velocity: the k_g column (-v) is
    collinear with the constant b columns, so k_g and v_d are not identified."""
    from jaxflock.identify.lstsq import fit_lstsq_arrays

    t = np.arange(50) * 0.1
    x = np.array([[0, 0, 0], [50, 0, 0], [0, 50, 0]], float)[None] + \
        t[:, None, None] * np.array([1.0, 0.5, 0.0])
    r = fit_lstsq_arrays(x, 0.1)
    assert r.k_g is None and r.v_d is None
    assert r.stderr["k_g"] is None and r.stderr["v_d"] is None
    assert any("singular covariance" in m for m in r.messages)


@pytest.mark.parametrize("segment", ["1", "2"])
def test_gradient_refuses_too_short_segments(files, segment):
    refused(["fit", "gradient", files / "tracks.csv", "--segment", segment], "--segment",
            ">= 3")


def test_gradient_flags_roundoff_loss_and_nulls_singular_errors(files, monkeypatch):
    """The flag and the nulls, on a fit result at round-off (the fit itself is stubbed: the
    CLI logic is what is tested; the real fit runs in test_fit_cli)."""
    import jax.numpy as jnp

    from jaxflock.identify import gradient as G

    def fake_fit(phi0, data, cfg):
        H = np.eye(7)
        H[0, 0] = H[1, 1] = 0.0  # k_s, k_a unconstrained
        return G.FitResult(phi=jnp.asarray(phi0), loss=jnp.asarray(1e-30),
                           loss_curve=jnp.zeros(cfg.steps), stderr=jnp.full(7, 1e-9),
                           cov_phi=jnp.zeros((7, 7)), n_resid=jnp.asarray(100.0),
                           fisher=jnp.asarray(H))

    monkeypatch.setattr(G, "fit_jit", fake_fit)
    rc, out, err = run(["fit", "gradient", files / "tracks.csv", "--steps", "3", "--json"])
    r = json.loads(out)
    assert rc == 0 and r["loss_at_roundoff"] is True and "round-off" in err
    assert r["stderr"]["k_g"] is None and r["stderr"]["k_s"] is None

    def fake_fit2(phi0, data, cfg):
        res = fake_fit(phi0, data, cfg)
        return res.replace(loss=jnp.asarray(0.01))

    monkeypatch.setattr(G, "fit_jit", fake_fit2)
    rc, out, err = run(["fit", "gradient", files / "tracks.csv", "--steps", "3", "--json"])
    r = json.loads(out)
    assert rc == 0 and r["loss_at_roundoff"] is False
    assert r["stderr"]["k_s"] is None and r["stderr"]["k_a"] is None
    assert r["stderr"]["k_g"] == pytest.approx(1e-9) and "singular" in err


@pytest.mark.parametrize("argv", [
    ["fit", "synthetic", "--noise", "nan", "--out", "{d}/s"],
    ["fit", "synthetic", "--noise", "-1", "--out", "{d}/s"],
    ["fit", "gradient", "{d}/tracks.csv", "--relax-width", "nan"],
    ["fit", "gradient", "{d}/tracks.csv", "--lr", "inf"],
])
def test_nan_noise_and_relax_width_are_rejected(files, argv):
    argv = [a.format(d=files) for a in argv]
    refused(argv)
    assert not (files / "s").exists()


@pytest.mark.parametrize("argv", [
    ["fit", "step-response", "{d}/egret.csv", "--set", "k_g=1"],
    ["fit", "synthetic", "--out", "{d}/s2", "--set", "bogus=1"],
])
def test_unknown_set_keys_rejected_for_step_response_and_synthetic(files, argv):
    refused([a.format(d=files) for a in argv], "unknown key")
    assert not (files / "s2").exists()


def test_stability_dt_10_does_not_report_converged():
    rc, out, err = run(["stability", "--n", "5", "--dt", "10", "--json"])
    r = json.loads(out)
    assert rc == 0 and r["converged"] is False
    assert r["assumption1"] is False and r["assumption2"] is False and "diverged" in err


# ---------------------------------------------------------------- one line, not a traceback
OUT_COMMANDS = [
    ["simulate", "--preset", "paper-fig18"],
    ["flock", "--t", "1"],
    ["stability", "--n", "3"],
    ["fit", "synthetic", "--kind", "egret"],
    ["fit", "gradient", "{d}/tracks.csv"],
    ["sweep", "{d}/smoke.toml"],
    ["report", "--only", "table1"],
]


@pytest.mark.parametrize("cmd", OUT_COMMANDS, ids=lambda c: " ".join(c[:2]))
@pytest.mark.parametrize("out", ["{d}/file.txt", "{d}/file.txt/sub", "/sys/jaxflock-x",
                                 "/proc/jaxflock-x", ""])
def test_bad_out_paths_are_refused_before_any_run(files, cmd, out, monkeypatch):
    # a run that got past the check would fail loudly here: nothing may be simulated (the
    # commands import herding's functions when they run, so patching the package is enough)
    import jaxflock.herding as H

    for name in ("herd", "herd_jit"):
        monkeypatch.setattr(H, name, lambda *a, **k: pytest.fail("simulated"))
    before = (files / "file.txt").read_text()
    refused([a.format(d=files) for a in cmd] + ["--out", out.format(d=files)], "--out")
    assert (files / "file.txt").read_text() == before


@pytest.mark.parametrize("cmd", [["simulate", "--preset", "paper-fig18", "--config"],
                                 ["sweep", "--out", "{d}/o-bin"]], ids=["config", "spec"])
@pytest.mark.parametrize("name, words", [("binary.toml", "not a text file"),
                                         ("latin1.toml", "not UTF-8"),
                                         ("folder", "is a folder")])
def test_binary_or_folder_config_and_spec_one_line(files, cmd, name, words):
    argv = [a.format(d=files) for a in cmd]
    argv = argv + [files / name] if cmd[0] == "simulate" else ["sweep", files / name] + argv[1:]
    refused(argv, words)
    assert not (files / "o-bin").exists()


def _spec_with(files, name, body):
    p = files / name
    p.write_text(body)
    return p


@pytest.mark.parametrize("argv, words", [
    (["flock", "--dt", "0"], "--dt"),
    (["flock", "--dt", "nan"], "--dt"),
    (["dpmin", "--set", "dt=0"], "dt must be > 0"),
    (["sweep", "{d}/smoke.toml", "--out", "{d}/o-dt", "--set", "config.dt=0"], "dt"),
    (["simulate", "--preset", "paper-fig18", "--set", "dt=0"], "dt must be > 0"),
])
def test_zero_or_nan_dt_one_line(files, argv, words):
    refused([a.format(d=files) for a in argv], words)


def test_spec_with_dt_zero_and_tiny_dt(files):
    p = _spec_with(files, "dt0.toml", '[base]\npreset = "paper-fig18"\n[config]\ndt = 0\n')
    refused(["sweep", p, "--out", files / "o-dt0"], "dt")
    p = _spec_with(files, "dt9.toml", '[base]\npreset = "paper-fig18"\n[config]\ndt = 1e-9\n')
    refused(["sweep", p, "--out", files / "o-dt9"], "steps per scenario", "--no-limits")
    assert not (files / "o-dt0").exists() and not (files / "o-dt9").exists()


def test_simulate_tiny_dt_refused_with_the_estimate():
    last = refused(["simulate", "--preset", "paper-fig18", "--set", "dt=1e-9"],
                   "steps per scenario", "1e+08")
    assert "6.75e+11" in last


def test_sweep_n_eval_zero_means_all_samples(files):
    from jaxflock.sweep.spec import load_spec

    p = _spec_with(files, "neval.toml",
                   '[base]\npreset = "paper-fig18"\n[config]\nn_eval = 0\nt_max = 20.0\n')
    spec = load_spec(p)
    from jaxflock.sweep.engine import KINDS

    cfg = KINDS["herding"].make_config(dict(spec.config), 8)
    assert cfg.policy_config.n_eval is None  # rho at every sample, as simulate --set n_eval=0


@pytest.mark.parametrize("argv", [
    ["simulate", "--preset", "paper-fig18", "--set", "n=100000"],
    ["dpmin", "--set", "n=100000"],
    ["flock", "--n", "100000", "--t", "1"],
])
def test_huge_flocks_refused_with_the_memory_estimate(argv):
    refused(argv, "memory", "available", "--no-limits")


def test_huge_flock_in_a_sweep_refused(files):
    p = _spec_with(files, "bigN.toml", '[sweep]\nbuckets = [100000]\n[base]\n'
                   'preset = "paper-fig18"\nn = 100000\n')
    refused(["sweep", p, "--out", files / "o-big"], "memory")
    assert not (files / "o-big").exists()


def test_second_sweep_on_a_locked_folder_exits_2_naming_the_holder(files):
    from jaxflock.sweep.store import ResultStore

    out = files / "o-lock"
    with ResultStore(str(out), dict(spec_hash="x" * 64)):
        before = tree_hash(out)
        last = refused(["sweep", files / "smoke.toml", "--out", out], "in use",
                       f"pid {os.getpid()}")
        assert tree_hash(out) == before
    # released on close: the folder can be taken again
    with ResultStore(str(out), dict(spec_hash="x" * 64)):
        pass
    assert "wait for it to finish" in last


def test_lock_is_released_when_the_holder_dies(files):
    from jaxflock.sweep.store import FolderLocked, ResultStore

    out = files / "o-dead"
    code = ("import sys, time; from jaxflock.sweep.store import ResultStore; "
            f"s = ResultStore({str(out)!r}, dict(spec_hash='y' * 64)); print('held', flush=True);"
            " time.sleep(60)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "held"
        with pytest.raises(FolderLocked, match=f"pid {proc.pid}"):
            ResultStore(str(out), dict(spec_hash="y" * 64))
    finally:
        proc.kill()
        proc.wait()
    with ResultStore(str(out), dict(spec_hash="y" * 64)):
        pass


@pytest.mark.parametrize("damage", ["truncate", "empty", "garbage"])
def test_damaged_part_is_set_aside_and_counted_as_not_done(tmp_path, damage, capsys):
    from jaxflock.sweep.store import ResultStore

    out = tmp_path / "o"
    with ResultStore(str(out), dict(spec_hash="z" * 64)) as store:
        a = store.write_part(pd.DataFrame(dict(scenario_id=[0, 1], v=[1.0, 2.0])), 8)
        store.write_part(pd.DataFrame(dict(scenario_id=[2, 3], v=[3.0, 4.0])), 8)
    data = open(a, "rb").read()
    with open(a, "wb") as fh:
        fh.write({"truncate": data[: len(data) // 2], "empty": b"",
                  "garbage": b"\x00garbage" * 10}[damage])
    with ResultStore(str(out), dict(spec_hash="z" * 64)) as store:
        assert store.completed_ids() == {2, 3}
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "damaged" in err and "set aside" in err
    kept = [f for f in os.listdir(out / "parts") if f.startswith("damaged-")]
    assert len(kept) == 1 and not os.path.exists(a)  # renamed, not deleted
    assert (out / "parts" / kept[0]).read_bytes() == {"truncate": data[: len(data) // 2],
                                                      "empty": b"",
                                                      "garbage": b"\x00garbage" * 10}[damage]


def test_resume_recomputes_a_damaged_part(files):
    """A real (flock-kind, tiny) sweep: damage a part, resume, the same rows come back."""
    out = files / "o-resume"
    rc, _, err = run(["sweep", files / "flock.toml", "--out", out, "--no-progress"])
    assert rc == 0, err
    first = pd.read_parquet(out / "results.parquet")
    part = sorted((out / "parts").glob("part-*.parquet"))[0]
    part.write_bytes(part.read_bytes()[:20])
    rc, _, err = run(["sweep", files / "flock.toml", "--out", out, "--no-progress"])
    assert rc == 0 and "damaged" in err and "set aside" in err
    again = pd.read_parquet(out / "results.parquet")
    pd.testing.assert_frame_equal(first, again)
    assert len(list((out / "parts").glob("damaged-*"))) == 1


# ---------------------------------------------------------------- refuse what cannot run
def test_billion_row_sweep_refused_without_building_the_table(files, monkeypatch):
    from jaxflock.sweep import spec as S

    monkeypatch.setattr(S, "scenario_table", lambda *a, **k: pytest.fail("table built"))
    for body in ("[sweep]\nrepeats = 1000000000\n",
                 "[random]\nsamples = 1000000000\nk_p = [1.0, 20.0]\n",
                 "[sweep]\nrepeats = 1000\n[grid]\nk_p = [" + ", ".join(
                     str(float(i + 1)) for i in range(1000)) + "]\n[zip]\ntau_e = [" +
                 ", ".join(str(1.0 + i / 1000) for i in range(1000)) + "]\n"):
        p = _spec_with(files, "billion.toml", body)
        refused(["sweep", p, "--out", files / "o-billion"], "1e+09 scenarios", "memory")
    assert not (files / "o-billion").exists()


def test_count_scenarios_matches_the_table():
    from jaxflock.sweep.spec import count_scenarios, parse_spec, scenario_table

    spec = parse_spec({"sweep": {"kind": "flock", "repeats": 3}, "grid": {"n": [2, 3]},
                       "zip": {"k_p": [1.0, 2.0], "k_a": [0.1, 0.2]},
                       "random": {"samples": 2, "k_g": [0.1, 0.3]}, "config": {"t": 0.1}})
    assert count_scenarios(spec) == len(scenario_table(spec)) == 2 * 2 * 2 * 3


def test_flock_tiny_dt_and_dpmin_huge_candidates_refused():
    refused(["flock", "--n", "3", "--t", "10", "--dt", "1e-9"], "1e+10 steps")
    refused(["dpmin", "--candidates", "100000000"], "memory")


@pytest.mark.parametrize("argv", [
    ["simulate", "--preset", "paper-fig17", "--set", "v_d=[1e-6,0,0]"],
    ["dpmin", "--set", "v_d=[0,0,1]"],
])
def test_vanishing_heading_refused(argv):
    refused(argv, "v_d", "horizontal speed")


def test_vanishing_heading_in_a_spec(files):
    p = _spec_with(files, "vd.toml", '[base]\npreset = "paper-fig17"\nv_d = [1e-6, 0.0, 0.0]\n')
    refused(["sweep", p, "--out", files / "o-vd"], "v_d")


def test_limits_can_be_lifted():
    with validate.limits(enforce=False):
        validate.check_run("x", steps=1e12, bytes_=1e18)
    with pytest.raises(ParameterError, match="--no-limits"):
        validate.check_run("x", steps=1e12)


def test_no_limits_flag_reaches_the_command(monkeypatch):
    seen = []
    import jaxflock.commands.theory as T

    monkeypatch.setattr(T, "run", lambda args: seen.append(validate.LIMITS.enforce))
    for argv in (["theory"], ["theory", "--no-limits"], ["--no-limits", "theory"]):
        assert cli.main(argv) == 0
    assert seen == [True, False, False] and validate.LIMITS.enforce is True


# ---------------------------------------------------------------- minor
def test_bogus_scheduler_leaves_manifest_untouched(files):
    from jaxflock.sweep.store import ResultStore

    out = files / "o-sched"
    with ResultStore(str(out), dict(spec_hash="s" * 64)) as store:
        store.write_manifest()
    before = tree_hash(out)
    refused(["sweep", files / "smoke.toml", "--out", out, "--scheduler", "foo"], "--scheduler")
    assert tree_hash(out) == before


def test_folder_given_as_a_file(files):
    refused(["fit", "step-response", files / "folder"], "folder")
    refused(["simulate", "--preset", "paper-fig18", "--config", files / "folder"], "is a folder")


def test_theory_rho_F_zero_is_null():
    rc, out, _ = run(["theory", "--R-div", "30", "--rho-F", "0", "--json"])
    r = json.loads(out)
    assert rc == 0 and r["dpmin_eq18_m"] is None and "unbounded" in r["warnings"][-1]


@pytest.mark.parametrize("value", ['"yes"', "1"])
def test_early_exit_must_be_a_boolean(files, value):
    p = _spec_with(files, "ee.toml", f'[base]\npreset = "paper-fig18"\n[config]\n'
                                     f'early_exit = {value}\n')
    refused(["sweep", p, "--out", files / "o-ee"], "early_exit", "true or false")
    from jaxflock.herding import HerdConfig

    with pytest.raises(ParameterError, match="early_exit"):
        HerdConfig(early_exit="yes")


def test_python_constructors_validate():
    with pytest.raises(ParameterError, match="k_s must be a number"):
        FlockParams.paper(k_s="abc")
    with pytest.raises(ParameterError, match="v_d"):
        FlockParams.paper(v_d=("a", 0, 0))
    p = FlockParams.paper(v_d=[2.0, 0.0, 0.0])
    assert float(p.v_d[0]) == 2.0
    with pytest.raises(ParameterError, match="k_g"):
        FlockParams.paper(k_g=float("nan"))


# ---------------------------------------------------------------- one error path
def test_unexpected_error_is_one_line_exit_1(monkeypatch):
    import jaxflock.commands.theory as T

    def boom(args):
        raise RuntimeError("kaboom\nsecond line")

    monkeypatch.setattr(T, "_run", boom)
    rc, out, err = run(["theory"])
    assert rc == 1 and err.count("\n") == 1 and "Traceback" not in err
    assert "RuntimeError: kaboom second line" in err and "rerun with --debug" in err
    with pytest.raises(RuntimeError, match="kaboom"):
        run(["theory", "--debug"])


def test_known_os_errors_are_exit_2(monkeypatch):
    import jaxflock.commands.theory as T

    def denied(args):
        raise PermissionError(13, "Permission denied", "/x/y")

    monkeypatch.setattr(T, "_run", denied)
    refused(["theory"], "Permission denied: /x/y")


@pytest.mark.parametrize("where", ["under_a_file", "a_folder", "empty"])
@pytest.mark.parametrize("flag", ["--out", "--plot"])
def test_analyse_ratios_bad_out_exits_2_before_the_study(tmp_path, monkeypatch, where, flag):
    from jaxflock.analysis import ratios

    def study(*a, **k):
        raise AssertionError("the study ran before its output path was checked")

    monkeypatch.setattr(ratios, "study", study)
    (tmp_path / "f").write_text("keep")
    bad = {"under_a_file": tmp_path / "f" / "r.json", "a_folder": tmp_path, "empty": ""}[where]
    rc, out, err = run(["analyse", "ratios", "--graphs", "undirected", "--seeds", "1", flag, bad])
    assert rc == 2, err
    assert err.count("\n") == 1 and flag in err, err
    assert (tmp_path / "f").read_text() == "keep"


def test_analyse_ratios_writes_its_json_into_a_new_folder(tmp_path, monkeypatch):
    from jaxflock.analysis import ratios

    body = {"graphs": ["undirected"], "rows": [], "paper": {"x": float("nan")}}
    monkeypatch.setattr(ratios, "study", lambda *a, **k: body)
    monkeypatch.setattr(ratios, "markdown_table", lambda out: "table")
    target = tmp_path / "new" / "r.json"
    rc, out, err = run(["analyse", "ratios", "--out", target])
    assert rc == 0, err
    assert json.loads(target.read_text()) == {"graphs": ["undirected"], "rows": [],
                                              "paper": {"x": None}}
