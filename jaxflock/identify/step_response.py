"""The step-response method of Section VII-A (egrets), done by fitting the exponential.

During an engagement that starts at t0 the centroid obeys eq. (19),
dv_cg/dt + k_g v_cg = k_g v_d^par with v_d^par = v_d + F_p / k_g, so with v_cg(t0) = v_d

    v_cg(t) = v_d                                              t < t0,
    v_cg(t) = v_par + (v_d - v_par) exp(-k_g (t - t0))          t >= t0,

and, integrated, the centroid position

    x_cg(t) = x_0 + v_d t + (v_par - v_d) [(t - t0)^+ - (1 - exp(-k_g (t - t0)^+)) / k_g].

``fit_step_response`` fits this position model to the centroid track by nonlinear least squares
(``scipy.optimize.least_squares``; all three components share k_g; parameters x_0, v_d, v_par,
k_g and, unless given, t0). Fitting positions rather than differenced velocities avoids the
noise amplification of differencing. Then

    F_p / k_g = v_par - v_d,  ||F_p|| = k_g ||v_par - v_d||,
    k_p = ||F_p|| D^2 / f      (eq. 14: F_p = (k_p / n) sum_{i in N_p} H, |H| = 1 / D^2,
                                f = |N_p| / n the engaged fraction, D the pursuer distance).

The paper's own arithmetic has a slip: it reads 50 % of the step in about 1 s,
and for a first-order system t_50 = ln 2 / k_g, so k_g = ln 2 / 1 s = 0.69 1/s, not the 1.5 it
reports (1.5 ~ 1 / (ln 2 * 1 s)). Its ||F_p|| = 7.8 and k_p = 1755 inherit the slip;
k_p / k_g = ||v_par - v_d|| D^2 / f = 1175 does not depend on k_g and agrees with its 1170.

When the fit cannot answer it says so. Times are shifted to start at 0 before fitting (epoch
seconds would otherwise leave t0 and the exponential to round-off). The step must be in the
data: the fit is *identifiable* only when the step model explains the track clearly better than
one straight line (constant velocity) -- the rms residual of the line is at least
``STEP_RATIO`` (3) times that of the step model and above round-off -- and the velocity change
||v_par - v_d|| is at least ``STEP_SIGMAS`` (5) of its standard errors. Otherwise the gains are
None with ``reason``. Standard errors are None where the Gauss-Newton matrix is singular.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Optional

import numpy as np

from jaxflock import paper
from jaxflock.identify.tracks import PointTrack, TrackError

__all__ = ["StepResponseResult", "fit_step_response", "position_model", "paper_egret",
           "is_egret_case", "STEP_RATIO", "STEP_SIGMAS", "singular_parameters"]

#: A step is identifiable when the straight line's rms residual is >= STEP_RATIO x the step
#: model's and the velocity change is >= STEP_SIGMAS standard errors.
STEP_RATIO = 3.0
STEP_SIGMAS = 5.0
#: relative singular value below which a direction of the Gauss-Newton matrix counts as null
SINGULAR_RTOL = 1e-10
#: the largest pursuer distance D (m) accepted for k_p = ||F_p|| D^2 / f
MAX_PURSUER_DISTANCE = 1e4


def position_model(t, x0, v_d, v_par, k_g, t0):
    """x_cg(t) of the step response, (T, 3). t (T,), x0, v_d, v_par (3,), k_g 1/s, t0 s."""
    tau = np.maximum(np.asarray(t, float) - t0, 0.0)[:, None]
    return (np.asarray(x0)[None] + np.asarray(t, float)[:, None] * np.asarray(v_d)[None]
            + (np.asarray(v_par) - np.asarray(v_d))[None]
            * (tau - (-np.expm1(-k_g * tau)) / k_g))


@dataclasses.dataclass
class StepResponseResult:
    """Estimates of the step-response fit (Section VII-A), SI units."""

    k_g: Optional[float]
    v_d: Optional[list]
    v_par: Optional[list]
    F_p_over_k_g: Optional[list]
    F_p_norm: Optional[float]
    k_p: Optional[float]
    k_p_over_k_g: Optional[float]
    t_engage: Optional[float]
    t_engage_detected: bool
    t_50: Optional[float]
    stderr: dict
    rms_residual_m: float
    pursuer_distance_m: Optional[float]
    engaged_fraction: float
    identifiable: bool = True
    reason: Optional[str] = None
    rms_line_residual_m: Optional[float] = None
    step_sigmas: Optional[float] = None
    paper: Optional[dict] = None

    def as_dict(self) -> dict:
        d = dataclasses.asdict(self)
        if d["paper"] is None:
            d.pop("paper")
        return d


def singular_parameters(jac, rtol: float = SINGULAR_RTOL) -> np.ndarray:
    """(P,) bool: parameters with a share in a null direction of J^T J (their standard errors
    are undefined: the data do not constrain them)."""
    jac = np.asarray(jac, float)
    if not np.all(np.isfinite(jac)):
        return np.ones(jac.shape[1], bool)
    col = np.linalg.norm(jac, axis=0)
    scale = np.where(col > 0, col, 1.0)
    _, sv, vt = np.linalg.svd(jac / scale, full_matrices=True)
    sv = np.concatenate([sv, np.zeros(vt.shape[0] - sv.size)])
    null = sv <= rtol * max(sv.max(), 1e-300)
    share = np.sum(vt[null] ** 2, axis=0) if null.any() else np.zeros(vt.shape[0])
    return (share > 1e-6) | (col == 0)


def _line_rms(t, x) -> float:
    A = np.column_stack([np.ones_like(t), t])
    c, *_ = np.linalg.lstsq(A, x, rcond=None)
    return float(np.sqrt(np.mean((A @ c - x) ** 2)))


def _fit(t, x, t0, k_g0, free_t0, bounds_t0):
    from scipy.optimize import least_squares

    T = len(t)
    pre = t < t0
    # initial guesses: straight-line fits before and after t0
    def line(sel):
        if sel.sum() >= 2:
            A = np.column_stack([np.ones(sel.sum()), t[sel]])
            c, *_ = np.linalg.lstsq(A, x[sel], rcond=None)
            return c[0], c[1]
        return x[0], (x[-1] - x[0]) / max(t[-1] - t[0], 1e-9)

    x0g, vdg = line(pre if pre.sum() >= 2 else np.arange(T) < max(2, T // 4))
    tail = t >= t0 + 0.5 * (t[-1] - t0)
    _, vpg = line(tail if tail.sum() >= 2 else np.arange(T) >= T // 2)
    p0 = np.concatenate([x0g, vdg, vpg, [math.log(k_g0)]] + ([[t0]] if free_t0 else []))

    def unpack(p):
        tt0 = p[10] if free_t0 else t0
        return p[0:3], p[3:6], p[6:9], math.exp(p[9]), tt0

    def res(p):
        a, b, c, k, tt0 = unpack(p)
        return (position_model(t, a, b, c, k, tt0) - x).ravel()

    lo = np.full(p0.size, -np.inf)
    hi = np.full(p0.size, np.inf)
    lo[9], hi[9] = math.log(1e-4), math.log(1e3)
    if free_t0:
        lo[10], hi[10] = bounds_t0
        p0[10] = float(np.clip(p0[10], *bounds_t0))
    sol = least_squares(res, p0, bounds=(lo, hi), x_scale="jac", method="trf")
    return sol, unpack(sol.x)


def fit_step_response(track: PointTrack, pursuer_distance: Optional[float] = None,
                      engaged_fraction: float = 1.0, t_engage: Optional[float] = None,
                      k_g0: float = 0.5) -> StepResponseResult:
    """Fit eq. (19)'s first-order step response to a centroid track.

    Args:
      track: the flock centroid (t (T,), x (T, 3)), ideally spanning the engagement start.
      pursuer_distance: D, m, the pursuer's distance from the engaged birds (k_p needs it).
      engaged_fraction: f = |N_p| / n in (0, 1].
      t_engage: the engagement time t0, s; None: detected (profile over a grid of t0, then
        refined as a free parameter).
      k_g0: initial guess of k_g, 1/s.

    Returns:
      StepResponseResult (k_p None without a pursuer distance).
    """
    t_raw = np.asarray(track.t, float)
    x = np.asarray(track.x, float)
    if len(t_raw) < 8:
        raise TrackError(f"step response needs at least 8 samples, got {len(t_raw)}")
    if not (0 < engaged_fraction <= 1):
        raise TrackError(f"engaged fraction must be in (0, 1], got {engaged_fraction}")
    if pursuer_distance is not None and not (0 < pursuer_distance <= MAX_PURSUER_DISTANCE):
        raise TrackError(f"pursuer distance must be in (0, {MAX_PURSUER_DISTANCE:g}] m (eq. 14 "
                         f"holds within R_fear of the birds), got {pursuer_distance}")
    # fit in time since the first sample (epoch seconds would drown t0 and exp in round-off)
    t_origin = float(t_raw[0])
    t = t_raw - t_origin
    # and positions relative to the first one (the same reason)
    x_origin = x[0].copy()
    x = x - x_origin
    span = (t[1], t[-3])
    detected = t_engage is None
    if detected:
        # profile: best t0 on a grid with t0 fixed, then free t0 from the best
        grid = np.linspace(span[0], span[1], 25)
        costs = [_fit(t, x, g, k_g0, False, span)[0].cost for g in grid]
        g0 = float(grid[int(np.argmin(costs))])
        sol, (x0, v_d, v_par, k_g, t0) = _fit(t, x, g0, k_g0, True, span)
    else:
        if not (t_raw[0] <= t_engage < t_raw[-1]):
            raise TrackError(f"--t-engage {t_engage} s is outside the track "
                             f"({t_raw[0]:.6g}..{t_raw[-1]:.6g} s)")
        sol, (x0, v_d, v_par, k_g, t0) = _fit(t, x, float(t_engage) - t_origin, k_g0, False,
                                              span)
    resid = sol.fun
    dof = max(resid.size - sol.x.size, 1)
    s2 = float(resid @ resid) / dof
    singular = singular_parameters(sol.jac)
    try:
        cov = s2 * np.linalg.pinv(sol.jac.T @ sol.jac)
    except np.linalg.LinAlgError:
        cov = np.full((sol.x.size, sol.x.size), np.nan)
        singular[:] = True
    se = np.sqrt(np.maximum(np.diag(cov), 0.0))

    def err(i, factor=1.0):
        return None if singular[i] or not math.isfinite(se[i]) else float(factor * se[i])

    dv = v_par - v_d
    F_over = dv
    F_norm = float(k_g * np.linalg.norm(dv))
    stderr = dict(k_g=err(9, k_g), v_d=[err(i) for i in range(3, 6)],
                  v_par=[err(i) for i in range(6, 9)])
    if detected:
        stderr["t_engage"] = err(10)
    rms = float(np.sqrt(np.mean(resid**2)))
    rms_line = _line_rms(t, x)
    # the velocity change in units of its standard error (v_d and v_par errors combined)
    cov_dv = cov[6:9, 6:9] + cov[3:6, 3:6] - cov[3:6, 6:9] - cov[6:9, 3:6]
    u = dv / max(float(np.linalg.norm(dv)), 1e-300)
    se_dv = math.sqrt(max(float(u @ cov_dv @ u), 0.0))
    sigmas = float(np.linalg.norm(dv)) / se_dv if se_dv > 0 else math.inf
    roundoff = 1e-9 * max(float(np.abs(x).max()), 1.0)
    reason = None
    if not rms_line > roundoff:
        reason = ("not identifiable: the track is a straight line (constant velocity, rms "
                  f"deviation {rms_line:.3g} m): no step of the centroid velocity to fit")
    elif rms_line < STEP_RATIO * rms:
        reason = (f"not identifiable: no step in the centroid velocity (a straight line fits "
                  f"with rms {rms_line:.3g} m, the step model {rms:.3g} m; a step needs a "
                  f"ratio >= {STEP_RATIO:g})")
    elif singular[9] or not sigmas >= STEP_SIGMAS:
        reason = (f"not identifiable: the velocity change ||v_par - v_d|| = "
                  f"{float(np.linalg.norm(dv)):.3g} m/s is {sigmas:.3g} standard errors (a step "
                  f"needs >= {STEP_SIGMAS:g})")
    common = dict(stderr=stderr, rms_residual_m=rms, pursuer_distance_m=pursuer_distance,
                  engaged_fraction=float(engaged_fraction), t_engage_detected=detected,
                  rms_line_residual_m=rms_line,
                  step_sigmas=sigmas if math.isfinite(sigmas) else None)
    if reason is not None:
        nulls = dict(k_g=None, v_d=None, v_par=None, F_p_over_k_g=None, F_p_norm=None, k_p=None,
                     k_p_over_k_g=None, t_engage=None, t_50=None)
        common["stderr"] = {k: None for k in stderr}
        return StepResponseResult(identifiable=False, reason=reason, **nulls, **common)
    k_p = k_p_over = None
    if pursuer_distance is not None:
        k_p = F_norm * pursuer_distance**2 / engaged_fraction
        k_p_over = k_p / k_g
    return StepResponseResult(
        k_g=float(k_g), v_d=v_d.tolist(), v_par=v_par.tolist(), F_p_over_k_g=F_over.tolist(),
        F_p_norm=F_norm, k_p=k_p, k_p_over_k_g=k_p_over, t_engage=float(t0) + t_origin,
        t_50=math.log(2.0) / k_g, **common)


def is_egret_case(res: StepResponseResult, tol: float = 1.0) -> bool:
    """True if v_d and v_par are within ``tol`` m/s of the egret case of Section VII-A."""
    if not res.identifiable:
        return False
    return (np.linalg.norm(np.subtract(res.v_d, paper.EGRET_STEP["v_d"])) < tol
            and np.linalg.norm(np.subtract(res.v_par, paper.EGRET_STEP["v_par"])) < tol)


def paper_egret(res: StepResponseResult) -> dict:
    """The paper's egret figures beside this fit, with the reason they differ."""
    dv = np.subtract(paper.EGRET_STEP["v_par"], paper.EGRET_STEP["v_d"])
    return dict(
        k_g=paper.EGRET["k_g"], F_p_norm=paper.EGRET["F_p_norm"], k_p=paper.EGRET["k_p"],
        k_p_over_k_g=paper.EGRET["k_p_over_k_g"], v_d=list(paper.EGRET_STEP["v_d"]),
        v_par=list(paper.EGRET_STEP["v_par"]), F_p_over_k_g=dv.tolist(),
        pursuer_distance_m=paper.EGRET_STEP["distance"],
        engaged_fraction=paper.EGRET_STEP["engaged_fraction"],
        k_g_from_paper_reading=math.log(2.0) / paper.EGRET_STEP["t_50"],
        note=("The paper reads 50 % of the step in about 1 s; a first-order step reaches 50 % "
              "at t_50 = ln 2 / k_g, so that reading gives k_g = ln 2 / 1 s = 0.69 1/s, not "
              "its 1.5 (which is 1 / (ln 2 * 1 s)). ||F_p|| = k_g ||F_p/k_g|| and k_p = ||F_p|| "
              "D^2 / f inherit the slip; k_p / k_g = ||F_p/k_g|| D^2 / f does not depend on k_g "
              f"(fit: {res.k_p_over_k_g if res.k_p_over_k_g is not None else float('nan'):.0f}, "
              f"paper: {paper.EGRET['k_p_over_k_g']:g})."),
    )
