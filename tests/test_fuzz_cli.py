"""Fuzz the command line (issue 15): random ``--set`` keys and values, output paths and small
binary files as configs, specs and tracks. Every run ends with exit 0 or 2 -- never a traceback,
never an unexpected error (exit 1) -- and an existing results folder stays byte-identical.

The CLI runs in-process (``jaxflock.cli.main``). So that an input that happens to be valid does
not start a long simulation, the fuzz runs with a step budget of zero (``validate.limits``):
every value is validated first and a valid simulation is then refused by the step limit, with
exit 2, before anything is compiled. The cheap commands (theory, fit step-response, fit lstsq,
fit synthetic --kind egret) run for real when their input is valid. ``report`` is fuzzed only
with inputs it must refuse (it would run its sweeps otherwise).
"""
from __future__ import annotations

import contextlib
import hashlib
import io
import os
import random
import string

import numpy as np
import pandas as pd
import pytest

from jaxflock import cli, presets, settings, validate

GOOD_PRESETS = list(presets.names())
BAD_PRESETS = ["nope", "", "paper-fig99"]
VALUES = ["-1", "0", "-0", "1", "3", "0.5", "16", "1e-9", "1e9", "1e308", "-1e308", "1e400",
          "nan", "NaN", "inf", "-inf", "abc", "", " ", "[1,2]", "[nan,0,0]", "[1,0,0]",
          "[1e-6,0,0]", "[0,0,1]", "[]", "[a,b]", "(1,2,3)", "true", "false", "yes",
          "100000", "-100000", "2147483648", "0x10", "1_0", "é", "\x7f", "knn:0", "knn:3",
          "sknn:x", "rk4", "euler", "R_agg", "dense", "linear", "=", "1=2"]
SET_KEYS = sorted(settings.KEYS) + [
    "config.dt", "config.t_max", "config.n_eval", "config.early_exit", "config.integrator",
    "config.bogus", "sweep.repeats", "sweep.lanes", "sweep.chunk_size", "sweep.seed",
    "sweep.buckets", "dpmin.candidates", "dpmin.lo", "dpmin.hi", "dpmin.tol", "base.n",
    "grid.n", "a.b.c", "bogus", "K_P", "", " ", "early_exit", "t", "dt", "seed"]


def _snapshot(folder) -> dict[str, str]:
    """sha256 of every file under ``folder`` (the OS lock file aside)."""
    out = {}
    for root, _, files in os.walk(folder):
        for name in files:
            if name == ".lock":
                continue
            path = os.path.join(root, name)
            with open(path, "rb") as fh:
                out[os.path.relpath(path, folder)] = hashlib.sha256(fh.read()).hexdigest()
    return out


def _run(argv) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            rc = cli.main(argv)
        except SystemExit as exc:  # argparse: --help, usage errors
            rc = exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    return int(rc), err.getvalue()


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    """Files the fuzz points at: a results folder, a plain file, tracks, specs."""
    from jaxflock.identify.synthetic import egret_cg_track
    from jaxflock.identify.tracks import birds_to_frame, point_to_frame
    from jaxflock.sweep.store import ResultStore

    d = tmp_path_factory.mktemp("fuzz")
    results = d / "results"
    with ResultStore(str(results), dict(spec_hash="0" * 64, spec_source="hand-made")) as store:
        store.start_run(dict(device="test"))
        for first in (0, 4):
            store.write_part(pd.DataFrame(dict(scenario_id=np.arange(first, first + 4),
                                               seed=0, success=True,
                                               dpmin_m=np.linspace(50, 80, 4))), 8)
        store.consolidate()
        store.write_manifest(completed=8)
    (d / "file.txt").write_text("not a folder\n")
    t, x = egret_cg_track()
    point_to_frame(t, x).to_csv(d / "cg.csv", index=False)
    rng = np.random.default_rng(0)
    tb = np.arange(40) * 0.1
    xb = rng.normal(0, 3, (1, 4, 3)) + tb[:, None, None] * np.array([1.0, 0.5, 0.0])
    birds_to_frame(tb, xb).to_csv(d / "tracks.csv", index=False)
    (d / "smoke.toml").write_text('[sweep]\nrepeats = 2\n[base]\npreset = "paper-fig18"\n'
                                  '[config]\nt_max = 50.0\n')
    (d / "flock.toml").write_text('[sweep]\nkind = "flock"\n[config]\nt = 5.0\n[grid]\n'
                                  'n = [3, 5]\n')
    (d / "config.toml").write_text("k_p = 12.0\n[herd]\nR_min = 6.0\n")
    (d / "folder").mkdir()
    # trained-policy folders: a good one, damaged ones; training specs; analysis tables
    import shutil

    shipped = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           "policies", "param-fig17")
    shutil.copytree(shipped, d / "pol-good")
    for name, body in [("pol-binary", bytes(range(256))), ("pol-list", b"[1, 2]"),
                       ("pol-null", b'{"policy": "param", "theta": [null, 0, 0, 0]}'),
                       ("pol-short", b'{"policy": "param", "theta": [0]}'),
                       ("pol-mlp", b'{"policy": "mlp", "theta": [0, 0, 0, 0]}'),
                       ("pol-unknown", b'{"policy": "nope", "theta": [0, 0, 0, 0]}')]:
        (d / name).mkdir()
        (d / name / "policy.json").write_bytes(body)
    (d / "train.toml").write_text("[es]\npopulation = 4\ngenerations = 1\n[scenarios]\n"
                                  "n = [4]\nflock_seeds = [1]\nper_generation = 1\n"
                                  "t_max = 20.0\n")
    rng = np.random.default_rng(1)
    law = pd.DataFrame(dict(n=np.repeat([2, 4, 8, 16], 4), seed=np.tile(np.arange(4), 4),
                            dpmin_m=rng.uniform(40, 200, 16), theta_rad=rng.uniform(0.1, 1, 16),
                            tau_e_s=rng.uniform(1, 3, 16), tau_f_s=rng.uniform(1, 3, 16),
                            k_p=10.0, R_agg=5.0, R_min=5.0, success=True,
                            dpmin_theorem2_m=rng.uniform(40, 200, 16)))
    law.to_csv(d / "law.csv", index=False)
    pd.DataFrame(dict(a=[1, 2], b=[3.0, 4.0])).to_csv(d / "nocols.csv", index=False)
    law.assign(dpmin_m=np.nan).to_csv(d / "nan.csv", index=False)
    return d


