"""Gradient-based fitting of eq. (4)'s gains through the differentiable simulator (optax).

Multiple shooting. The track is cut into S segments of K samples. Each segment starts from the
observed state (positions, and velocities estimated by differencing or Savitzky-Golay) plus a
fitted correction z (``free_initial``), and is rolled out with the model --
``jaxflock.integrate.step_T`` (semi-implicit Euler or RK4, ``substeps`` steps per sample; the
pursuer moving linearly between its observed samples) -- and the loss is the mean squared
position error over the segments (m^2):

    L(phi, z) = mean_{s, k, i, c} (x_model[s, k, i, c] - x_obs[s, k, i, c])^2.

Short segments keep the loss landscape close to quadratic and the gradients well conditioned
(one long rollout of a flock is chaotic at the scale of minutes); the switching of eq. (5) only
moves a few samples of a few segments.

Parameters phi = (log k_s, log k_a, log k_g, log k_p, v_d): positivity through log-parameters;
the radii R_safe, R_com, R_fear are known (as in ``lstsq``). Optimiser: optax Adam (cosine
learning-rate decay, global-norm gradient clipping) on phi with z = 0, then (``polish`` > 0)
Levenberg-Marquardt iterations jointly over phi and z (a bundle adjustment: the per-segment
blocks of z are eliminated by the Schur complement, so the cost is S small solves and one 7 x 7
one). The Gauss-Newton covariance at the optimum, cov(phi) = s^2 (J^T J)^-1 with z
marginalised, s^2 = RSS / (N - #free), is reported as standard errors on the natural scale
(k se(log k)). Residuals of neighbouring samples are correlated, so these errors are a lower
bound; ``bootstrap_segments`` gives a resampling alternative.

Why z: with noisy tracks the observed segment-start velocities are wrong, and larger k_a and k_g
"repair" wrong initial velocities faster, so fixed starts bias the gains upwards (errors in
variables; measured in docs/identification.md).

Smooth relaxation (``relax_width`` > 0, a named option, off by default): the neighbourhood
cut-off ||r_ij|| <= R_com, the fear radius ||r_pi|| < R_fear and the approach condition
r_pi . rdot_pi < 0 become sigmoids of width ``relax_width`` (m; the approach condition in units
of relax_width * 1 m/s). That is a different model from eq. (4)-(5): use it to get gradients
through the switches, not for the final estimate.

Batching: ``fit`` is a pure function of one flock's ``ShootingData`` and an initial guess;
``fit_batch`` vmaps it over many flocks (or tracks) at once -- one compile for all.
"""
from __future__ import annotations

import dataclasses
import functools
from typing import Any, Optional

import jax
import jax.numpy as jnp
import numpy as np
import optax

from jaxflock import struct
from jaxflock.dynamics import DISTANCE_FLOOR, acceleration_T
from jaxflock.identify.tracks import Smoothing, TrackError, derivatives
from jaxflock.integrate import step_T
from jaxflock.params import PAPER_TABLE_I, FlockParams

__all__ = ["ShootingData", "GradientConfig", "FitResult", "make_shooting_data", "fit",
           "fit_batch", "loss_fn", "residuals", "to_params", "from_params",
           "soft_acceleration_T", "PARAM_NAMES", "bootstrap_segments", "stack", "min_segment",
           "singular_parameters"]

PARAM_NAMES = ("k_s", "k_a", "k_g", "k_p", "v_d_x", "v_d_y", "v_d_z")


def min_segment(free_initial: bool) -> int:
    """The least samples per segment the model can fit. With free segment starts each segment
    fits 6n start values (positions and velocities of n birds) against 3nK positions: K <= 2
    leaves nothing for the gains (the starts absorb the data, the loss drops to round-off and
    the gains stay where the optimiser put them), so K >= 3. With fixed starts K >= 1."""
    return 3 if free_initial else 1


