"""Least squares on finite-differenced tracks (Section VII-B, done for every gain of eq. 4).

The regression. With the radii R_safe, R_com, R_fear known (options; Table I by default),
eq. (4) is linear in the seven unknowns

    theta = (k_s, k_a, k_g, b_x, b_y, b_z, k_p),   b = k_g v_d,

    a_i = k_s S_i + k_a A_i - k_g v_i + b + k_p H_i,
    S_i = sum_{j in J_i} (1 - R_safe^3 / ||r_ij||^3) r_ij,   A_i = sum_{j in J_i} (v_j - v_i),

with H_i from eq. (5). Each bird and sample gives three rows (x, y, z). v_d = b / k_g is
recovered afterwards, its standard error by the delta method. (k_s and k_s R_safe^3 could be
separated to estimate R_safe as well, but near the flock's equilibrium the two regressors
sum r_ij and sum r_ij / r^3 are almost collinear, so R_safe is taken as known.)

Switches. J_i (the R_com cut-off, or the K-nearest choice), ||r_pi|| < R_fear and the approach
condition r_pi . rdot_pi < 0 switch on and off. A derivative whose stencil (samples k - h .. k + h)
straddles a switch mixes two different right-hand sides and is wrong. Rows are kept only where
bird i's switch indicators -- its whole row of the adjacency and its H gate -- are identical at
every sample of the stencil; the others are dropped (counted in ``dropped_rows``). No robust loss
is used: after the drop the remaining rows are exact up to the differencing error.

Identifiability. A gain whose regressor column is zero over the kept rows (k_p when the pursuer
never engaged, k_s and k_a for a lone bird) is not identifiable: reported as None with a message,
never as a number.
"""
from __future__ import annotations

import dataclasses
from typing import Optional

import numpy as np

from jaxflock.identify.tracks import BirdTracks, Smoothing, TrackError, derivatives
from jaxflock.params import PAPER_TABLE_I, graph_spec

__all__ = ["LstsqResult", "regressors", "engaged_samples", "fit_lstsq", "fit_lstsq_arrays", "THETA_NAMES",
           "check_spacing"]

THETA_NAMES = ("k_s", "k_a", "k_g", "b_x", "b_y", "b_z", "k_p")
#: Fewest kept rows with H active for k_p to count as identifiable.
MIN_ENGAGED_ROWS = 6


def _adjacency(x, R_com, graph):
    """J_i of eqs. (1)-(2) on (T, n, 3): bool (T, n, n) [t, i, j], and r_ij (T, n, n, 3)."""
    r = x[:, None, :, :] - x[:, :, None, :]  # [t, i, j] = x_j - x_i
    d2 = np.sum(r * r, -1)
    n = x.shape[1]
    valid = (d2 <= R_com**2) & ~np.eye(n, dtype=bool)[None]
    k, symmetric = graph_spec(graph)
    if k is not None and k < n - 1:
        big = np.where(valid, d2, np.inf)
        order = np.argsort(big, axis=-1, kind="stable")[..., :k]
        chosen = np.zeros_like(valid)
        np.put_along_axis(chosen, order, True, axis=-1)
        if symmetric:
            chosen = chosen | np.swapaxes(chosen, -1, -2)
        valid = valid & chosen
    return valid, r, d2