class Fuzz:
    def __init__(self, rng: random.Random, world):
        self.r = rng
        self.w = world
        self.k = 0

    def value(self) -> str:
        r = self.r
        c = r.random()
        if c < 0.7:
            return r.choice(VALUES)
        if c < 0.85:
            return repr(r.uniform(-1e3, 1e3))
        return "".join(r.choice(string.printable) for _ in range(r.randint(0, 8)))

    def sets(self) -> list[str]:
        out = []
        for _ in range(self.r.choice([0, 0, 1, 1, 2, 3])):
            key = self.r.choice(SET_KEYS) if self.r.random() < 0.9 else \
                "".join(self.r.choice(string.ascii_letters + "._") for _ in range(5))
            out += ["--set", f"{key}={self.value()}" if self.r.random() < 0.95 else key]
        return out

    def binary(self, suffix: str) -> str:
        """A small random file: bytes, or a plausible header followed by garbage."""
        self.k += 1
        path = self.w / f"bin-{self.k}{suffix}"
        n = self.r.randint(0, 300)
        junk = bytes(self.r.getrandbits(8) for _ in range(n))
        head = self.r.choice([b"", b"", b"[sweep]\n", b"t,id,x,y,z\n", b"t,x,y,z\n0,1,2,3\n",
                              b"PAR1", b"k_p = "])
        path.write_bytes(head + junk)
        return str(path)

    def toml(self) -> str:
        """A TOML spec/config of random sections, keys and (TOML-typed) values."""
        r = self.r
        self.k += 1
        vals = ["0", "-1", "1e-9", "1e12", "nan", "inf", "-inf", '"yes"', "true", '""', "[]",
                "[1.0, 0.0, 0.0]", "[0.0]", '"R_agg"', "2.5", "16", "1000000000", "[1, 2]",
                '{lo = 1.0, hi = 0.5}', '{lo = 1.0, hi = 2.0, log = "x"}', '"dense"', "3"]
        lines = []
        for section in r.sample(["sweep", "base", "config", "grid", "zip", "random", "dpmin",
                                 "bogus", "flock", "herd"], r.randint(0, 4)):
            lines.append(f"[{section}]")
            for _ in range(r.randint(0, 3)):
                key = r.choice(SET_KEYS + ["kind", "mode", "repeats", "samples", "lo", "hi",
                                           "candidates", "t_max", "n_eval", "early_exit"])
                key = key.split(".")[-1] or "x"
                lines.append(f'"{key}" = {r.choice(vals)}')
        path = self.w / f"gen-{self.k}.toml"
        path.write_text("\n".join(lines) + "\n")
        return str(path)

    def out_path(self) -> str:
        self.k += 1
        if self.r.random() < 0.3:
            return str(self.w / f"new-{self.k}")
        return self.r.choice([
            str(self.w / "results"), str(self.w / "results"), str(self.w / "file.txt"),
            str(self.w / "file.txt" / "sub"), "/proc/jaxflock-fuzz", "/sys/jaxflock-fuzz",
            str(self.w / f"new-{self.k}" / "deeper"), str(self.w / "results" / "parts"), "",
            "relative-out"])

    def in_file(self, suffix: str, good: list[str]) -> str:
        c = self.r.random()
        if suffix == ".toml" and c < 0.2:
            return self.toml()
        if c < 0.3:
            return self.binary(suffix)
        if c < 0.35:
            return str(self.w / "folder")
        if c < 0.4:
            return str(self.w / "missing" / f"x{suffix}")
        if c < 0.45:
            return str(self.w / "results" / "results.parquet")
        return str(self.w / self.r.choice(good))

    def num(self) -> str:
        """Half plausible (a small positive number), half hostile."""
        if self.r.random() < 0.5:
            return self.r.choice(["1", "2", "3", "5", "8", "16", "0.05", "0.5", "10", "25"])
        return self.r.choice(VALUES[:16] + [repr(self.r.uniform(-10, 100))])

    def policy_folder(self) -> str:
        """A trained policy's folder: good, damaged, a registered name, the ambiguous name."""
        c = self.r.random()
        if c < 0.15:
            return self.r.choice(["mwaypoint", "hold", "drive", "param", "mlp", "nope"])
        if c < 0.2:
            return str(self.w / "folder")
        return str(self.w / self.r.choice(["pol-good", "pol-good", "pol-binary", "pol-list",
                                           "pol-null", "pol-short", "pol-mlp", "pol-unknown",
                                           "missing"]))

    def preset(self) -> str:
        return self.r.choice(BAD_PRESETS if self.r.random() < 0.1 else GOOD_PRESETS)

    def argv(self) -> list[str]:
        r = self.r
        cmd = r.choice(["theory", "stability", "simulate", "flock", "dpmin", "sweep", "sweep",
                        "step", "lstsq", "gradient", "synthetic", "report", "train", "eval",
                        "analyse", "analyse", "policy-sim"])
        opt = lambda flag: [flag, self.num()] if r.random() < 0.4 else []  # noqa: E731
        if cmd == "theory":
            a = ["theory", "--preset", self.preset()] + opt("--c") + opt("--R-div") + \
                opt("--rho-F") + opt("--F-p") + opt("--tau-e") + opt("--tau-f")
        elif cmd == "stability":
            a = ["stability", "--preset", self.preset()] + opt("--n") + opt("--dt") + \
                opt("--t-relax") + opt("--seed") + (["--graph", self.value()] if r.random() < .3
                                                    else []) + \
                (["--out", self.out_path()] if r.random() < 0.5 else [])
        elif cmd == "simulate":
            a = ["simulate", "--preset", self.preset()] + opt("--seed") + \
                (["--config", self.in_file(".toml", ["config.toml"])] if r.random() < .4
                 else []) + (["--out", self.out_path()] if r.random() < 0.6 else [])
        elif cmd == "flock":
            a = ["flock"] + opt("--n") + opt("--t") + opt("--dt") + opt("--seed") + \
                (["--out", self.out_path()] if r.random() < 0.6 else [])
        elif cmd == "dpmin":
            a = ["dpmin", "--preset", self.preset()] + opt("--candidates") + opt("--lo") + \
                opt("--hi") + opt("--tol") + opt("--lanes") + opt("--seed")
        elif cmd == "sweep":
            a = ["sweep", self.in_file(".toml", ["smoke.toml", "flock.toml"]),
                 "--out", self.out_path()] + opt("--chunk-size") + \
                (["--scheduler", r.choice(["foo", "local:0", "local:x", "tcp//", ""])]
                 if r.random() < 0.2 else [])
        elif cmd == "step":
            a = ["fit", "step-response", self.in_file(".csv", ["cg.csv", "tracks.csv"])] + \
                opt("--pursuer-distance") + opt("--engaged-fraction") + opt("--t-engage")
        elif cmd == "lstsq":
            a = ["fit", "lstsq", self.in_file(".csv", ["tracks.csv", "cg.csv"])] + \
                opt("--smooth") + (["--pursuer", self.in_file(".csv", ["cg.csv"])]
                                   if r.random() < 0.3 else [])
        elif cmd == "gradient":
            a = ["fit", "gradient", self.in_file(".csv", ["tracks.csv", "cg.csv"])] + \
                opt("--segment") + opt("--relax-width") + opt("--lr") + opt("--steps") + \
                (["--out", self.out_path()] if r.random() < 0.4 else [])
        elif cmd == "synthetic":
            a = ["fit", "synthetic", "--out", self.out_path(),
                 "--kind", r.choice(["egret", "flock", "bird"])] + opt("--noise") + \
                opt("--n") + opt("--duration") + opt("--k-g")
        elif cmd == "train":
            a = ["policy", "train", self.in_file(".toml", ["train.toml"]),
                 "--out", r.choice([self.out_path(), self.policy_folder()])]
        elif cmd == "eval":
            a = ["policy", "eval", self.policy_folder(), "--preset", self.preset()] + \
                opt("--seeds") + opt("--seed0") + opt("--lo") + opt("--hi") + \
                opt("--candidates") + opt("--tol") + opt("--n")
        elif cmd == "policy-sim":
            a = ["simulate", "--preset", self.preset(), "--policy", self.policy_folder()] + \
                (["--out", self.out_path()] if r.random() < 0.3 else [])
        elif cmd == "analyse":
            which = r.choice(["law", "theorem2", "remark1", "region", "policies",
                              "behaviour"])
            table = self.in_file(".csv", ["law.csv", "law.csv", "nocols.csv", "nan.csv"])
            boot = ["--bootstrap", r.choice(["0", "10", "-1", "1e3", "x", "100000000000"])] \
                if which in ("law", "theorem2", "remark1", "policies") else []
            seed = ["--seed", r.choice(["0", "-1", "x", "2147483648"])] \
                if boot and r.random() < 0.5 else []
            if which == "behaviour":
                a = ["analyse", "behaviour", self.policy_folder(), "--start", self.num()] + \
                    opt("--seeds") + opt("--stride")
            else:
                a = ["analyse", which, table] + boot + seed
            if which != "behaviour":
                return a + (["--json"] if r.random() < 0.5 else [])
        else:  # report: only inputs it must refuse
            a = ["report", "--out", self.out_path(), "--only", r.choice(["nope", "x,y", ","])] \
                if r.random() < 0.5 else ["report", "--out", self.out_path(), "--set", "k_p=1"]
            return a + (["--json"] if r.random() < 0.3 else [])
        return a + self.sets() + (["--json"] if r.random() < 0.3 else [])