def singular_parameters(fisher, rtol: float = 1e-10) -> np.ndarray:
    """(7,) bool: parameters with a share in a null direction of the Gauss-Newton matrix
    (their standard errors are undefined)."""
    H = np.asarray(fisher, float)
    if not np.all(np.isfinite(H)):
        return np.ones(H.shape[0], bool)
    d = np.sqrt(np.maximum(np.diag(H), 0.0))
    scale = np.where(d > 0, d, 1.0)
    w, V = np.linalg.eigh(H / scale[:, None] / scale[None, :])
    null = w <= rtol * max(float(np.abs(w).max()), 1e-300)
    share = np.sum(V[:, null] ** 2, axis=1) if null.any() else np.zeros(H.shape[0])
    return (share > 1e-6) | (d == 0)


@struct.dataclass
class ShootingData:
    """One flock's track cut into segments (vmap over a leading axis for many flocks).

    Attributes:
      x0: (S, n, 3) observed positions at each segment's start, m.
      v0: (S, n, 3) estimated velocities there, m/s.
      x_obs: (S, K, n, 3) observed positions at the K samples that follow, m.
      x_p: (S, K + 1, 3) pursuer positions at the segment's samples, m.
      mask: (n,) bool, real birds.
      seg_w: (S,) weight of each segment (1, or 0 for padding / bootstrap).
      radii: (4,) R_safe, R_com, R_fear, R_agg, m (known).
      has_pursuer: () float, 1.0 if a pursuer track is given.
    """

    x0: Any
    v0: Any
    x_obs: Any
    x_p: Any
    mask: Any
    seg_w: Any
    radii: Any
    has_pursuer: Any


@dataclasses.dataclass(frozen=True)
class GradientConfig:
    """Static settings of the fit (hashable: one compile per config).

    Attributes:
      dt: sampling interval of the track, s.
      steps: Adam steps. lr: peak learning rate (on log-gains; m/s on v_d).
      clip: global-norm gradient clipping.
      substeps: model steps per sample. integrator: "euler" (semi-implicit) or "rk4".
      graph: "undirected", "knn:K" or "sknn:K". relax_width: 0 (exact eq. 4-5) or sigmoid width, m.
      polish: Levenberg-Marquardt steps on the gains after Adam (0: none).
      free_initial: fit corrections of every segment's initial positions and velocities
        along with the gains (true multiple shooting). Without them, noise in the observed
        segment-start states biases the gains upwards (errors in variables: larger k_a and k_g
        relax wrong initial velocities faster); measured in docs/identification.md.
    """

    dt: float
    steps: int = 400
    lr: float = 0.05
    clip: float = 1.0
    substeps: int = 2
    integrator: str = "rk4"
    graph: str = "undirected"
    relax_width: float = 0.0
    polish: int = 8
    free_initial: bool = True


@struct.dataclass
class FitResult:
    """Per-flock fit output (arrays; a leading batch axis after ``fit_batch``)."""

    phi: Any  # (7,) log k_s, log k_a, log k_g, log k_p, v_d
    loss: Any  # () final loss, m^2
    loss_curve: Any  # (steps,) Adam loss history, m^2
    stderr: Any  # (7,) Gauss-Newton standard errors on the natural scale
    cov_phi: Any  # (7, 7) covariance of phi
    n_resid: Any  # () number of residuals
    fisher: Any = None  # (7, 7) Gauss-Newton matrix J^T J of phi (z marginalised)


def to_params(phi, radii) -> FlockParams:
    """phi (7,) and radii (4,) -> FlockParams (traced)."""
    e = jnp.exp(phi[:4])
    return FlockParams(k_s=e[0], k_a=e[1], k_g=e[2], k_p=e[3], R_safe=radii[0],
                       R_com=radii[1], R_fear=radii[2], R_agg=radii[3], v_d=phi[4:7])


def from_params(k_s, k_a, k_g, k_p, v_d, floor: float = 1e-6) -> np.ndarray:
    """Initial phi (7,) from gains (clipped to >= floor for the logarithm) and v_d (3,)."""
    g = np.maximum(np.asarray([k_s, k_a, k_g, k_p], float), floor)
    return np.concatenate([np.log(g), np.asarray(v_d, float)])


