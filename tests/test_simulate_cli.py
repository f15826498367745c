"""``jaxflock simulate`` (CONTRACT.md): the summary fields, the files of --out, bad input -> exit 2."""
import json
import os

import numpy as np
import pandas as pd
import pytest

from jaxflock.cli import main
from jaxflock.commands.simulate import CONTRACT_FIELDS

# a short Fig. 18 run: 5 birds start 220 m out (D_p,min(5) is about 160 m with the printed
# Alg. 1-2, docs/interpretations.md), at most 240 s of flight
QUICK = ["--preset", "paper-fig18", "--set", "start_distance=220", "--set", "t_max=240"]


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_json_summary_and_outputs(tmp_path, capsys):
    out_dir = tmp_path / "run"
    rc, out, err = _run(capsys, ["simulate", *QUICK, "--json", "--out", str(out_dir)])
    assert rc == 0
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1  # exactly one JSON object on stdout
    res = json.loads(lines[0])
    for k in CONTRACT_FIELDS:
        assert k in res, k
    assert res["success"] is True and res["entered_pz"] is False
    assert res["start_distance_m"] == pytest.approx(220.0)
    assert 0 < res["herding_distance_m"] < 220.0
    assert res["final_radius_m"] < res["initial_radius_m"]
    for name in ("summary.json", "trajectory.parquet", "pursuer.parquet", "fig.png"):
        assert (out_dir / name).is_file(), name
    saved = json.loads((out_dir / "summary.json").read_text())
    assert saved["herding_distance_m"] == pytest.approx(res["herding_distance_m"])
    tr = pd.read_parquet(out_dir / "trajectory.parquet")
    assert list(tr.columns[:8]) == ["t", "id", "north", "east", "up", "v_north", "v_east",
                                    "v_up"]
    assert sorted(tr["id"].unique()) == list(range(5))
    assert tr["t"].max() == pytest.approx(res["sim_time_s"], abs=1.01)
    # the CG of the last record sits on the chosen locus' line (east: R_div = 30 m)
    last = tr[tr["t"] == tr["t"].max()]
    assert abs(last["east"].mean() - 30.0) < 1.5
    pu = pd.read_parquet(out_dir / "pursuer.parquet")
    assert {"t", "north", "east", "up", "mode"} <= set(pu.columns)
    assert set(pu["mode"]) <= {"FLY", "ENGAGE"} and "ENGAGE" in set(pu["mode"])


def test_no_pursuer_flag(capsys):
    rc, out, _ = _run(capsys, ["simulate", *QUICK, "--no-pursuer", "--json"])
    assert rc == 0
    res = json.loads(out)
    assert res["entered_pz"] is True and res["success"] is False
    assert res["min_pursuer_distance_m"] is None  # NaN -> null: there is no pursuer


def test_config_file_and_set_precedence(tmp_path, capsys):
    cfg = tmp_path / "c.toml"
    cfg.write_text("start_distance = 150.0\nt_max = 20.0\n[herd]\nR_min = 6.0\n")
    rc, out, _ = _run(capsys, ["simulate", "--preset", "paper-fig18", "--config", str(cfg),
                               "--set", "R_min=5.5", "--json"])
    assert rc == 0
    res = json.loads(out)
    assert res["R_min_m"] == 5.5 and res["sim_time_s"] == pytest.approx(20.0, abs=1.0)


@pytest.mark.parametrize("argv, needle", [
    (["--preset", "paper-fig99"], "unknown preset"),
    (["--preset", "paper-fig17", "--set", "nonsense=1"], "unknown parameter"),
    (["--preset", "paper-fig17", "--set", "tau_e=-2"], "tau_e"),
    (["--preset", "paper-fig17", "--set", "k_g=0"], "k_g"),
    (["--preset", "paper-fig17", "--set", "n=abc"], "n must be"),
    (["--preset", "paper-fig17", "--config", "/nonexistent/x.toml"], "file not found"),
    (["--preset", "paper-fig17", "--animate"], "--animate needs --out"),
])
def test_bad_input_exits_2(capsys, argv, needle):
    rc, out, err = _run(capsys, ["simulate", *argv])
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0], err


def test_failed_run_keeps_existing_outputs(tmp_path, capsys):
    out_dir = tmp_path / "keep"
    out_dir.mkdir()
    (out_dir / "summary.json").write_text('{"old": true}')
    rc, _, _ = _run(capsys, ["simulate", "--preset", "paper-fig17", "--set", "R_PZ=-1",
                             "--out", str(out_dir)])
    assert rc == 2
    assert json.loads((out_dir / "summary.json").read_text()) == {"old": True}
