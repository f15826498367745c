"""Tracks for identification: reading, validation, smoothing and differencing.

Formats (docs/identification.md), CSV or Parquet:

* birds, long form: columns ``t, id, x, y, z`` (optional ``vx, vy, vz``), one row per bird and
  sample; every id must be sampled at every time of the track (no gaps);
* pursuer: ``t, x, y, z``;
* flock centroid: ``t, x, y, z``.

Every problem with a file raises ``TrackError`` (a ``ValueError``) with one line that names the
file and the problem; the CLI turns it into exit code 2.

Differencing (``derivatives``) is either plain central differences (stencil half-width 1) or a
Savitzky-Golay filter (``scipy.signal.savgol_filter``) of a given window that smooths and
differentiates in one pass (stencil half-width ``window // 2``). The half-width is returned so
that the switch detection of the least-squares fit knows which samples each derivative used.
"""
from __future__ import annotations

import dataclasses
import os
from typing import Optional

import numpy as np

__all__ = [
    "TrackError",
    "BirdTracks",
    "PointTrack",
    "read_table",
    "load_birds",
    "load_point",
    "birds_from_frame",
    "point_from_frame",
    "birds_to_frame",
    "point_to_frame",
    "derivatives",
    "Smoothing",
    "resample_point",
]

#: Fewest samples a track may have (a central difference and a fit need several).
MIN_SAMPLES = 5


class TrackError(ValueError):
    """A track file that cannot be used (missing column, NaN, gaps, ...): one clear line."""


@dataclasses.dataclass(frozen=True)
class BirdTracks:
    """Bird tracks on a common time grid.

    Attributes:
      t: (T,) sample times, s, strictly increasing.
      x: (T, n, 3) positions, m.
      ids: (n,) bird ids, as in the file (sorted).
      v: optional (T, n, 3) velocities from the file (vx, vy, vz), m/s.
    """

    t: np.ndarray
    x: np.ndarray
    ids: np.ndarray
    v: Optional[np.ndarray] = None

    @property
    def n(self) -> int:
        return int(self.x.shape[1])

    @property
    def dt(self) -> float:
        return float(np.median(np.diff(self.t)))

    def uniform_dt(self, rtol: float = 1e-3, name: str = "tracks") -> float:
        """The sampling interval, s; raises TrackError if the sampling is not uniform."""
        d = np.diff(self.t)
        dt = float(np.median(d))
        if np.max(np.abs(d - dt)) > rtol * dt + 1e-12:
            raise TrackError(f"{name}: sampling is not uniform (dt from {d.min():.6g} to "
                             f"{d.max():.6g} s); resample the track to a constant dt")
        return dt


@dataclasses.dataclass(frozen=True)
class PointTrack:
    """A single point over time (pursuer or flock centroid): t (T,) s, x (T, 3) m."""

    t: np.ndarray
    x: np.ndarray


def read_table(path: str):
    """Read a CSV or Parquet file into a pandas DataFrame (by extension; CSV otherwise)."""
    import pandas as pd

    if not os.path.exists(path):
        raise FileNotFoundError(2, "No such file", path)
    try:
        if str(path).lower().endswith((".parquet", ".pq")):
            return pd.read_parquet(path)
        return pd.read_csv(path)
    except Exception as exc:  # malformed file: one line
        raise TrackError(f"{path}: cannot read as {'Parquet' if str(path).lower().endswith(('.parquet', '.pq')) else 'CSV'}: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}") from exc


def _require(df, cols, name):
    missing = [c for c in cols if c not in df.columns]
    if missing:
        hint = " (positions: north, east, up, or x, y, z)" if set(missing) & {"x", "y", "z"} else ""
        raise TrackError(f"{name}: missing column(s) {', '.join(missing)}{hint} (have: "
                         f"{', '.join(map(str, df.columns)) or 'none'})")


def _numeric(df, cols, name):
    out = {}
    for c in cols:
        try:
            a = np.asarray(df[c], dtype=float)
        except (TypeError, ValueError) as exc:
            raise TrackError(f"{name}: column {c} is not numeric") from exc
        bad = ~np.isfinite(a)
        if bad.any():
            raise TrackError(f"{name}: column {c} has {int(bad.sum())} NaN/inf value(s) "
                             f"(first at row {int(np.argmax(bad))})")
        out[c] = a
    return out


def _check_times(t, name, min_samples):
    if t.size < min_samples:
        raise TrackError(f"{name}: too few samples ({t.size}); need at least {min_samples}")
    d = np.diff(t)
    if np.any(d <= 0):
        k = int(np.argmax(d <= 0))
        raise TrackError(f"{name}: t is not strictly increasing (t[{k + 1}] = {t[k + 1]:.6g} "
                         f"after t[{k}] = {t[k]:.6g})")