def soft_acceleration_T(xT, vT, x_p, v_p, p: FlockParams, mask, width, has_pursuer=1.0):
    """Eq. (4)-(5) with sigmoid cut-offs of width ``width`` (m): the smooth relaxation.

    xT, vT (3, n); x_p, v_p (3,). Undirected graph only. Returns (3, n) m/s^2.
    """
    n = xT.shape[-1]
    r = xT[:, None, :] - xT[:, :, None]
    d2 = jnp.sum(r * r, axis=0)
    not_self = ~jnp.eye(n, dtype=bool)
    pair = not_self & mask[:, None] & mask[None, :]
    floor2 = (DISTANCE_FLOOR * p.R_safe) ** 2
    d = jnp.sqrt(jnp.where(pair, jnp.maximum(d2, floor2), 1.0))
    g = jnp.where(pair, jax.nn.sigmoid((p.R_com - d) / width), 0.0)
    w = g * p.k_s * (1.0 - p.R_safe**3 / d**3)
    spring = jnp.sum(w[None] * r, axis=-1)
    align = p.k_a * (jnp.einsum("ij,cj->ci", g, vT) - jnp.sum(g, axis=-1)[None] * vT)
    acc = spring + align + p.k_g * (p.v_d[:, None] - vT)
    rp = xT - x_p[:, None]
    rpdot = vT - v_p[:, None]
    dp2 = jnp.maximum(jnp.sum(rp * rp, axis=0), floor2)
    dp = jnp.sqrt(dp2)
    gate = (jax.nn.sigmoid((p.R_fear - dp) / width)
            * jax.nn.sigmoid(-jnp.sum(rp * rpdot, axis=0) / (width * 1.0)))
    acc = acc + has_pursuer * p.k_p * gate[None] * rp / (dp2 * dp)[None]
    return jnp.where(mask[None, :], acc, 0.0)


def _accel(cfg: GradientConfig, p, mask, has_pursuer):
    if cfg.relax_width > 0:
        return lambda x, v, xp, vp: soft_acceleration_T(x, v, xp, vp, p, mask, cfg.relax_width,
                                                         has_pursuer)

    # without a pursuer track, make_shooting_data puts it far outside R_fear: H = 0 exactly
    return lambda x, v, xp, vp: acceleration_T(x, v, xp, vp, p, mask, cfg.graph)


def _step_soft(xT, vT, xps, vp, acc, h, integrator):
    """One semi-implicit Euler or RK4 step with the relaxed acceleration (as step_T)."""
    if integrator == "euler":
        vT = vT + h * acc(xT, vT, xps, vp)
        return xT + h * vT, vT

    def f(x_, v_, off):
        return v_, acc(x_, v_, xps + off * vp, vp)

    k1x, k1v = f(xT, vT, 0.0)
    k2x, k2v = f(xT + 0.5 * h * k1x, vT + 0.5 * h * k1v, 0.5 * h)
    k3x, k3v = f(xT + 0.5 * h * k2x, vT + 0.5 * h * k2v, 0.5 * h)
    k4x, k4v = f(xT + h * k3x, vT + h * k3v, h)
    return (xT + h / 6.0 * (k1x + 2 * k2x + 2 * k3x + k4x),
            vT + h / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v))


def _segment(x0, v0, xp, p, mask, has_pursuer, cfg: GradientConfig):
    """Roll one segment: x0, v0 (n, 3), xp (K + 1, 3) -> predicted positions (K, n, 3)."""
    acc = _accel(cfg, p, mask, has_pursuer)
    h = cfg.dt / cfg.substeps

    def sample(carry, xp_pair):
        xT, vT = carry
        xa, xb = xp_pair
        vp = (xb - xa) / cfg.dt

        def sub(c, s):
            xT, vT = c
            xps = xa + (s * h) * vp
            if cfg.relax_width > 0:
                xT, vT = _step_soft(xT, vT, xps, vp, acc, h, cfg.integrator)
            else:
                xT, vT, _ = step_T(xT, vT, xps, vp, p, h, mask, cfg.graph, cfg.integrator)
            return (xT, vT), None

        (xT, vT), _ = jax.lax.scan(sub, (xT, vT), jnp.arange(cfg.substeps, dtype=xT.dtype))
        return (xT, vT), xT.T

    _, xs = jax.lax.scan(sample, (x0.T, v0.T), (xp[:-1], xp[1:]))
    return xs


#: Scale of the segment-start corrections z: x0 + Z_SCALE[0] z[:, 0], v0 + Z_SCALE[1] z[:, 1].
Z_SCALE = (0.1, 0.1)  # m, m/s


