"""Independent, slow NumPy references of the paper's equations (plain loops, float64).

Written from the paper, not from jaxflock's code: the tests compare the two on random states.
"""
from __future__ import annotations

import numpy as np

DISTANCE_FLOOR = 1e-2  # documented model choice: distances floored at 1 % of R_safe


def neighbours(x, R_com, mask=None, knn=None, symmetric=False):
    """Eq. (1)-(2): list of J_i. Metric (undirected) or the knn nearest within R_com;
    ``symmetric``: j in J_i if j is in i's knn list or i in j's."""
    n = len(x)
    mask = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
    J = []
    for i in range(n):
        cand = []
        if mask[i]:
            for j in range(n):
                if j != i and mask[j]:
                    d2 = float(np.sum((x[j] - x[i]) ** 2))
                    if d2 <= R_com**2:
                        cand.append((d2, j))
        cand.sort()
        if knn is not None:
            cand = cand[:knn]
        J.append([j for _, j in cand])
    if symmetric:
        J = [sorted(set(J[i]) | {j for j in range(n) if i in J[j]}) for i in range(n)]
    return J


def evasion(x_i, v_i, x_p, v_p, R_fear, R_safe):
    """Eq. (5) for one bird."""
    r = x_i - x_p
    rdot = v_i - v_p
    d = np.sqrt(np.sum(r * r))
    if d < R_fear and float(r @ rdot) < 0:
        d = max(d, DISTANCE_FLOOR * R_safe)
        return r / d**3
    return np.zeros(3)


def acceleration(x, v, x_p, v_p, p: dict, mask=None, knn=None, symmetric=False):
    """Eq. (4) with eq. (5). x, v (n, 3); p a dict of FlockParams fields; x_p None: no pursuer."""
    x = np.asarray(x, float)
    v = np.asarray(v, float)
    n = len(x)
    mask = np.ones(n, bool) if mask is None else np.asarray(mask, bool)
    J = neighbours(x, p["R_com"], mask, knn, symmetric)
    out = np.zeros((n, 3))
    v_d = np.asarray(p["v_d"], float)
    for i in range(n):
        if not mask[i]:
            continue
        a = np.zeros(3)
        for j in J[i]:
            r_ij = x[j] - x[i]
            d = max(np.sqrt(np.sum(r_ij**2)), DISTANCE_FLOOR * p["R_safe"])
            a += p["k_s"] * (1 - p["R_safe"] ** 3 / d**3) * r_ij
            a += p["k_a"] * (v[j] - v[i])
        a += p["k_g"] * (v_d - v[i])
        if x_p is not None:  # x_p, v_p (3,) or (k, 3): k pursuers, their terms summed
            for xp, vp in zip(np.asarray(x_p, float).reshape(-1, 3),
                              np.asarray(v_p, float).reshape(-1, 3)):
                a += p["k_p"] * evasion(x[i], v[i], xp, vp, p["R_fear"], p["R_safe"])
        out[i] = a
    return out


def euler_rollout(x, v, p, steps, dt, x_p=None, v_p=None):
    """Semi-implicit Euler of eq. (4), pursuer at constant velocity (CONTRACT.md)."""
    x = np.array(x, float)
    v = np.array(v, float)
    x_p = None if x_p is None else np.array(x_p, float)
    for _ in range(steps):
        v = v + dt * acceleration(x, v, x_p, v_p, p)
        x = x + dt * v
        if x_p is not None:
            x_p = x_p + dt * np.asarray(v_p, float)
    return x, v


def centroid_radius(x):
    """Eq. (3)."""
    cg = x.mean(0)
    return cg, float(np.max(np.linalg.norm(x - cg, axis=1)))


def n_components(x, R_com):
    """Connected components of the R_com graph by depth-first search."""
    n = len(x)
    seen = [False] * n
    count = 0
    for s in range(n):
        if seen[s]:
            continue
        count += 1
        stack = [s]
        seen[s] = True
        while stack:
            i = stack.pop()
            for j in range(n):
                if not seen[j] and np.sum((x[i] - x[j]) ** 2) <= R_com**2:
                    seen[j] = True
                    stack.append(j)
    return count


# --- evasion-response models (jaxflock/response.py), written from their definitions -----------

def evasion_saturated(x_i, v_i, x_p, v_p, k_p, R_fear, R_safe, a_max):
    """k_p H of eq. (5), shortened to length a_max when it is longer."""
    a = k_p * evasion(x_i, v_i, x_p, v_p, R_fear, R_safe)
    norm = np.sqrt(np.sum(a * a))
    return a * (a_max / norm) if norm > a_max else a