def _fuzz(world, cases: int, seed: int, monkeypatch):
    cwd = world / f"cwd-{seed}"
    cwd.mkdir()
    monkeypatch.chdir(cwd)  # a relative path written by mistake lands here, and is caught
    import shutil

    shutil.copytree(world / "pol-good", cwd / "param")  # a folder named like a policy
    before = _snapshot(world / "results")
    policy_before = _snapshot(world / "pol-good")
    rng = random.Random(seed)
    fz = Fuzz(rng, world)
    bad = []
    # outcomes: refused by a check, passed every check and stopped by the step budget of 0, or
    # ran (exit 0); a generator that only produced bad input would test no valid path
    seen = {"refused": 0, "budget": 0, "ok": 0}
    with validate.limits(max_steps=0):
        for _ in range(cases):
            argv = fz.argv()
            rc, err = _run(argv)
            last = err.strip().splitlines()[-1] if err.strip() else ""
            seen["ok" if rc == 0 else "budget" if "exceed the limit" in last else "refused"] += 1
            if rc not in (0, 2) or "Traceback" in err or (rc == 2 and "error" not in last
                                                          and "usage" not in err):
                bad.append((argv, rc, last))
            now = _snapshot(world / "results")
            changed = {k for k in before if now.get(k) != before[k]}
            if changed:
                bad.append((argv, rc, f"changed {sorted(changed)}"))
                before = now
    assert _snapshot(world / "pol-good") == policy_before, "a trained policy was overwritten"
    stray = sorted(set(os.listdir(cwd)) - {"relative-out", "param"})
    assert not stray, f"files written into the working folder: {stray}"
    assert not bad, "\n".join(f"{a!r} -> {rc}: {m}" for a, rc, m in bad[:10])
    # measured at seed 15, 1200 cases: 1095 refused, 82 stopped by the budget, 23 ran
    assert seen["budget"] >= cases // 40 and seen["ok"] >= cases // 120, seen


def test_fuzz_cli_exits_0_or_2_and_keeps_results(world, monkeypatch):
    _fuzz(world, cases=1200, seed=15, monkeypatch=monkeypatch)


@pytest.mark.slow
def test_fuzz_cli_long(world, monkeypatch):
    _fuzz(world, cases=12000, seed=1515, monkeypatch=monkeypatch)