def regressors(x, v, x_p=None, v_p=None, R_safe=5.0, R_com=15.0, R_fear=10.0,
               graph="undirected"):
    """Columns of the regression for every (sample, bird), and the switch indicators.

    Args:
      x, v: (T, n, 3) positions (m) and velocity estimates (m/s).
      x_p, v_p: (T, 3) pursuer position and velocity, or None.
      R_safe, R_com, R_fear: known radii, m. graph: "undirected", "knn:K" or "sknn:K".

    Returns:
      X: (T, n, 3, 7) regressors in THETA_NAMES order; J: (T, n, n) adjacency; on: (T, n) H gate.
    """
    T, n, _ = x.shape
    J, r, d2 = _adjacency(x, R_com, graph)
    d = np.sqrt(np.maximum(d2, (1e-2 * R_safe) ** 2))
    w = np.where(J, 1.0 - R_safe**3 / d**3, 0.0)
    S = np.sum(w[..., None] * r, axis=2)  # (T, n, 3)
    Jf = J.astype(float)
    A = np.einsum("tij,tjc->tic", Jf, v) - np.sum(Jf, -1)[..., None] * v
    X = np.zeros((T, n, 3, 7))
    X[..., 0] = S
    X[..., 1] = A
    X[..., 2] = -v
    for c in range(3):
        X[:, :, c, 3 + c] = 1.0
    if x_p is not None:
        rp = x - x_p[:, None, :]
        dp2 = np.sum(rp * rp, -1)
        on = engaged_samples(x, v, x_p, v_p, R_fear)
        dp = np.sqrt(np.maximum(dp2, (1e-2 * R_safe) ** 2))
        X[..., 6] = np.where(on[..., None], rp / dp[..., None] ** 3, 0.0)
    else:
        on = np.zeros((T, n), bool)
    return X, J, on


def engaged_samples(x, v, x_p, v_p, R_fear):
    """Eq. (5)'s gate on (T, n, 3) tracks and (T, 3) pursuer: (T, n) bool, H active."""
    rp = x - x_p[:, None, :]
    rpdot = v - v_p[:, None, :]
    return (np.sum(rp * rp, -1) < R_fear**2) & (np.sum(rp * rpdot, -1) < 0)


def _stable(ind, h):
    """(T, n, ...) indicators -> (T, n) bool: identical over samples k-h..k+h (False at ends)."""
    T = ind.shape[0]
    flat = ind.reshape(T, ind.shape[1], -1)
    ok = np.zeros((T, ind.shape[1]), bool)
    if T <= 2 * h:
        return ok
    mid = flat[h:T - h]
    same = np.ones(mid.shape[:2], bool)
    for s in range(-h, h + 1):
        same &= np.all(flat[h + s:T - h + s] == mid, axis=-1)
    ok[h:T - h] = same
    return ok


@dataclasses.dataclass
class LstsqResult:
    """Estimates of eq. (4)'s gains; None where not identifiable."""

    k_s: Optional[float]
    k_a: Optional[float]
    k_g: Optional[float]
    k_p: Optional[float]
    v_d: Optional[list]
    stderr: dict
    rms_residual: float
    r_squared: float
    rows: int
    dropped_rows: int
    engaged_rows: int
    k_p_identifiable: bool
    messages: list
    theta: np.ndarray
    cov: np.ndarray

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        d.pop("theta")
        d.pop("cov")
        return d