def residuals(phi, data: ShootingData, cfg: GradientConfig, z=None):
    """Weighted position residuals (S, K, n, 3), m; zero for padded birds and segments.

    z: optional (S, 2, n, 3) corrections of the segment-start positions and velocities (the
    free initial states of multiple shooting), in units of Z_SCALE.
    """
    p = to_params(phi, data.radii)
    x0, v0 = data.x0, data.v0
    if z is not None:
        x0 = x0 + Z_SCALE[0] * z[:, 0]
        v0 = v0 + Z_SCALE[1] * z[:, 1]
    pred = jax.vmap(lambda a, b, c: _segment(a, b, c, p, data.mask, data.has_pursuer, cfg))(
        x0, v0, data.x_p)
    w = (data.seg_w[:, None, None, None] * data.mask[None, None, :, None]).astype(pred.dtype)
    return (pred - data.x_obs) * jnp.sqrt(w)


def _count(data: ShootingData):
    K = data.x_obs.shape[1]
    return jnp.sum(data.seg_w) * jnp.sum(data.mask) * K * 3


def loss_fn(phi, data: ShootingData, cfg: GradientConfig, z=None):
    """Mean squared position error over the segments, m^2."""
    r = residuals(phi, data, cfg, z)
    return jnp.sum(r * r) / jnp.maximum(_count(data), 1.0)


def _segment_jacobians(phi, z, data: ShootingData, cfg: GradientConfig):
    """Per-segment residuals r (S, M) and Jacobians J_phi (S, M, 7), J_z (S, M, 6n)."""
    S, n = data.x0.shape[0], data.x0.shape[1]
    w_bird = data.mask.astype(phi.dtype)[None, :, None]

    def seg_res(ph, zs, x0, v0, xp, xo, w):
        p = to_params(ph, data.radii)
        pred = _segment(x0 + Z_SCALE[0] * zs[0], v0 + Z_SCALE[1] * zs[1], xp, p, data.mask,
                        data.has_pursuer, cfg)
        return ((pred - xo) * jnp.sqrt(w * w_bird)).reshape(-1)

    args = (data.x0, data.v0, data.x_p, data.x_obs, data.seg_w)
    r = jax.vmap(seg_res, in_axes=(None, 0, 0, 0, 0, 0, 0))(phi, z, *args)
    Jp, Jz = jax.vmap(jax.jacfwd(seg_res, argnums=(0, 1)), in_axes=(None, 0, 0, 0, 0, 0, 0))(
        phi, z, *args)
    return r, Jp, Jz.reshape(S, r.shape[1], 6 * n)


def _schur(Jp, Jz, r, lam):
    """Damped Gauss-Newton step of the block system (gains shared, initial states per
    segment) by the Schur complement; also the undamped reduced matrix for the covariance."""
    m = Jz.shape[-1]
    eye = jnp.eye(m, dtype=Jz.dtype)
    A = jnp.einsum("smi,smj->sij", Jz, Jz)
    B = jnp.einsum("smi,smj->sij", Jz, Jp)
    Hpp = jnp.einsum("smi,smj->ij", Jp, Jp)
    gp = jnp.einsum("smi,sm->i", Jp, r)
    gz = jnp.einsum("smi,sm->si", Jz, r)
    ridge = 1e-9 * (jnp.trace(A, axis1=1, axis2=2)[:, None, None] / m + 1e-12) * eye[None]
    Ad = A + lam * jnp.einsum("sii,ij->sij", A, eye) + ridge
    Y = jnp.linalg.solve(Ad, jnp.concatenate([B, gz[..., None]], axis=-1))
    Hd = Hpp + lam * jnp.diag(jnp.diag(Hpp))
    Hred = Hd - jnp.einsum("sij,sik->jk", B, Y[..., :-1])
    gred = gp - jnp.einsum("sij,si->j", B, Y[..., -1])
    dphi = jnp.linalg.solve(Hred, gred)
    dz = Y[..., -1] - jnp.einsum("sij,j->si", Y[..., :-1], dphi)
    Y0 = jnp.linalg.solve(A + ridge, B)
    H0 = Hpp - jnp.einsum("sij,sik->jk", B, Y0)
    return dphi, dz, H0


