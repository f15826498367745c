"""Hostile input: no silent wrong answer, no overwritten work, every size refused
up front, strict values, one line (exit 2) naming the file or key at fault.

Grouped as the harms are: wrong answers (a trained policy's folder named like a registered
policy, a time step the explicit step cannot take, another spec's sweep parts, coincident
birds), overwritten work (training folders, a run's files, synthetic tracks), sizes, non-finite
values, bad input that used to be an unexpected error, and the outcomes that were unclear.
Everything runs in-process and is refused before any compile unless the test needs a run.
"""
from __future__ import annotations

import contextlib
import glob
import io
import json
import os
import shutil

import numpy as np
import pandas as pd
import pytest

from jaxflock import validate
from jaxflock.params import ParameterError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
SHIPPED = os.path.join(ROOT, "policies", "param-fig17")


from cli_helpers import refused, run, tree_hash  # noqa: E402,F401


def smoke_spec(d, name="smoke.toml", extra=""):
    path = d / name
    path.write_text('[sweep]\nrepeats = 2\n[base]\npreset = "paper-fig18"\n'
                    '[config]\nt_max = 50.0\n' + extra)
    return path


# ============================================================== 1. a policy folder's name
@pytest.fixture
def param_folder(tmp_path, monkeypatch):
    """A trained policy copied to ./param (the name of the registered policy)."""
    shutil.copytree(SHIPPED, tmp_path / "param")
    monkeypatch.chdir(tmp_path)
    return tmp_path


@pytest.mark.parametrize("argv", [
    ["simulate", "--preset", "paper-fig18", "--policy", "param"],
    ["simulate", "--preset", "paper-fig18", "--set", "policy=param"],
    ["dpmin", "--preset", "paper-fig18", "--set", "policy=param"],
    ["analyse", "behaviour", "param", "--start", "100"],
])
def test_policy_folder_named_like_a_registered_policy_is_ambiguous(param_folder, argv):
    refused(argv, "ambiguous", "./param")


def test_policy_folder_named_like_a_registered_policy_in_a_sweep(param_folder):
    spec = smoke_spec(param_folder, extra='policy = "param"\n')
    refused(["sweep", spec, "--out", param_folder / "o"], "ambiguous")
    assert not (param_folder / "o").exists()


def test_policy_folder_path_is_recorded_with_its_theta_digest(param_folder):
    from jaxflock import presets
    from jaxflock.herding.policies.store import load, theta_digest

    theta = load("param")["theta"]
    _, cfg, info = presets.build("paper-fig18", {"policy": "./param", "stride": 0})
    assert cfg.policy == "param"
    assert info["policy_folder"] == str(param_folder / "param")
    assert info["policy_theta_sha256"] == theta_digest(theta)
    assert info["policy_theta_sha256"] != theta_digest(np.zeros(4))
    _, _, plain = presets.build("paper-fig18", {"stride": 0})
    assert "policy_folder" not in plain


def test_sweep_manifest_records_the_policy_folder(param_folder):
    from jaxflock.sweep import engine

    spec = smoke_spec(param_folder, extra='policy = "./param"\n')
    rec = engine._policy_record(str(spec))
    assert rec["policy_folder"] == str(param_folder / "param")
    assert len(rec["policy_theta_sha256"]) == 64


# ============================================================== 2. the time step
@pytest.mark.parametrize("argv, words", [
    (["flock", "--n", "16", "--t", "200", "--dt", "0.3"], ["dt = 0.3", "stable step"]),
    (["flock", "--set", "k_g=100"], ["stable step"]),
    (["simulate", "--preset", "paper-fig18", "--set", "k_g=45"], ["stable step", "rk4"]),
    (["dpmin", "--preset", "paper-fig17", "--set", "k_a=5"], ["stable step"]),
    (["policy", "eval", SHIPPED, "--set", "dt=0.5"], ["stable step"]),
    (["analyse", "behaviour", "hold", "--start", "100", "--set", "k_g=45"], ["stable step"]),
])
def test_time_step_above_the_stability_limit_is_refused(argv, words):
    refused(argv, *words, "--no-limits")


