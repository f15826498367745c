"""``jaxflock report``: the --quick page has every figure with the command that made it and the
paper's numbers (eqs. 11-12: 5.345 / 6.379 m); a missing or failing piece is reported on the
page, never silently; bad input exits 2. The --quick run is the expensive test (about 2 minutes
on 2 shared cores: one herding compile, one sweep compile, the stability relaxation)."""
import json
import os
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

EXPECTED_FIGURES = {"fig16.png", "fig17.png", "fig18.png", "dpmin_law.png", "remark1.png",
                    "theorem2.png", "spectrum.png", "identification.png", "preset_ratios.png",
                    "policies.png"} | {
    f"behaviour_{os.path.basename(os.path.dirname(p))}.png"  # the recorded behaviour runs
    for p in __import__("glob").glob(os.path.join(
        os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
        "jaxflock", "report", "data", "behaviour", "*", "behaviour.png"))}


def _report(args, timeout):
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    return subprocess.run([sys.executable, "-m", "jaxflock", "report", *args],
                          capture_output=True, text=True, timeout=timeout, env=env)


def _images(page):
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", page)


def test_quick_report_has_every_figure_and_the_paper_numbers(tmp_path):
    out = tmp_path / "r"
    r = _report(["--quick", "--out", str(out), "--json", "--no-progress"], timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    res = json.loads(r.stdout)
    # every section but the robustness study's, which the report reads, never runs (missing
    # without --robustness-results: it names the command that makes the results)
    assert {k: v for k, v in res["sections"].items() if k != "robustness"} == {
        k: "ok" for k in res["sections"] if k != "robustness"}, res["errors"]
    assert res["sections"]["robustness"] == "missing"
    assert "--robustness-results" in res["errors"]["robustness"]
    assert {os.path.basename(p) for p in res["figures"]} == EXPECTED_FIGURES
    for p in res["figures"] + res["tables"]:
        assert os.path.getsize(p) > 0, p
    page = (out / "index.md").read_text()
    assert res["index"] == str((out / "index.md").resolve())
    # eqs. (11)-(12) for Table I beside the paper's 5.34 and 6.4
    assert "5.345" in page and "6.379" in page and "5.34 " in page
    # every figure is on the page with the command that made it
    imgs = _images(page)
    assert {os.path.basename(p) for p in imgs} == EXPECTED_FIGURES
    for rel in imgs:
        assert (out / rel).is_file()
    assert page.count("Made by: `") == len(EXPECTED_FIGURES)
    assert "jaxflock simulate --preset paper-fig16" in page and "700" in page
    data = json.loads((out / "report.json").read_text())["data"]
    # the three presets herd their flocks; without the pursuer each enters the PZ
    for name, h in data["herding"]["presets"].items():
        assert h["success"] and h["entered_pz_without_pursuer"], name
        assert h["min_pursuer_distance_m"] > h["R_min_m"] - 0.5
    # the fitted law and Remark 1 are there, with intervals
    assert data["dpmin"]["law"]["fits"]["hinge"]["ci"]["slope_m_per_bird"] is not None
    assert data["dpmin"]["remark1"]["large"]["elasticity_ci"] is not None
    # Theorem 2 is conservative here and the CG-lag factor explains most of the gap
    t2 = data["theorem2"]
    raw, corr = t2["overall"]["median"], t2["lag_corrected"]["median"]
    assert raw >= 1.0
    assert abs(np.log(corr)) < abs(np.log(raw))
    # six zero eigenvalues, the rest stable (Theorem 1) for the relaxed 16-bird flock
    assert data["stability"]["zero_eigenvalues"] == 6 and data["stability"]["assumption1"]
    # the step response recovers the synthetic k_g; k_p / k_g is the paper's 1170 within 1 %
    cases = data["identification"]["cases"]
    assert cases["ln2"]["k_g"] == pytest.approx(np.log(2.0), rel=0.05)
    assert cases["1.5"]["k_g"] == pytest.approx(1.5, rel=0.05)
    assert cases["ln2"]["k_p_over_k_g"] == pytest.approx(1170.0, rel=0.01)
    assert "ln 2" in page and "1755" in page
    # the ratio study: the packed flock's best-push ratio is far above the R_safe-spaced one's
    g = data["ratios"]["graphs"]
    assert g["undirected"]["rho_ratio"] > 3.7 and 2.2 < g["sknn:3"]["rho_ratio"] < 3.2
    # `jaxflock analyse law` on the page's own sweep prints the page's numbers (one method)
    results = out / "sweeps" / "report_quick_dpmin" / "results.parquet"
    env = dict(os.environ, JAX_PLATFORMS="cpu")
    a = subprocess.run([sys.executable, "-m", "jaxflock", "analyse", "law", str(results),
                        "--bootstrap", "400", "--json"], capture_output=True, text=True,
                       timeout=300, env=env)
    assert a.returncode == 0, a.stderr[-2000:]
    law = json.loads(a.stdout)
    for model, fit in data["dpmin"]["law"]["fits"].items():
        for k in ("c0_m", "slope_m_per_bird", "n_star"):
            assert law["fits"][model][k] == fit[k], (model, k)
            assert law["fits"][model]["ci"][k] == fit["ci"][k], (model, k)


def test_missing_and_failed_sections_are_reported_on_the_page(tmp_path):
    bad = tmp_path / "bad.parquet"
    pd.DataFrame(dict(n=[2, 5], dpmin_m=[80.0, 120.0])).to_parquet(bad)  # no eq. (20) columns
    out = tmp_path / "r"
    r = _report(["--out", str(out), "--only", "table1,bounds,theorem2", "--theorem2-results",
                 str(bad), "--json"], timeout=300)
    assert r.returncode == 1, r.stderr[-2000:]  # a failed section: exit 1, page still written
    res = json.loads(r.stdout)
    assert res["sections"]["table1"] == "ok" and res["sections"]["bounds"] == "ok"
    assert res["sections"]["theorem2"] == "failed"
    assert "dpmin_theorem2_m" in res["errors"]["theorem2"]
    for key in ("herding", "ratios", "dpmin", "stability", "identification", "policies",
                "robustness"):
        assert res["sections"][key] == "missing"
    page = (out / "index.md").read_text()
    assert "**FAILED**" in page and "dpmin_theorem2_m" in page
    assert page.count("**missing**") == 7 and "not requested" in page
    assert "5.345" in page and "6.379" in page
    assert "failed: theorem2" in r.stderr


@pytest.mark.parametrize("args,needle", [
    (["--only", "table1,nosuch"], "nosuch"),
    (["--dpmin-results", "/nonexistent/results.parquet"], "nonexistent"),
    (["--bootstrap", "-1"], "bootstrap"),
])
def test_bad_input_exits_2_with_one_line(tmp_path, args, needle):
    r = _report(["--out", str(tmp_path / "r"), *args], timeout=120)
    assert r.returncode == 2
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r" / "index.md").exists()
