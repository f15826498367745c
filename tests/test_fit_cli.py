"""``jaxflock fit``: CONTRACT.md fields, the egret comparison, and exit 2 on bad tracks."""
import json
import math

import numpy as np
import pytest

from jaxflock.cli import main
from jaxflock.identify import synthetic
from jaxflock.identify.tracks import birds_to_frame, point_to_frame


def _run(capsys, argv):
    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("fit")
    f = synthetic.flock_tracks(seed=0, n=6, duration=20.0)
    birds_to_frame(f.t, f.x).to_csv(d / "tracks.csv", index=False)
    birds_to_frame(f.t, f.x).to_parquet(d / "tracks.parquet")
    point_to_frame(f.t, f.x_p).to_csv(d / "pursuer.csv", index=False)
    t, x = synthetic.egret_cg_track()
    point_to_frame(t, x).to_csv(d / "egret.csv", index=False)
    t2, x2 = synthetic.egret_cg_track(v_d=(1.0, 0.0, 0.0), v_par=(1.0, 1.0, 0.0), k_g=0.4,
                                      duration=15.0, dt=0.1)
    point_to_frame(t2, x2).to_csv(d / "other.csv", index=False)
    return d


def test_step_response_json_egret_shows_paper_beside_fit(capsys, files):
    rc, out, err = _run(capsys, ["fit", "step-response", str(files / "egret.csv"),
                                 "--pursuer-distance", "15", "--json"])
    assert rc == 0
    r = json.loads(out)
    for k in ("k_g", "v_d", "v_par", "F_p_over_k_g", "F_p_norm", "k_p", "k_p_over_k_g"):
        assert k in r
    assert r["k_g"] == pytest.approx(math.log(2), rel=1e-6)
    assert r["paper"]["k_g"] == 1.5 and r["paper"]["k_p"] == 1755.0
    assert r["k_p"] == pytest.approx(r["F_p_norm"] * 225.0)
    assert "ln 2" in r["paper"]["note"] and "egret" in err


def test_step_response_other_track_has_no_paper_block_unless_asked(capsys, files):
    rc, out, _ = _run(capsys, ["fit", "step-response", str(files / "other.csv"),
                               "--pursuer-distance", "10", "--t-engage", "2.5", "--json"])
    r = json.loads(out)
    assert rc == 0 and "paper" not in r and r["k_g"] == pytest.approx(0.4, rel=1e-5)
    rc, out, _ = _run(capsys, ["fit", "step-response", str(files / "other.csv"),
                               "--pursuer-distance", "10", "--t-engage", "2.5", "--json",
                               "--paper-egret"])
    assert "paper" in json.loads(out)


@pytest.mark.parametrize("name", ["tracks.csv", "tracks.parquet"])
def test_lstsq_json(capsys, files, name):
    rc, out, _ = _run(capsys, ["fit", "lstsq", str(files / name), "--pursuer",
                               str(files / "pursuer.csv"), "--json"])
    assert rc == 0
    r = json.loads(out)
    for k, v in synthetic.TRUE_PARAMS.items():
        if k == "v_d":
            np.testing.assert_allclose(r["v_d"], v, atol=0.03)
        else:
            assert r[k] == pytest.approx(v, rel=0.02), k
    assert r["k_p_identifiable"] is True


def test_lstsq_with_measured_velocities(capsys, files, tmp_path):
    f = synthetic.flock_tracks(seed=0, n=6, duration=20.0)
    birds_to_frame(f.t, f.x, v=f.v).to_csv(tmp_path / "tv.csv", index=False)
    rc, out, _ = _run(capsys, ["fit", "lstsq", str(tmp_path / "tv.csv"), "--pursuer",
                               str(files / "pursuer.csv"), "--velocities", "--json"])
    r = json.loads(out)
    assert rc == 0 and r["k_p"] == pytest.approx(synthetic.TRUE_PARAMS["k_p"], rel=0.02)
    rc, out, err = _run(capsys, ["fit", "lstsq", str(files / "tracks.csv"), "--velocities"])
    assert rc == 2 and "vx, vy, vz" in err


def test_lstsq_without_pursuer_reports_k_p_null(capsys, files):
    rc, out, err = _run(capsys, ["fit", "lstsq", str(files / "tracks.csv"), "--json"])
    r = json.loads(out)
    assert rc == 0 and r["k_p"] is None and r["k_p_identifiable"] is False
    assert "not identifiable" in err