def test_stability_limit_matches_the_blow_up():
    """The bound's limit for 16 Table I birds lies between a step that runs and one that
    blows up (measured: 0.29 s relative speeds stay below 0.5 m/s, 0.3 s reach 86 m/s)."""
    dt_max, _ = validate.step_limit(n=16, k_s=0.02, k_a=0.4, k_g=0.2, R_safe=5.0, R_com=15.0)
    assert 0.29 < dt_max < 0.3


def test_blown_up_integration_is_a_numerical_failure_not_fragmentation():
    rc, out, err = run(["--no-limits", "flock", "--n", "16", "--t", "200", "--dt", "0.3",
                        "--json"])
    assert rc == 2 and out == "" and "numerical failure" in err and "fragment" not in err


def test_non_finite_or_exploding_state_is_flagged():
    with pytest.raises(validate.NumericalFailure):
        validate.check_finite_state("x", np.array([1.0, np.nan]))
    with pytest.raises(validate.NumericalFailure):
        validate.check_finite_state("x", radius=1e308)
    v = np.zeros((2, 3, 3))
    v[1, 0, 0] = 500.0
    with pytest.raises(validate.NumericalFailure):
        validate.check_finite_state("x", v=v, v_d=[1.0, 0, 0])
    validate.check_finite_state("x", np.ones(3), radius=10.0, v=np.ones((2, 3, 3)))


def test_sweep_spec_with_a_stiff_row_is_refused_before_the_folder(tmp_path):
    spec = tmp_path / "stiff.toml"
    spec.write_text('[sweep]\nrepeats = 1\n[base]\npreset = "paper-fig18"\n[grid]\n'
                    'k_g = [0.2, 45.0]\n')
    refused(["sweep", spec, "--out", tmp_path / "o"], "stable step", "k_g=45.0")
    assert not (tmp_path / "o").exists()
    flock = tmp_path / "flock.toml"
    flock.write_text('[sweep]\nkind = "flock"\n[config]\nt = 5.0\ndt = 0.5\n[grid]\nn = [16]\n')
    refused(["sweep", flock, "--out", tmp_path / "o"], "stable step")


def test_training_spec_with_a_stiff_step_is_refused(monkeypatch):
    from jaxflock import presets
    from jaxflock.optimise.train import check_spec

    monkeypatch.setitem(presets.PRESETS, "paper-fig17",
                        dict(presets.PRESETS["paper-fig17"], dt=0.5))
    with pytest.raises(ParameterError, match="stable step"):
        check_spec({})


def test_every_shipped_preset_sweep_and_policy_spec_passes_the_step_check():
    from jaxflock import presets
    from jaxflock.optimise.train import load_spec as load_training
    from jaxflock.sweep.spec import load_spec

    specs = sorted(set(glob.glob(os.path.join(ROOT, "sweeps", "*.toml"))
                       + glob.glob(os.path.join(ROOT, "sweeps", "**", "*.toml"), recursive=True)))
    assert len(specs) >= 30
    for path in specs:
        load_spec(path)  # includes the step check of every distinct row
    trained = glob.glob(os.path.join(ROOT, "policies", "*", "spec.toml"))
    assert len(trained) >= 3
    for path in trained:
        load_training(path)
    for name in presets.names():
        values = presets.get(name)
        from jaxflock.params import FlockParams

        p = FlockParams.paper()
        for n in (int(values["n"]), 256):
            dt_max = validate.check_step(name, values["dt"], n=n, k_s=p.k_s, k_a=p.k_a,
                                         k_g=p.k_g, R_safe=p.R_safe, R_com=p.R_com, k_p=p.k_p,
                                         R_min=float(values["R_min"]))
            assert values["dt"] < dt_max


def test_stiffness_check_is_lifted_by_no_limits():
    with validate.limits(enforce=False):
        validate.check_step("x", 10.0, n=16, k_s=0.02, k_a=0.4, k_g=0.2, R_safe=5.0,
                            R_com=15.0)
    with pytest.raises(ParameterError, match="stable step"):
        validate.check_step("x", 10.0, n=16, k_s=0.02, k_a=0.4, k_g=0.2, R_safe=5.0,
                            R_com=15.0)


# ============================================================== 3. parts of another spec
def _store_with_part(out, spec_hash, manifest=True):
    from jaxflock.sweep.store import ResultStore

    with ResultStore(str(out), dict(spec_hash=spec_hash)) as store:
        store.write_part(pd.DataFrame(dict(scenario_id=np.arange(4), seed=0, x=1.0)), 8)
        if manifest:
            store.write_manifest()