def evasion_smooth(x_i, v_i, x_p, v_p, k_p, R_fear, R_safe, width, rate_width):
    """k_p r/||r||^3 times logistic fall-offs at R_fear (width, m) and at zero range rate
    (rate_width, m/s), with eq. (5)'s distance floor."""
    r = x_i - x_p
    d = max(np.sqrt(np.sum(r * r)), DISTANCE_FLOOR * R_safe)
    rate = float(r @ (v_i - v_p)) / d

    def logistic(z):
        return 1.0 / (1.0 + np.exp(-z))

    return k_p * logistic((R_fear - d) / width) * logistic(-rate / rate_width) * r / d**3


def evasion_heterogeneous(x_i, v_i, x_p, v_p, k_p, R_fear, R_safe, k_mult, R_mult):
    """Eq. (5) with this bird's k_p * k_mult and R_fear * R_mult."""
    return k_p * k_mult * evasion(x_i, v_i, x_p, v_p, R_fear * R_mult, R_safe)


def evasion_escape(x_i, v_i, x_p, v_p, k_p, R_fear, R_safe, R_esc, esc_width, esc_time,
                   a_esc):
    """Where eq. (5) acts: the push k_p r/||r||^3 scaled by (1 - b) and a vertical a_esc b
    (up when the bird is above the pursuer, else down), b = clip((R_esc + esc_time * closing
    speed - ||r||) / esc_width, 0, 1)."""
    r = x_i - x_p
    rdot = v_i - v_p
    d = np.sqrt(np.sum(r * r))
    if not (d < R_fear and float(r @ rdot) < 0):
        return np.zeros(3)
    d = max(d, DISTANCE_FLOOR * R_safe)
    closing = max(0.0, -float(r @ rdot) / d)
    b = min(1.0, max(0.0, (R_esc + esc_time * closing - d) / esc_width))
    a = k_p * (1.0 - b) * r / d**3
    a[2] += b * a_esc * (1.0 if r[2] > 0 else -1.0)
    return a


def delayed_pursuer(history, t_index, delay_steps):
    """The pursuer state the birds see at step t_index: the one delay_steps earlier, or the
    first recorded one before the start (history[k] = state at step k; the pursuer hovered at its
    start position before t = 0, so its velocity there is zero)."""
    k = t_index - delay_steps
    if k < 0:
        x0, _ = history[0]
        return x0, np.zeros(3)
    return history[k]


def wind_velocity(speed, heading_deg):
    """(north, east, up) components of a wind blowing towards heading_deg (clockwise from N)."""
    h = np.radians(heading_deg)
    return np.array([speed * np.cos(h), speed * np.sin(h), 0.0])


def euler_rollout_wind(x, v, p, steps, dt, x_p, v_p, w):
    """Semi-implicit Euler of eq. (4) with air-relative velocities: positions advance with
    v + w, the pursuer with v_p + w."""
    x = np.array(x, float)
    v = np.array(v, float)
    x_p = np.array(x_p, float)
    for _ in range(steps):
        v = v + dt * acceleration(x, v, x_p, v_p, p)
        x = x + dt * (v + w)
        x_p = x_p + dt * (np.asarray(v_p, float) + w)
    return x, v, x_p


def break_through(a, v_d, stress_i, s_th, s_w, a_bolt):
    """A bird's response ``a`` under stress: (1 - b) a + b a_bolt v_hat, b = clip((s - s_th) /
    s_w, 0, 1), v_hat the horizontal unit vector of v_d."""
    b = min(1.0, max(0.0, (stress_i - s_th) / s_w))
    h = np.hypot(v_d[0], v_d[1])
    ahead = np.array([v_d[0] / h, v_d[1] / h, 0.0]) if h > 0 else np.zeros(3)
    return (1.0 - b) * np.asarray(a, float) + b * a_bolt * ahead


def evasion_stress(x_i, v_i, x_p, v_p, k_p, R_fear, R_safe, stress_i, s_th, s_w, a_bolt,
                   v_d=(1.0, 0.0, 0.0)):
    """``stress``: eq. (5) under the break-through (``break_through``)."""
    a = k_p * evasion(x_i, v_i, x_p, v_p, R_fear, R_safe)
    return break_through(a, v_d, stress_i, s_th, s_w, a_bolt)


def stress_step(stress, x, x_p, R_fear, tau_s, dt):
    """s + dt (1[||x_i - x_p|| < R_fear] - s / tau_s), per bird."""
    near = np.linalg.norm(x - x_p[None, :], axis=1) < R_fear
    return stress + dt * (near.astype(float) - stress / tau_s)
