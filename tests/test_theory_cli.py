"""``jaxflock theory`` and ``jaxflock stability``: CONTRACT.md fields, --c, --set, bad input."""
import json
import math

import pytest

from jaxflock.cli import main


def _json(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    assert rc == 0, err
    lines = [line for line in out.splitlines() if line.strip()]
    assert len(lines) == 1  # exactly one JSON object on stdout
    return json.loads(lines[0])


def test_theory_contract_fields_table_I(capsys):
    d = _json(capsys, ["theory", "--preset", "paper", "--json"])
    for key in ("r_min_dense", "r_min_sparse", "R_min_dense", "R_min_sparse"):
        assert isinstance(d[key], float)
    assert d["r_min_dense"] == pytest.approx(5.345, abs=5e-4)
    assert d["r_min_sparse"] == pytest.approx(6.379, abs=5e-4)
    assert d["R_min_dense"] == d["r_min_dense"] and d["R_min_sparse"] == d["r_min_sparse"]


def test_theory_c_and_set(capsys):
    d = _json(capsys, ["theory", "--c", "0.3", "--json"])
    # sqrt(0.09 * 10 / (0.973 * 0.02 * 5)) = 3.041 < R_agg: eq. 13 takes R_agg = 5
    assert d["r_min_dense"] == pytest.approx(math.sqrt(0.9 / 0.0973))
    assert d["R_min_dense"] == 5.0
    d = _json(capsys, ["theory", "--set", "k_p=80", "--set", "R_agg=4", "--json"])
    # k_p x 8: eq. 11 scales as sqrt (x 2.828), eq. 12 as the cube root (x 2)
    assert d["r_min_dense"] == pytest.approx(5.3452248 * math.sqrt(8), rel=1e-6)
    assert d["r_min_sparse"] == pytest.approx(6.3793556 * 2, rel=1e-6)
    assert d["R_agg"] == 4.0


def test_theory_herding_distances(capsys):
    d = _json(capsys, ["theory", "--R-div", "30", "--rho-F", "0.1", "--F-p", "0.1",
                       "--tau-e", "4", "--tau-f", "2", "--json"])
    assert d["dpmin_eq18_m"] == pytest.approx(30 * math.sqrt(3))
    assert d["theta_rad"] == pytest.approx(math.atan(0.5))
    assert d["dpmin_theorem2_m"] == pytest.approx(30 / 0.5 * 1.5)


@pytest.mark.parametrize("argv, needle", [
    (["theory", "--preset", "nope"], "unknown preset"),
    (["theory", "--c", "1.5"], "c must be in (0, 1)"),
    (["theory", "--c", "nan"], "--c: must be a finite number"),
    (["theory", "--set", "foo=1"], "foo"),
    (["theory", "--set", "k_s=-1"], "k_s"),
    (["theory", "--set", "k_p"], "KEY=VALUE"),
    (["theory", "--tau-e", "3"], "eq. 20 needs"),
    (["stability", "--n", "1"], "--n must be >= 2"),
    (["stability", "--graph", "knn:0"], "graph must be"),
    (["stability", "--preset", "nope"], "unknown preset"),
    (["stability", "--set", "R_safe=20"], "R_safe"),
])
def test_bad_input_exits_2_with_one_line(capsys, argv, needle):
    rc = main(argv + ["--json"])
    out, err = capsys.readouterr()
    assert rc == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1 and needle in lines[0]


def test_stability_contract_fields(capsys):
    d = _json(capsys, ["stability", "--preset", "paper", "--n", "5", "--t-relax", "300",
                       "--json"])
    assert isinstance(d["zero_eigenvalues"], int) and d["zero_eigenvalues"] == 6
    assert d["assumption1"] is True and d["assumption2"] is True
    assert d["max_real_nonzero"] < 0
    assert 0 < d["slowest_rate"] < d["k_g"] == 0.2
    assert d["residual"] < 1e-12 and d["shape"] == "3d"


def test_stability_knn_graph_complete_equals_undirected(capsys):
    # knn:4 on 5 birds all within R_com keeps every neighbour: the same certificate
    d = _json(capsys, ["stability", "--n", "5", "--graph", "knn:4", "--t-relax", "300",
                       "--json"])
    assert d["graph"] == "knn:4"
    assert d["zero_eigenvalues"] == 6 and d["assumption1"] and d["assumption2"]
    assert d["slowest_rate"] == pytest.approx(0.008847, rel=1e-3)


def test_stability_out_writes_spectrum(tmp_path, capsys):
    out = tmp_path / "st"
    d = _json(capsys, ["stability", "--n", "5", "--t-relax", "300", "--out", str(out), "--json"])
    assert (out / "spectrum.png").stat().st_size > 1000
    full = json.loads((out / "stability.json").read_text())
    ev = full["eigenvalues"]
    assert len(ev) == 30  # 6n
    # the eigenvalue list agrees with the counts: six zeros within the tolerance
    assert sum(abs(complex(*e)) <= full["zero_tol"] for e in ev) == d["zero_eigenvalues"] == 6
    # the undirected Table I spectrum is real (every mode overdamped) and contains -k_g
    assert max(abs(e[1]) for e in ev) < 1e-9
    assert sum(abs(e[0] + 0.2) < 1e-9 for e in ev) >= 3