def test_parts_of_another_spec_are_refused_when_the_manifest_is_missing(tmp_path):
    from jaxflock.sweep.store import ManifestMismatch, ResultStore

    _store_with_part(tmp_path / "o", "a" * 64, manifest=False)
    assert not (tmp_path / "o" / "manifest.json").exists()
    with ResultStore(str(tmp_path / "o"), dict(spec_hash="a" * 64)) as store:
        assert store.completed_ids() == {0, 1, 2, 3}  # its own parts: resumed
    with ResultStore(str(tmp_path / "o"), dict(spec_hash="b" * 64)) as store:
        with pytest.raises(ManifestMismatch, match="another spec"):
            store.completed_ids()


def test_parts_without_a_spec_hash_and_no_manifest_are_refused(tmp_path):
    import pyarrow as pa
    import pyarrow.parquet as pq

    from jaxflock.sweep.store import ManifestMismatch, ResultStore

    (tmp_path / "o" / "parts").mkdir(parents=True)
    pq.write_table(pa.table(dict(scenario_id=[0, 1])),
                   tmp_path / "o" / "parts" / "part-00008-0000000000.parquet")
    with ResultStore(str(tmp_path / "o"), dict(spec_hash="a" * 64)) as store:
        with pytest.raises(ManifestMismatch, match="no spec hash"):
            store.completed_ids()


def test_sweep_refuses_parts_of_another_spec_through_the_cli(tmp_path):
    spec = smoke_spec(tmp_path)
    _store_with_part(tmp_path / "o", "c" * 64, manifest=False)
    before = tree_hash(tmp_path / "o")
    refused(["sweep", spec, "--out", tmp_path / "o"], "another spec", "part-")
    assert tree_hash(tmp_path / "o") == before


def test_duplicated_part_is_named(tmp_path):
    from jaxflock.sweep.store import ResultStore

    _store_with_part(tmp_path / "o", "a" * 64)
    parts = tmp_path / "o" / "parts"
    src = next(parts.glob("part-*.parquet"))
    shutil.copy(src, parts / "part-00008-0000000002.parquet")
    with ResultStore(str(tmp_path / "o"), dict(spec_hash="a" * 64)) as store:
        with pytest.raises(ParameterError, match="both hold scenario"):
            store.completed_ids()
        with pytest.raises(ParameterError, match="both hold scenario"):
            store.consolidate()


@pytest.mark.parametrize("body", ["[1, 2]", '"text"', "\xff\xfe"])
def test_manifest_that_is_not_an_object_is_one_line(tmp_path, body):
    spec = smoke_spec(tmp_path)
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "manifest.json").write_bytes(body.encode("latin-1"))
    refused(["sweep", spec, "--out", tmp_path / "o"], "manifest.json")


# ============================================================== 4. coincident birds
@pytest.fixture(scope="module")
def synthetic(tmp_path_factory):
    d = tmp_path_factory.mktemp("synth")
    rc, _, err = run(["fit", "synthetic", "--kind", "flock", "--n", "4", "--duration", "10",
                      "--out", d])
    assert rc == 0, err
    tracks = pd.read_csv(d / "tracks.csv")
    twin = tracks[tracks.id == 0].copy()
    twin["id"] = 99
    pd.concat([tracks, twin]).to_csv(d / "dup.csv", index=False)
    close = tracks[tracks.id == 1].copy()
    close["id"] = 77
    close["x"] += 0.01
    pd.concat([tracks, close]).to_csv(d / "close.csv", index=False)
    return d


@pytest.mark.parametrize("name, pair", [("dup.csv", "0 and 99"), ("close.csv", "1 and 77")])
@pytest.mark.parametrize("method", ["lstsq", "gradient"])
def test_coincident_birds_are_refused_with_ids_and_times(synthetic, name, pair, method):
    refused(["fit", method, synthetic / name, "--pursuer", synthetic / "pursuer.csv"],
            f"birds {pair}", "first at 0 s", "last at 10 s")


def test_coincident_birds_refused_in_the_python_fit(synthetic):
    from jaxflock.identify.lstsq import fit_lstsq_arrays
    from jaxflock.identify.tracks import TrackError

    x = np.zeros((20, 2, 3))
    x[:, :, 0] = np.arange(20)[:, None] * 0.1
    with pytest.raises(TrackError, match="birds 0 and 1"):
        fit_lstsq_arrays(x, 0.1)