#: the column names ``jaxflock simulate`` writes (north-east-up) and the older x, y, z they
#: are read as (x = north, y = east, z = up); files with either set are read
NEU_COLUMNS = {"north": "x", "east": "y", "up": "z", "v_north": "vx", "v_east": "vy",
               "v_up": "vz"}


def _neu_as_xyz(df):
    """``df`` with north/east/up (and v_north/v_east/v_up) renamed x/y/z (vx/vy/vz) where the
    file has no x/y/z columns of its own."""
    if all(c in df.columns for c in ("north", "east", "up")) and "x" not in df.columns:
        return df.rename(columns={k: v for k, v in NEU_COLUMNS.items() if v not in df.columns})
    return df


def point_from_frame(df, name: str = "track", min_samples: int = MIN_SAMPLES) -> PointTrack:
    """A pursuer or centroid track from a DataFrame with columns t, north, east, up (or the
    older t, x, y, z)."""
    df = _neu_as_xyz(df)
    _require(df, ["t", "x", "y", "z"], name)
    a = _numeric(df, ["t", "x", "y", "z"], name)
    t = a["t"]
    _check_times(t, name, min_samples)
    return PointTrack(t=t, x=np.stack([a["x"], a["y"], a["z"]], -1))


def birds_from_frame(df, name: str = "tracks", min_samples: int = MIN_SAMPLES) -> BirdTracks:
    """Bird tracks from a long-form DataFrame (t, id, north, east, up [, v_north, v_east,
    v_up]; or the older t, id, x, y, z [, vx, vy, vz])."""
    df = _neu_as_xyz(df)
    _require(df, ["t", "id", "x", "y", "z"], name)
    has_v = all(c in df.columns for c in ("vx", "vy", "vz"))
    cols = ["t", "x", "y", "z"] + (["vx", "vy", "vz"] if has_v else [])
    a = _numeric(df, cols, name)
    ids_col = np.asarray(df["id"])
    if df["id"].isna().any():
        raise TrackError(f"{name}: column id has missing values")
    ids, inv = np.unique(ids_col, return_inverse=True)
    times = np.unique(a["t"])
    if times.size < min_samples:
        raise TrackError(f"{name}: too few samples ({times.size} distinct times); need at "
                         f"least {min_samples}")
    n, T = ids.size, times.size
    # per-id order check before any reshaping: t must increase within each bird's rows
    for k in range(n):
        tk = a["t"][inv == k]
        d = np.diff(tk)
        if np.any(d <= 0):
            j = int(np.argmax(d <= 0))
            raise TrackError(f"{name}: t is not strictly increasing for id {ids[k]} "
                             f"(t = {tk[j + 1]:.6g} after {tk[j]:.6g})")
        if tk.size != T:
            missing = np.setdiff1d(times, tk)
            raise TrackError(f"{name}: id {ids[k]} has gaps: {missing.size} of {T} sample "
                             f"times missing (first at t = {missing[0]:.6g} s)")
    ti = np.searchsorted(times, a["t"])
    x = np.zeros((T, n, 3))
    x[ti, inv] = np.stack([a["x"], a["y"], a["z"]], -1)
    v = None
    if has_v:
        v = np.zeros((T, n, 3))
        v[ti, inv] = np.stack([a["vx"], a["vy"], a["vz"]], -1)
    return BirdTracks(t=times, x=x, ids=ids, v=v)


def load_birds(path: str, min_samples: int = MIN_SAMPLES) -> BirdTracks:
    """Read and validate a bird-track file (CSV or Parquet)."""
    return birds_from_frame(read_table(path), name=str(path), min_samples=min_samples)


def load_point(path: str, min_samples: int = MIN_SAMPLES) -> PointTrack:
    """Read and validate a pursuer or centroid track file (CSV or Parquet)."""
    return point_from_frame(read_table(path), name=str(path), min_samples=min_samples)


def birds_to_frame(t, x, ids=None, v=None):
    """Long-form DataFrame from t (T,), x (T, n, 3) [, v (T, n, 3)]."""
    import pandas as pd

    t = np.asarray(t, float)
    x = np.asarray(x, float)
    T, n, _ = x.shape
    ids = np.arange(n) if ids is None else np.asarray(ids)
    cols = dict(t=np.repeat(t, n), id=np.tile(ids, T), x=x[..., 0].ravel(),
                y=x[..., 1].ravel(), z=x[..., 2].ravel())
    if v is not None:
        v = np.asarray(v, float)
        cols.update(vx=v[..., 0].ravel(), vy=v[..., 1].ravel(), vz=v[..., 2].ravel())
    return pd.DataFrame(cols)


def point_to_frame(t, x):
    """DataFrame (t, x, y, z) from t (T,), x (T, 3)."""
    import pandas as pd

    x = np.asarray(x, float)
    return pd.DataFrame(dict(t=np.asarray(t, float), x=x[:, 0], y=x[:, 1], z=x[:, 2]))