def fit_lstsq_arrays(x, dt, x_p=None, smoothing: Smoothing | None = None,
                     R_safe=PAPER_TABLE_I["R_safe"], R_com=PAPER_TABLE_I["R_com"],
                     R_fear=PAPER_TABLE_I["R_fear"], graph="undirected",
                     drop_switches=True, v=None) -> LstsqResult:
    """Least-squares fit of eq. (4) from positions.

    Args:
      x: (T, n, 3) bird positions, m, sampled every dt s. x_p: (T, 3) pursuer or None.
      smoothing: Savitzky-Golay settings (None: central differences), applied to birds and
        pursuer alike.
      R_safe, R_com, R_fear: known radii, m. graph: "undirected", "knn:K" or "sknn:K".
      drop_switches: drop rows whose stencil straddles a switch (see module doc).
      v: optional (T, n, 3) measured velocities; used instead of the differenced ones
        (accelerations are still differenced from x).

    Returns:
      LstsqResult.
    """
    x = np.asarray(x, float)
    check_spacing(x, R_safe)
    smoothing = smoothing or Smoothing()
    xs, vs, a, h = derivatives(x, dt, smoothing)
    if v is not None:
        vs = np.asarray(v, float)
    if x_p is not None:
        xps, vps, _, _ = derivatives(np.asarray(x_p, float), dt, smoothing)
    else:
        xps = vps = None
    X, J, on = regressors(xs, vs, xps, vps, R_safe, R_com, R_fear, graph)
    T, n = x.shape[:2]
    keep = np.zeros((T, n), bool)
    keep[h:T - h] = True
    if drop_switches:
        keep &= _stable(J, h) & _stable(on, h)
    inner = np.zeros((T, n), bool)
    inner[h:T - h] = True
    dropped = int(3 * (inner.sum() - keep.sum()))
    Xr = X[keep].reshape(-1, 7)
    y = a[keep].reshape(-1)
    engaged_rows = int(on[keep].sum())
    if y.size < 8:
        raise TrackError(f"too few usable samples for least squares ({y.size // 3} bird-samples "
                         f"after dropping {dropped // 3} that straddle a switch)")
    messages = []
    names = list(THETA_NAMES)
    active = np.ones(7, bool)
    col_norm = np.linalg.norm(Xr, axis=0)
    scale = np.max(col_norm)
    for j, name in enumerate(names):
        if col_norm[j] <= 1e-12 * scale:
            active[j] = False
    if engaged_rows < MIN_ENGAGED_ROWS:
        active[6] = False
    if not active[6]:
        messages.append(
            "k_p not identifiable: no pursuer track given" if x_p is None else
            "k_p not identifiable: the pursuer never engaged the flock (fewer than "
            f"{MIN_ENGAGED_ROWS} usable samples with ||r_pi|| < R_fear and r_pi.rdot_pi < 0)")
    for j in (0, 1):
        if not active[j]:
            messages.append(f"{names[j]} not identifiable: no bird has a neighbour within R_com")
    Xa = Xr[:, active]
    sc = np.maximum(np.linalg.norm(Xa, axis=0), 1e-300)
    theta, cov, resid = _solve(Xa, sc, y, active)
    idx = np.flatnonzero(active)
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))
    # collinear columns: the covariance is singular there and their errors are undefined
    from jaxflock.identify.step_response import singular_parameters

    singular = np.zeros(7, bool)
    singular[idx] = singular_parameters(Xa / sc) if Xa.shape[1] else False
    se[singular] = np.nan
    if singular.any():
        messages.append("not identifiable (singular covariance: the data do not separate "
                        "them): " + ", ".join(names[j] for j in np.flatnonzero(singular)))
    stderr = {}

    def val(j):  # a parameter in a null direction has no value the data determine
        return float(theta[j]) if active[j] and not singular[j] else None

    for j, name in enumerate(names):
        if name.startswith("b_"):
            continue
        stderr[name] = float(se[j]) if active[j] and not singular[j] else None
    k_g = val(2)
    v_d, stderr["v_d"] = _preferred_velocity(k_g, theta, cov, se, active, singular, messages)
    for j in (0, 1, 2, 6):
        if active[j] and theta[j] < 0:
            messages.append(f"{names[j]} = {theta[j]:.3g} < 0 is not a valid gain of eq. (4): "
                            "the differenced accelerations are probably dominated by noise "
                            "(see docs/identification.md; try jaxflock fit gradient)")
    ss_tot = float(np.sum((y - y.mean()) ** 2))
    r2 = 1.0 - float(resid @ resid) / ss_tot if ss_tot > 0 else float("nan")
    return LstsqResult(k_s=val(0), k_a=val(1), k_g=k_g, k_p=val(6), v_d=v_d, stderr=stderr,
                       rms_residual=float(np.sqrt(np.mean(resid**2))), r_squared=r2,
                       rows=int(y.size), dropped_rows=dropped, engaged_rows=engaged_rows,
                       k_p_identifiable=bool(active[6]), messages=messages, theta=theta, cov=cov)