# ============================================================== 5-7. overwritten work
@pytest.fixture
def shipped_copy(tmp_path):
    shutil.copytree(SHIPPED, tmp_path / "param-fig17")
    return tmp_path / "param-fig17"


def test_policy_train_refuses_a_finished_policy_folder(shipped_copy):
    before = tree_hash(shipped_copy)
    refused(["policy", "train", shipped_copy / "spec.toml", "--out", shipped_copy],
            "trained policy", "no checkpoint")
    assert tree_hash(shipped_copy) == before


def test_policy_train_refuses_a_folder_started_from_another_spec(tmp_path):
    out = tmp_path / "t"
    out.mkdir()
    (out / "spec.json").write_text(json.dumps({"policy": {"name": "mlp"}}))
    spec = tmp_path / "s.toml"
    spec.write_text("[es]\ngenerations = 1\n")
    before = tree_hash(out)
    refused(["policy", "train", spec, "--out", out], "another spec")
    assert tree_hash(out) == before


@pytest.mark.parametrize("damage", [b"", b"PK\x03\x04garbage", b"\x00" * 50])
def test_damaged_training_checkpoint_is_one_line_naming_it(tmp_path, damage):
    out = tmp_path / "t"
    out.mkdir()
    (out / "ckpt.npz").write_bytes(damage)
    spec = tmp_path / "s.toml"
    spec.write_text("[es]\ngenerations = 1\n")
    refused(["policy", "train", spec, "--out", out], "ckpt.npz", "damaged")
    assert (out / "ckpt.npz").read_bytes() == damage


def test_training_resumed_in_another_precision_is_refused(tmp_path):
    import jax

    from jaxflock.optimise import train as T

    spec = T.check_spec({"es": {"generations": 2}})
    out = tmp_path / "t"
    out.mkdir()
    x64 = bool(jax.config.read("jax_enable_x64"))
    z = dict(mean=np.zeros(4), m=np.zeros(4), v=np.zeros(4), step=np.int64(1),
             gen=np.int64(1), best_theta=np.zeros(4), best_f=np.float64(0.5),
             hist=np.zeros((1, 6)), spec_hash=np.asarray(T.spec_hash(spec)),
             x64=np.bool_(not x64))
    np.savez(out / "ckpt.npz", **z)
    with pytest.raises(ParameterError, match="resume with the same precision"):
        T.check_folder(spec, out)


def test_staged_folder_commits_all_or_nothing(tmp_path):
    from jaxflock.fsio import staged_folder

    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json").write_text("old\n")
    (out / "fig.png").write_text("old fig\n")
    with pytest.raises(OSError):
        with staged_folder(out) as stage:
            open(os.path.join(stage, "fig.png"), "w").write("new")
            raise OSError(28, "No space left on device")
    assert (out / "fig.png").read_text() == "old fig\n" and sorted(os.listdir(out)) == [
        "fig.png", "summary.json"]
    with staged_folder(out) as stage:
        for name in ("summary.json", "fig.png", "trajectory.parquet"):
            open(os.path.join(stage, name), "w").write("new")
    assert sorted(os.listdir(out)) == ["fig.png", "summary.json", "trajectory.parquet"]
    assert (out / "fig.png").read_text() == "new"
    fresh = tmp_path / "fresh"
    with staged_folder(fresh) as stage:
        open(os.path.join(stage, "a"), "w").write("1")
    assert os.listdir(fresh) == ["a"] and not [n for n in os.listdir(tmp_path)
                                               if n.startswith(".tmp")]


def test_a_failed_run_leaves_its_out_folder_as_it_was(tmp_path, monkeypatch):
    """flock --out on a full disk (the figure fails): nothing half-written lands in --out."""
    import jaxflock.commands.flock as F

    out = tmp_path / "o"
    out.mkdir()
    (out / "summary.json").write_text("{}\n")

    def full(*a, **k):
        raise OSError(28, "No space left on device", "summary.json")

    monkeypatch.setattr(F, "write_json", full)  # the figure is written, then the disk is full
    rc, _, err = run(["flock", "--t", "1", "--out", out])
    assert rc != 0
    assert sorted(os.listdir(out)) == ["summary.json"] and (out / "summary.json").read_text() \
        == "{}\n"