def resample_point(track: PointTrack, t: np.ndarray, name: str = "pursuer") -> np.ndarray:
    """Linear interpolation of a point track onto times t (T,); (T, 3). Must cover t."""
    tol = 1e-9 * max(1.0, float(np.max(np.abs(t))))
    if track.t[0] > t[0] + tol or track.t[-1] < t[-1] - tol:
        raise TrackError(f"{name}: covers t = {track.t[0]:.6g}..{track.t[-1]:.6g} s but the "
                         f"bird tracks span {t[0]:.6g}..{t[-1]:.6g} s")
    if track.t.shape == t.shape and np.allclose(track.t, t, atol=tol, rtol=0):
        return track.x.copy()
    return np.stack([np.interp(t, track.t, track.x[:, c]) for c in range(3)], -1)


@dataclasses.dataclass(frozen=True)
class Smoothing:
    """Savitzky-Golay settings: odd ``window`` (samples) and polynomial ``order``.

    ``window=None`` means no smoothing: exact central differences over ``points`` samples,
    5 (fourth-order accurate, the default) or 3 (second-order). Fourth order matters: the
    alignment term of a 16-bird flock relaxes on a time scale of 1 / (k_a |J_i|) ~ 0.3 s, and at
    0.1 s sampling 3-point differences bias every gain by about 1 % (measured), 5-point ones
    by < 0.1 %.
    """

    window: Optional[int] = None
    order: int = 3
    points: int = 5

    def half_width(self) -> int:
        return self.points // 2 if self.window is None else int(self.window) // 2

    def check(self, n_samples: int) -> "Smoothing":
        if self.window is None:
            if self.points not in (3, 5):
                raise TrackError(f"difference stencil must have 3 or 5 points, got {self.points}")
            if n_samples < self.points:
                raise TrackError(f"track too short ({n_samples} samples) for a {self.points}-"
                                 f"point difference")
            return self
        w = int(self.window)
        if w < 3 or w % 2 == 0:
            raise TrackError(f"smoothing window must be odd and >= 3, got {w}")
        if not (2 <= self.order < w):
            raise TrackError(f"smoothing order must satisfy 2 <= order < window, got "
                             f"order={self.order}, window={w}")
        if w > n_samples:
            raise TrackError(f"smoothing window {w} is longer than the track ({n_samples} "
                             f"samples)")
        return self


def derivatives(x, dt: float, smoothing: Smoothing | None = None):
    """Position, velocity and acceleration estimates along axis 0.

    Args:
      x: (T, ...) positions, m, sampled every ``dt`` s.
      dt: sampling interval, s.
      smoothing: None or Smoothing(window=None): central differences; 5 points (default)
        v_k = (-x_{k+2} + 8 x_{k+1} - 8 x_{k-1} + x_{k-2}) / 12dt,
        a_k = (-x_{k+2} + 16 x_{k+1} - 30 x_k + 16 x_{k-1} - x_{k-2}) / 12dt^2, or 3 points
        v_k = (x_{k+1} - x_{k-1}) / 2dt, a_k = (x_{k+1} - 2 x_k + x_{k-1}) / dt^2;
        Smoothing(window=w, order=o): Savitzky-Golay smoothing and derivatives.

    Returns:
      (x_s, v, a, h): smoothed positions, velocities (m/s), accelerations (m/s^2), each (T, ...),
      and the stencil half-width h; samples closer than h to either end are not valid
      (the returned arrays hold edge estimates there, do not fit them).
    """
    x = np.asarray(x, float)
    s = smoothing or Smoothing()
    s.check(x.shape[0])
    if s.window is None:
        v = np.empty_like(x)
        a = np.empty_like(x)
        v[1:-1] = (x[2:] - x[:-2]) / (2 * dt)
        a[1:-1] = (x[2:] - 2 * x[1:-1] + x[:-2]) / dt**2
        v[0], v[-1] = (x[1] - x[0]) / dt, (x[-1] - x[-2]) / dt
        a[0], a[-1] = a[1], a[-2]
        if s.points == 5:
            v[2:-2] = (-x[4:] + 8 * x[3:-1] - 8 * x[1:-3] + x[:-4]) / (12 * dt)
            a[2:-2] = (-x[4:] + 16 * x[3:-1] - 30 * x[2:-2] + 16 * x[1:-3] - x[:-4]) / (12 * dt**2)
        return x.copy(), v, a, s.half_width()
    from scipy.signal import savgol_filter

    kw = dict(window_length=int(s.window), polyorder=int(s.order), axis=0, mode="interp")
    xs = savgol_filter(x, deriv=0, **kw)
    v = savgol_filter(x, deriv=1, delta=dt, **kw)
    a = savgol_filter(x, deriv=2, delta=dt, **kw)
    return xs, v, a, s.half_width()