def _solve(Xa, sc, y, active):
    """Least squares on the column-scaled active regressors -> (theta (7,), its covariance
    (7, 7), the residuals); NaN where a column is inactive."""
    coef, *_ = np.linalg.lstsq(Xa / sc, y, rcond=None)
    coef = coef / sc
    resid = y - Xa @ coef
    dof = max(y.size - Xa.shape[1], 1)
    s2 = float(resid @ resid) / dof
    G = (Xa / sc).T @ (Xa / sc)
    cov_a = s2 * np.linalg.pinv(G) / np.outer(sc, sc)
    theta = np.full(7, np.nan)
    theta[active] = coef
    cov = np.full((7, 7), np.nan)
    idx = np.flatnonzero(active)
    cov[np.ix_(idx, idx)] = cov_a
    return theta, cov, resid


def _preferred_velocity(k_g, theta, cov, se, active, singular, messages):
    """v_d = b / k_g and its standard error by the delta method -> (v_d or None, stderr or
    None); a k_g not significantly different from 0 leaves v_d unidentified (a message)."""
    if k_g is None or not all(active[3:6]) or singular[3:6].any():
        return None, None
    b = theta[3:6]
    v_d = (b / k_g).tolist()
    # delta method for v_d = b / k_g: dv/db = I / k_g, dv/dk_g = -b / k_g^2
    Jd = np.zeros((3, 7))
    Jd[:, 3:6] = np.eye(3) / k_g
    Jd[:, 2] = -b / k_g**2
    C = np.nan_to_num(cov)
    se_v = (None if singular[2:6].any() else
            np.sqrt(np.maximum(np.diag(Jd @ C @ Jd.T), 0.0)).tolist())
    if abs(k_g) < 2 * se[2]:
        messages.append(f"k_g = {k_g:.3g} +- {se[2]:.2g} is not significantly different from "
                        f"0: v_d = b / k_g is not identifiable (cf. the loons, Sec. VII-B)")
        return None, None
    return v_d, se_v


def fit_lstsq(tracks: BirdTracks, pursuer_x=None, **kw) -> LstsqResult:
    """``fit_lstsq_arrays`` on loaded tracks (uniform sampling required).

    Args:
      tracks: BirdTracks. pursuer_x: (T, 3) pursuer positions on tracks.t, or None.
      **kw: as fit_lstsq_arrays.
    """
    dt = tracks.uniform_dt()
    check_spacing(tracks.x, kw.get("R_safe", PAPER_TABLE_I["R_safe"]), ids=tracks.ids,
                  t=tracks.t)
    return fit_lstsq_arrays(tracks.x, dt, x_p=pursuer_x, **kw)


def check_spacing(x, R_safe, ids=None, t=None, name: str = "tracks") -> None:
    """Refuse tracks in which two birds come closer than eq. (4) allows (the distance floor
    ``DISTANCE_FLOOR * R_safe`` below which the model is cut off; coincident birds, e.g. one
    bird listed under two ids): TrackError naming the pair, the distance and the times."""
    from jaxflock.dynamics import DISTANCE_FLOOR

    x = np.asarray(x, float)
    T, n = x.shape[:2]
    if n < 2:
        return
    floor = DISTANCE_FLOOR * float(R_safe)
    iu, ju = np.triu_indices(n, 1)
    bad_t, bad_p = [], None
    for k in range(T):
        d = np.linalg.norm(x[k, iu] - x[k, ju], axis=-1)
        close = np.flatnonzero(d < floor)
        if close.size:
            bad_t.append(k)
            if bad_p is None:
                bad_p = (int(iu[close[0]]), int(ju[close[0]]), float(d[close[0]]))
    if bad_t:
        i, j, d = bad_p
        name_i = ids[i] if ids is not None else i
        name_j = ids[j] if ids is not None else j
        tt = (lambda k: f"{float(t[k]):.6g} s") if t is not None else (lambda k: f"sample {k}")
        raise TrackError(
            f"{name}: birds {name_i} and {name_j} are {d:.3g} m apart (closer than the "
            f"{floor:.3g} m eq. 4 allows: coincident birds, or one bird under two ids) at "
            f"{len(bad_t)} of {T} times, first at {tt(bad_t[0])}, last at {tt(bad_t[-1])}")