def test_gradient_json_and_loss_curve(capsys, files, tmp_path):
    rc, out, _e = _run(capsys, ["fit", "gradient", str(files / "tracks.csv"), "--pursuer",
                               str(files / "pursuer.csv"), "--steps", "40", "--polish", "4",
                               "--segment", "10", "--json", "--out", str(tmp_path / "g")])
    assert rc == 0, _e
    r = json.loads(out)
    for k in ("k_s", "k_a", "k_g", "k_p", "v_d", "loss", "stderr"):
        assert k in r
    for k in ("k_s", "k_a", "k_g", "k_p"):
        assert r[k] == pytest.approx(synthetic.TRUE_PARAMS[k], rel=0.05), k
    curve = np.loadtxt(tmp_path / "g" / "loss_curve.csv", delimiter=",", skiprows=1)
    assert curve.shape == (40, 2) and curve[-1, 1] < curve[0, 1]
    assert json.loads((tmp_path / "g" / "fit.json").read_text())["loss"] == r["loss"]


def _bad(tmp_path, kind):
    t = np.arange(10) * 0.1
    x = np.zeros((10, 2, 3)) + np.arange(10)[:, None, None]
    df = birds_to_frame(t, x)
    if kind == "missing":
        df = df.drop(columns=["id"])
    elif kind == "nan":
        df.loc[3, "x"] = np.nan
    elif kind == "gap":
        df = df.drop(index=[5])
    elif kind == "order":
        df.loc[df.id == 0, "t"] = df.loc[df.id == 0, "t"].values[::-1]
    elif kind == "few":
        df = df[df.t < 0.25]
    path = tmp_path / f"{kind}.csv"
    df.to_csv(path, index=False)
    return str(path)


@pytest.mark.parametrize("kind, words", [("missing", "missing column"), ("nan", "NaN"),
                                          ("gap", "gaps"), ("order", "increasing"),
                                          ("few", "too few")])
@pytest.mark.parametrize("method", ["lstsq", "gradient"])
def test_bad_tracks_exit_2_with_one_line(capsys, tmp_path, kind, words, method):
    rc, out, err = _run(capsys, ["fit", method, _bad(tmp_path, kind), "--json"])
    assert rc == 2 and out == ""
    assert words in err and err.count("\n") == 1 and "Traceback" not in err


def test_bad_inputs_exit_2(capsys, tmp_path, files):
    cases = [
        ["fit", "lstsq", str(tmp_path / "none.csv")],
        ["fit", "step-response", str(files / "tracks.csv"), "--pursuer-distance", "15"],
        ["fit", "step-response", str(files / "egret.csv"), "--pursuer-distance", "-1"],
        ["fit", "lstsq", str(files / "tracks.csv"), "--smooth", "4"],
        ["fit", "lstsq", str(files / "tracks.csv"), "--graph", "knn:0"],
        ["fit", "lstsq", str(files / "tracks.csv"), "--set", "k_q=3"],
        ["fit", "lstsq", str(files / "tracks.csv"), "--pursuer", str(files / "egret.csv")],
    ]
    for argv in cases:
        rc, out, err = _run(capsys, argv)
        assert rc == 2 and out == "" and err.count("\n") == 1, (argv, err)


def test_gradient_fit_json_stays_valid_json_with_a_nan_loss(capsys, files, tmp_path,
                                                            monkeypatch):
    # a diverged fit (NaN loss) must still write strict JSON (null), as --json prints it
    import dataclasses

    import jax.numpy as jnp

    from jaxflock.identify import gradient as G

    real = G.fit_jit
    monkeypatch.setattr(G, "fit_jit", lambda *a: dataclasses.replace(real(*a), loss=jnp.nan))
    rc, out, _e = _run(capsys, ["fit", "gradient", str(files / "tracks.csv"), "--steps", "2",
                               "--polish", "0", "--segment", "10", "--json", "--out",
                               str(tmp_path / "g")])
    assert rc == 0, _e
    assert json.loads(out)["loss"] is None
    text = (tmp_path / "g" / "fit.json").read_text()
    fit = json.loads(text, parse_constant=lambda c: pytest.fail(f"fit.json holds {c}"))
    assert fit["loss"] is None and fit["rms_position_error_m"] is None