def test_training_and_sweep_never_write_into_each_others_folders(tmp_path, shipped_copy):
    spec = smoke_spec(tmp_path)
    before = tree_hash(shipped_copy)
    refused(["sweep", spec, "--out", shipped_copy], "trained policy")
    assert tree_hash(shipped_copy) == before
    _store_with_part(tmp_path / "sw", "a" * 64)
    before = tree_hash(tmp_path / "sw")
    train = tmp_path / "s.toml"
    train.write_text("[es]\ngenerations = 1\n")
    refused(["policy", "train", train, "--out", tmp_path / "sw"], "sweep's results")
    assert tree_hash(tmp_path / "sw") == before


def test_fit_synthetic_refuses_to_replace_tracks_without_force(tmp_path):
    out = tmp_path / "s"
    assert run(["fit", "synthetic", "--kind", "egret", "--out", out])[0] == 0
    (out / "cg.csv").write_text("t,x,y,z\n0,0,0,0\n")
    refused(["fit", "synthetic", "--kind", "egret", "--out", out], "cg.csv", "--force")
    assert (out / "cg.csv").read_text() == "t,x,y,z\n0,0,0,0\n"
    assert run(["fit", "synthetic", "--kind", "egret", "--out", out, "--force"])[0] == 0
    assert (out / "cg.csv").read_text() != "t,x,y,z\n0,0,0,0\n"


# ============================================================== sizes
@pytest.mark.parametrize("argv, words", [
    (["policy", "eval", SHIPPED, "--seeds", "100000000"], ["--seeds", "cap"]),
    (["policy", "eval", SHIPPED, "--candidates", "100000000"], ["--candidates", "cap"]),
    (["policy", "eval", SHIPPED, "--hi", "1e12"], ["steps per scenario"]),
    (["simulate", "--preset", "paper-fig18", "--set", "n_samples=1000000000"], ["n_samples"]),
    (["simulate", "--preset", "paper-fig18", "--set", "n_pool=1000000000"], ["n_pool"]),
    (["simulate", "--preset", "paper-fig18", "--set", "block=1000000"], ["block"]),
    (["analyse", "law", "x.parquet", "--bootstrap", "1000000000"], ["--bootstrap", "cap"]),
    (["analyse", "behaviour", "mwaypoint", "--start", "100", "--seeds", "100000000"],
     ["--seeds", "cap"]),
    (["fit", "gradient", "x.csv", "--steps", "1000000000000"], ["--steps", "cap"]),
])
def test_sizes_are_refused_up_front_with_the_cap(argv, words):
    refused(argv, *words)


def test_local_scheduler_far_above_the_cores_is_refused(tmp_path):
    spec = smoke_spec(tmp_path)
    refused(["sweep", spec, "--out", tmp_path / "o", "--scheduler", "local:100000"],
            "worker processes", "cap")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("table, value", [
    ("es", "population = 100000000"), ("es", "generations = 100000000000"),
    ("scenarios", "per_generation = 100000000"), ("scenarios", "t_max = 1e12"),
    ("scenarios", "n = [2, 100000]"),
])
def test_training_sizes_refused(tmp_path, table, value):
    spec = tmp_path / "s.toml"
    spec.write_text(f"[{table}]\n{value}\n")
    refused(["policy", "train", spec, "--out", tmp_path / "t"], str(spec))
    assert not (tmp_path / "t").exists()


def test_caps_are_lifted_by_no_limits():
    with validate.limits(enforce=False):
        validate.check_cap("seeds", 1e12)
    with pytest.raises(ParameterError, match="--no-limits"):
        validate.check_cap("seeds", 1e12)


# ============================================================== non-finite values
@pytest.mark.parametrize("table, value, key", [
    ("es", "sigma = inf", "es.sigma"), ("es", "lr = inf", "es.lr"),
    ("es", "sigma = nan", "es.sigma"), ("fitness", "progress_weight = nan", "progress_weight"),
    ("scenarios", "t_max = inf", "t_max"), ("scenarios", "start_distance = [50.0, inf]",
                                            "start_distance"),
    ("scenarios", "lateral_offset = [nan, 1.0]", "lateral_offset"),
])
def test_training_spec_non_finite_values_refused(tmp_path, table, value, key):
    spec = tmp_path / "s.toml"
    spec.write_text(f"[{table}]\n{value}\n")
    refused(["policy", "train", spec, "--out", tmp_path / "t"], key)
    assert not (tmp_path / "t").exists()


