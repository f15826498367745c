"""A batched NumPy implementation of eq. (4)-(5) and the semi-implicit Euler step: the baseline
every benchmark ratio is quoted against. Broadcasting over the batch, no Python loop over
scenarios or birds. x, v: (B, n, 3); x_p, v_p: (B, 3); params as floats.
"""
import numpy as np


def acceleration(x, v, x_p, v_p, k_s, k_a, k_g, k_p, R_safe, R_com, R_fear, v_d, floor=1e-2):
    r = x[:, None, :, :] - x[:, :, None, :]  # (B, i, j, 3): x_j - x_i
    d2 = np.einsum("bijc,bijc->bij", r, r)
    n = x.shape[1]
    valid = (d2 <= R_com * R_com) & ~np.eye(n, dtype=bool)[None]
    d = np.sqrt(np.maximum(d2, (floor * R_safe) ** 2))
    w = np.where(valid, k_s * (1.0 - R_safe**3 / d**3), 0.0)
    spring = np.einsum("bij,bijc->bic", w, r)
    a = valid.astype(x.dtype)
    align = k_a * (np.einsum("bij,bjc->bic", a, v) - a.sum(-1)[..., None] * v)
    rp = x - x_p[:, None, :]
    dp2 = np.einsum("bic,bic->bi", rp, rp)
    closing = np.einsum("bic,bic->bi", rp, v - v_p[:, None, :]) < 0
    on = (dp2 < R_fear * R_fear) & closing
    dp = np.sqrt(np.maximum(dp2, (floor * R_safe) ** 2))
    H = np.where(on[..., None], rp / dp[..., None] ** 3, 0.0)
    return spring + align + k_g * (v_d - v) + k_p * H


def euler_step(x, v, x_p, v_p, dt, **p):
    v = v + dt * acceleration(x, v, x_p, v_p, **p)
    x = x + dt * v
    return x, v, x_p + dt * v_p


def rollout(x, v, x_p, v_p, steps, dt, **p):
    for _ in range(steps):
        x, v, x_p = euler_step(x, v, x_p, v_p, dt, **p)
    return x, v
