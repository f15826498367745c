"""Tracks: reading CSV/Parquet, validation errors (one clear line each), differencing."""
import numpy as np
import pandas as pd
import pytest

from jaxflock.identify.tracks import (Smoothing, TrackError, birds_to_frame, derivatives,
                                      load_birds, load_point, point_to_frame, resample_point)


def _birds(T=20, n=3, dt=0.1):
    t = np.arange(T) * dt
    x = np.random.default_rng(0).normal(size=(T, n, 3)).cumsum(0)
    return t, x


@pytest.mark.parametrize("ext", ["csv", "parquet"])
def test_round_trip_birds_and_point(tmp_path, ext):
    t, x = _birds()
    df = birds_to_frame(t, x, ids=np.array([7, 3, 5]))
    df = df.sort_values(["id", "t"], kind="stable")  # grouped by bird or by time: both fine
    path = tmp_path / f"b.{ext}"
    df.to_csv(path, index=False) if ext == "csv" else df.to_parquet(path)
    b = load_birds(str(path))
    assert b.ids.tolist() == [3, 5, 7]
    np.testing.assert_allclose(b.x[:, 2], x[:, 0])  # id 7 was column 0
    np.testing.assert_allclose(b.x[:, 0], x[:, 1])
    assert b.uniform_dt() == pytest.approx(0.1)
    pp = tmp_path / f"p.{ext}"
    pf = point_to_frame(t, x[:, 0])
    pf.to_csv(pp, index=False) if ext == "csv" else pf.to_parquet(pp)
    np.testing.assert_allclose(load_point(str(pp)).x, x[:, 0])


def _write(tmp_path, df, name="b.csv"):
    path = tmp_path / name
    df.to_csv(path, index=False)
    return str(path)


@pytest.mark.parametrize("case, words", [
    ("missing", "missing column"),
    ("nan", "NaN"),
    ("order", "not strictly increasing"),
    ("few", "too few samples"),
    ("gap", "has gaps"),
])
def test_bad_bird_tracks_raise_one_clear_line(tmp_path, case, words):
    t, x = _birds()
    df = birds_to_frame(t, x)
    if case == "missing":
        df = df.drop(columns=["z"])
    elif case == "nan":
        df.loc[5, "y"] = np.nan
    elif case == "order":
        df = birds_to_frame(t[::-1].copy() * 0 + np.r_[t[:10], t[:10]], x)
    elif case == "few":
        df = birds_to_frame(t[:3], x[:3])
    elif case == "gap":
        df = df.drop(index=df[(df.id == 1) & (df.t > 0.55) & (df.t < 0.65)].index)
    with pytest.raises(TrackError) as err:
        load_birds(_write(tmp_path, df))
    msg = str(err.value)
    assert words in msg and "\n" not in msg


def test_bad_point_track_and_sampling(tmp_path):
    t, x = _birds()
    pf = point_to_frame(t, x[:, 0])
    pf.loc[3, "t"] = pf.loc[2, "t"]
    with pytest.raises(TrackError, match="not strictly increasing"):
        load_point(_write(tmp_path, pf, "p.csv"))
    tt = t.copy()
    tt[5:] += 0.05  # a jump in the sampling interval
    with pytest.raises(TrackError, match="not uniform"):
        load_birds(_write(tmp_path, birds_to_frame(tt, x))).uniform_dt()
    short = load_point(_write(tmp_path, point_to_frame(t[:10], x[:10, 0]), "s.csv"))
    with pytest.raises(TrackError, match="covers"):
        resample_point(short, t)
    with pytest.raises(FileNotFoundError):
        load_birds(str(tmp_path / "nope.csv"))


def test_differences_are_exact_on_polynomials():
    dt = 0.1
    t = np.arange(40) * dt
    quart = 0.3 * t**4 - t**3 + 2 * t**2 - t + 1
    v_true = 1.2 * t**3 - 3 * t**2 + 4 * t - 1
    a_true = 3.6 * t**2 - 6 * t + 4
    _, v, a, h = derivatives(quart, dt)  # 5-point: exact to degree 4 in v, degree 5 in a
    assert h == 2
    np.testing.assert_allclose(v[2:-2], v_true[2:-2], atol=1e-9)
    np.testing.assert_allclose(a[2:-2], a_true[2:-2], atol=1e-7)
    quad = 2 * t**2 - t
    _, v3, a3, h3 = derivatives(quad, dt, Smoothing(points=3))
    assert h3 == 1
    np.testing.assert_allclose(v3[1:-1], (4 * t - 1)[1:-1], atol=1e-9)
    np.testing.assert_allclose(a3[1:-1], 4.0, atol=1e-7)
    # Savitzky-Golay of order 3 reproduces a cubic and its derivatives inside the track
    cub = t**3 - t
    xs, vs, as_, hs = derivatives(cub, dt, Smoothing(window=9, order=3))
    assert hs == 4
    np.testing.assert_allclose(xs, cub, atol=1e-9)
    np.testing.assert_allclose(vs, 3 * t**2 - 1, atol=1e-8)
    np.testing.assert_allclose(as_, 6 * t, atol=1e-6)
    with pytest.raises(TrackError, match="odd"):
        derivatives(cub, dt, Smoothing(window=8))


def test_smoothing_reduces_noise_in_acceleration():
    dt = 0.1
    t = np.arange(600) * dt
    x = np.sin(0.3 * t)
    xn = x + np.random.default_rng(3).normal(0, 0.1, t.shape)
    a_true = -0.09 * np.sin(0.3 * t)
    _, _, a_raw, _ = derivatives(xn, dt)
    _, _, a_sg, h = derivatives(xn, dt, Smoothing(window=41, order=3))
    err_raw = np.std((a_raw - a_true)[2:-2])
    err_sg = np.std((a_sg - a_true)[h:-h])
    assert err_sg < 0.02 * err_raw  # 5-point acceleration noise ~ 25 m/s^2 at 0.1 m, 0.1 s