def test_policy_json_is_strict_json(tmp_path):
    from jaxflock.optimise import train as T

    spec = T.check_spec({})
    T._write_policy(tmp_path, spec, [0.0, 1.0, 2.0, 3.0], float("nan"), 1,
                    [[0, float("nan"), float("inf"), 0.0, 0.0, 0.1]])

    def bare(name):
        raise AssertionError(f"bare {name} in policy.json")

    rec = json.loads((tmp_path / "policy.json").read_text(), parse_constant=bare)
    assert rec["best_fitness"] is None


# ============================================================== one line, exit 2
POLICY_JSON = {
    "binary": b"\x00\x01\x02policy",
    "latin1": b'{"policy": "param", "theta": [0, 0, 0, 0], "x": "\xe9"}',
    "list": b"[1, 2, 3]",
    "strings": b'{"policy": "param", "theta": ["a", "b", "c", "d"]}',
    "nulls": b'{"policy": "param", "theta": [null, 0, 0, 0]}',
    "nan": b'{"policy": "param", "theta": [NaN, 0, 0, 0]}',
    "policy-number": b'{"policy": 3, "theta": [0, 0, 0, 0]}',
    "deep": b"[" * 100000,
}


@pytest.mark.parametrize("kind", sorted(POLICY_JSON))
@pytest.mark.parametrize("how", ["eval", "simulate", "sweep"])
def test_bad_policy_json_is_one_line_naming_the_file(tmp_path, kind, how):
    folder = tmp_path / "pol"
    folder.mkdir()
    (folder / "policy.json").write_bytes(POLICY_JSON[kind])
    if how == "eval":
        argv = ["policy", "eval", folder]
    elif how == "simulate":
        argv = ["simulate", "--preset", "paper-fig18", "--policy", folder]
    else:
        argv = ["sweep", smoke_spec(tmp_path, extra=f'policy = "{folder}"\n'), "--out",
                tmp_path / "o"]
    refused(argv, "policy.json")
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize("body", [bytes(range(256)), b"[es]\npopulation = 1\xff\n",
                                  b"[es]\npopulation = \"x\"\n", b"[es]\npopulation = -4\n",
                                  b"[es]\nsigma = \"big\"\n", b"[es]\nseed = -1\n",
                                  b"[scenarios]\nt_max = -1.0\n", b"[scenarios]\nt_max = \"1\"\n",
                                  b"[scenarios]\nn = \"16\"\n", b"[scenarios]\nn = [true]\n",
                                  b"[scenarios]\nstart_distance = [\"a\", 1]\n",
                                  b"[scenarios]\npreset = 3\n", b"[policy]\nname = 1\n",
                                  b"[policy]\ninit_seed = 0.5\n", b"es = 1\n"])
def test_bad_training_spec_is_one_line(tmp_path, body):
    spec = tmp_path / "s.toml"
    spec.write_bytes(body)
    refused(["policy", "train", spec, "--out", tmp_path / "t"])
    assert not (tmp_path / "t").exists()


@pytest.mark.parametrize("sets", ["n_pursuers=x", "m=2.5", "n_samples=true", "block=abc"])
def test_policy_eval_counts_of_the_wrong_type_are_one_line(sets):
    refused(["policy", "eval", SHIPPED, "--set", sets], sets.split("=")[0], "integer")


@pytest.mark.parametrize("flag, value", [("--lo", "inf"), ("--hi", "inf"), ("--hi", "-inf"),
                                         ("--lo", "nan"), ("--tol", "inf"), ("--seed0", "-1"),
                                         ("--hi", "1e12")])
def test_policy_eval_bad_numbers_are_one_line(flag, value):
    refused(["policy", "eval", SHIPPED, flag, value])