def fit(phi0, data: ShootingData, cfg: GradientConfig) -> FitResult:
    """Fit one flock: Adam (clipped, cosine decay) on the gains, then Levenberg-Marquardt.

    Adam (optax) minimises the shooting loss over phi with the observed segment-start states.
    The LM refinement (``cfg.polish`` iterations) then minimises it jointly over phi and the
    segment-start corrections z when ``cfg.free_initial`` (a bundle adjustment: the shared
    gains are solved through the Schur complement of the per-segment blocks), else over phi
    alone. The covariance of phi is the Gauss-Newton one at the optimum, with z marginalised.

    Args:
      phi0: (7,) initial log-gains and v_d (``from_params``).
      data: ShootingData of one flock. cfg: GradientConfig (static).

    Returns:
      FitResult.
    """
    sched = optax.cosine_decay_schedule(cfg.lr, max(cfg.steps, 1), alpha=0.02)
    opt = optax.chain(optax.clip_by_global_norm(cfg.clip), optax.adam(sched))
    S, n = data.x0.shape[0], data.x0.shape[1]
    vg = jax.value_and_grad(loss_fn)

    def step(carry, _):
        phi, state = carry
        loss, g = vg(phi, data, cfg)
        upd, state = opt.update(g, state, phi)
        return (optax.apply_updates(phi, upd), state), loss

    (phi, _), curve = jax.lax.scan(step, (phi0, opt.init(phi0)), None, length=cfg.steps)
    z = jnp.zeros((S, 2, n, 3), phi.dtype)

    def cost(ph, zz):
        rr = residuals(ph, data, cfg, zz if cfg.free_initial else None)
        return jnp.sum(rr * rr)

    def lm(carry, _):
        phi, z, lam = carry
        r, Jp, Jz = _segment_jacobians(phi, z, data, cfg)
        if cfg.free_initial:
            dphi, dz, _ = _schur(Jp, Jz, r, lam)
            z_new = z - dz.reshape(z.shape)
        else:
            H = jnp.einsum("smi,smj->ij", Jp, Jp)
            g = jnp.einsum("smi,sm->i", Jp, r)
            dphi = jnp.linalg.solve(H + lam * jnp.diag(jnp.diag(H) + 1e-12), g)
            z_new = z
        phi_new = phi - dphi
        c_new = cost(phi_new, z_new)
        better = jnp.isfinite(c_new) & (c_new < jnp.sum(r * r))
        phi = jnp.where(better, phi_new, phi)
        z = jnp.where(better, z_new, z)
        lam = jnp.where(better, lam * 0.3, lam * 10.0)
        return (phi, z, lam), None

    if cfg.polish > 0:
        (phi, z, _), _ = jax.lax.scan(lm, (phi, z, jnp.asarray(1e-3, phi.dtype)), None,
                                      length=cfg.polish)
    r, Jp, Jz = _segment_jacobians(phi, z, data, cfg)
    if cfg.free_initial:
        _, _, H = _schur(Jp, Jz, r, 0.0)
        n_free = 7.0 + jnp.sum(data.seg_w > 0) * 6.0 * jnp.sum(data.mask)
    else:
        H = jnp.einsum("smi,smj->ij", Jp, Jp)
        n_free = 7.0
    N = _count(data)
    rss = jnp.sum(r * r)
    s2 = rss / jnp.maximum(N - n_free, 1.0)
    cov = s2 * jnp.linalg.pinv(H)
    se_phi = jnp.sqrt(jnp.maximum(jnp.diag(cov), 0.0))
    scale = jnp.concatenate([jnp.exp(phi[:4]), jnp.ones(3, phi.dtype)])
    return FitResult(phi=phi, loss=rss / jnp.maximum(N, 1.0), loss_curve=curve,
                     stderr=se_phi * scale, cov_phi=cov, n_resid=N, fisher=H)


@functools.partial(jax.jit, static_argnames=("cfg",))
def fit_jit(phi0, data: ShootingData, cfg: GradientConfig) -> FitResult:
    """``fit`` compiled."""
    return fit(phi0, data, cfg)