@pytest.mark.parametrize("argv", [
    ["analyse", "law", "{d}/t.csv", "--seed", "-1"],
    ["analyse", "theorem2", "{d}/t.csv", "--seed", "-5"],
    ["analyse", "law", "{d}/t.csv"],
    ["analyse", "theorem2", "{d}/t.csv"],
    ["analyse", "remark1", "{d}/t.csv"],
    ["analyse", "region", "{d}/t.csv"],
    ["analyse", "policies", "{d}/t.csv"],
    ["analyse", "law", "{d}/bin.csv"],
    ["analyse", "law", "{d}/latin.csv"],
])
def test_analyses_on_bad_tables_are_one_line(tmp_path, argv):
    pd.DataFrame(dict(a=[1, 2, 3], b=[4.0, 5.0, 6.0])).to_csv(tmp_path / "t.csv", index=False)
    (tmp_path / "bin.csv").write_bytes(bytes(range(256)))
    (tmp_path / "latin.csv").write_bytes(b"n,dpmin_m\n1,\xe9\n")
    rc, out, err = run([a.format(d=tmp_path) for a in argv])
    assert rc == 2, (argv, rc, err)
    assert "Traceback" not in err and "unexpected error" not in err, err


# ============================================================== unclear outcomes
def test_sweep_with_a_dead_scheduler_leaves_the_manifest_untouched(tmp_path):
    from jaxflock.sweep.store import ResultStore

    spec = smoke_spec(tmp_path)
    out = tmp_path / "o"
    with ResultStore(str(out), dict(spec_hash="s" * 64)) as store:
        store.write_manifest()
    before = tree_hash(out)
    refused(["sweep", spec, "--out", out, "--scheduler", "tcp://127.0.0.1:9"],
            "no scheduler answers")
    assert tree_hash(out) == before


def test_slurm_scheduler_without_sbatch_leaves_the_folder_untouched(tmp_path, monkeypatch):
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    spec = smoke_spec(tmp_path)
    refused(["sweep", spec, "--out", tmp_path / "o", "--scheduler", "slurm:2"], "sbatch")
    assert not (tmp_path / "o").exists()


def test_spec_with_a_key_the_policy_does_not_take_creates_nothing(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text('[sweep]\nrepeats = 1\n[base]\npreset = "paper-fig18"\n'
                   '"policy.radius" = 5.0\n[config]\nt_max = 50.0\n')
    refused(["sweep", bad, "--out", tmp_path / "o"], "policy.radius")
    assert not (tmp_path / "o").exists()
    # the corrected spec then runs into a new folder (nothing of the bad one was left behind)
    assert not list(tmp_path.glob(".tmp*"))


def test_diverged_gradient_fit_says_so(synthetic, monkeypatch):
    import jax.numpy as jnp

    from jaxflock.identify import gradient as G

    def fake_fit(phi0, data, cfg):
        return G.FitResult(phi=jnp.full(7, jnp.nan), loss=jnp.asarray(jnp.nan),
                           loss_curve=jnp.full(cfg.steps, jnp.inf), stderr=jnp.full(7, jnp.nan),
                           cov_phi=jnp.zeros((7, 7)), n_resid=jnp.asarray(100.0),
                           fisher=jnp.zeros((7, 7)))

    monkeypatch.setattr(G, "fit_jit", fake_fit)
    argv = ["fit", "gradient", synthetic / "tracks.csv", "--steps", "3"]
    refused(argv, "diverged")
    rc, out, err = run(argv + ["--json"])
    r = json.loads(out)
    assert rc == 0 and r["diverged"] is True and r["k_g"] is None and "diverged" in err


def test_report_page_never_carries_a_traceback(tmp_path, monkeypatch):
    from jaxflock.report import build

    def boom(ctx):
        raise KeyError("deep inside")

    def bad_input(ctx):
        raise ParameterError("results.parquet has no column 'dpmin_m'")

    monkeypatch.setitem(build.BUILDERS, "table1", boom)
    monkeypatch.setitem(build.BUILDERS, "bounds", bad_input)
    with contextlib.redirect_stderr(io.StringIO()):
        build.build_report(str(tmp_path / "r"), quick=True, only=["table1", "bounds"],
                           progress=False)
    page = (tmp_path / "r" / "index.md").read_text()
    assert "Traceback" not in page and 'File "' not in page
    assert "KeyError" in page and "no column 'dpmin_m'" in page


def test_simulate_out_with_stride_zero_is_refused_before_it_runs(tmp_path):
    out = tmp_path / "run"
    refused(["simulate", "--preset", "paper-fig18", "--set", "stride=0", "--out", out],
            "stride", "--out")
    assert not out.exists()