@functools.partial(jax.jit, static_argnames=("cfg",))
def fit_batch(phi0, data: ShootingData, cfg: GradientConfig) -> FitResult:
    """``fit`` vmapped over a leading axis of phi0 (B, 7) and every leaf of data: B flocks at
    once, one compile. Flocks must share (S, K, n) (pad birds with the mask, segments with
    seg_w = 0)."""
    return jax.vmap(fit, in_axes=(0, 0, None))(phi0, data, cfg)


def stack(datas) -> ShootingData:
    """Stack ShootingData of equal shapes along a new leading axis (for fit_batch)."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack(a), *datas)


def make_shooting_data(x, dt, x_p=None, segment: int = 10, stride: Optional[int] = None,
                       smoothing: Smoothing | None = None, radii=None, mask=None,
                       v=None, dtype=None) -> ShootingData:
    """Cut (T, n, 3) tracks into multiple-shooting segments.

    Args:
      x: (T, n, 3) bird positions, m, every dt s. x_p: (T, 3) pursuer positions or None.
      segment: K, samples per segment. stride: samples between segment starts (default K).
      smoothing: how the segment-start velocities (and, if smoothing, positions) are estimated.
      radii: (R_safe, R_com, R_fear, R_agg), m (default Table I).
      mask: (n,) bool real birds (default all). v: optional measured (T, n, 3) velocities.

    Returns:
      ShootingData (NumPy-backed jnp arrays of ``dtype``).
    """
    x = np.asarray(x, float)
    T, n, _ = x.shape
    K = int(segment)
    stride = K if stride is None else int(stride)
    if K < 1 or stride < 1:
        raise TrackError(f"segment and stride must be >= 1, got {K}, {stride}")
    xs, vs, _, h = derivatives(x, dt, smoothing)
    if v is not None:
        vs = np.asarray(v, float)
    if smoothing is None or smoothing.window is None:
        xs = x
    starts = np.arange(h, T - K - h, stride)  # derivatives need h samples either side
    if starts.size < 1:
        raise TrackError(f"track too short ({T} samples) for segments of {K} samples")
    idx = starts[:, None] + np.arange(1, K + 1)[None]
    if x_p is None:
        xp = np.full((T, 3), 1e7)  # far outside R_fear: H = 0 exactly
    else:
        # the model moves the pursuer linearly between samples, so its velocity is a
        # difference of two samples: smooth noisy pursuer tracks first (with noise of 0.1 m at
        # 0.1 s sampling that velocity would be off by ~1.4 m/s and flip eq. 5's approach gate)
        xp = np.asarray(x_p, float)
        if smoothing is not None and smoothing.window is not None:
            xp = derivatives(xp, dt, smoothing)[0]
    pidx = starts[:, None] + np.arange(0, K + 1)[None]
    radii = (PAPER_TABLE_I["R_safe"], PAPER_TABLE_I["R_com"], PAPER_TABLE_I["R_fear"],
             PAPER_TABLE_I["R_agg"]) if radii is None else radii
    mask = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
    dtype = dtype or (jnp.float64 if jax.config.jax_enable_x64 else jnp.float32)
    A = lambda a: jnp.asarray(a, dtype)  # noqa: E731
    return ShootingData(x0=A(xs[starts]), v0=A(vs[starts]), x_obs=A(x[idx]), x_p=A(xp[pidx]),
                        mask=jnp.asarray(mask), seg_w=A(np.ones(starts.size)),
                        radii=A(np.asarray(radii, float)),
                        has_pursuer=A(0.0 if x_p is None else 1.0))


def bootstrap_segments(key, phi0, data: ShootingData, cfg: GradientConfig, n_boot: int = 16):
    """Bootstrap over segments: refit with segment weights resampled (multinomial counts).

    Returns (n_boot, 7) phi estimates (vmapped; one compile).
    """
    S = data.seg_w.shape[0]
    keys = jax.random.split(key, n_boot)

    def weights(k):
        idx = jax.random.randint(k, (S,), 0, S)
        return jnp.zeros(S, data.seg_w.dtype).at[idx].add(1.0) * data.seg_w

    ws = jax.vmap(weights)(keys)
    datas = jax.vmap(lambda w: data.replace(seg_w=w))(ws)
    phis = jnp.broadcast_to(phi0, (n_boot,) + phi0.shape)
    return fit_batch(phis, datas, cfg).phi
