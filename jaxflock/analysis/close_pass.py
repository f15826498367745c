"""A close pass: a pursuer flies by a relaxed flock a few metres from its nearest bird, and the
birds respond under eq. (5) (``paper``) and under the ``escape`` model (the push fades into a
climb or dive inside R_esc, then the bird rejoins the flock).

``run`` flies the pass under each model and returns each bird's track; ``figure`` draws the
altitude and lateral displacement of the birds against time, one panel per model.
"""
from __future__ import annotations

import numpy as np

__all__ = ["run", "figure"]


def run(kinds=("paper", "escape"), n: int = 16, miss: float = 4.0, speed: float = 3.0,
        t: float = 40.0, dt: float = 0.05, record_every: int = 10, seed: int = 0,
        overrides: dict | None = None) -> dict:
    """Fly the pass under each response model of ``kinds``.

    The flock (Table I, v_d = 1 m/s north) is a relaxed dense patch of ``n`` birds; the pursuer
    starts 30 m behind the flock's centroid, ``miss`` metres east of its easternmost bird, at the
    flock's altitude, and flies north at ``speed`` m/s: it overtakes the flock (closing while
    behind it) and recedes ahead of it.

    Returns {"t": (T,), "x_p": (T, 3), kind: {"x": (T, n, 3)}} with positions in metres.
    """
    import jax
    import jax.numpy as jnp

    from jaxflock import flocks
    from jaxflock import response as rsp
    from jaxflock.integrate import flock_rollout
    from jaxflock.params import FlockParams

    p = FlockParams.paper()
    x0, mask = flocks.dense(n, float(p.R_safe))
    x0 = flocks.perturb(jax.random.PRNGKey(seed), x0, mask, sigma=0.5)
    x0, v0 = flocks.relax(x0, mask, p)  # centred on the origin, velocities v_d
    x0, v0 = np.asarray(x0, float), np.asarray(v0, float)
    east = float(x0[np.asarray(mask), 1].max())
    x_p0 = np.array([-30.0, east + miss, 0.0])
    v_p = np.array([speed, 0.0, 0.0])
    steps = int(round(t / dt))
    chunks = steps // record_every
    rp = rsp.ResponseParams.defaults(**(overrides or {}))
    out: dict = {"t": np.arange(chunks + 1) * record_every * dt,
                 "x_p": x_p0[None, :] + np.outer(np.arange(chunks + 1) * record_every * dt, v_p)}
    for kind in kinds:
        resp = rsp.make(kind, rp, jax.random.PRNGKey(seed), mask)
        x, v = jnp.asarray(x0), jnp.asarray(v0)
        xs = [np.asarray(x)]
        for c in range(chunks):
            x_p = jnp.asarray(x_p0 + v_p * c * record_every * dt)
            x, v = flock_rollout(x, v, p, steps=record_every, dt=dt, x_p=x_p,
                                 v_p=jnp.asarray(v_p), mask=jnp.asarray(mask), response=resp)
            xs.append(np.asarray(x))
        out[kind] = {"x": np.stack(xs)[:, np.asarray(mask)]}
    return out


def figure(result: dict, path: str, R_esc: float | None = None) -> str:
    """Altitude (top) and eastward displacement from the start (bottom) of every bird against
    time, one column per model; the pursuer's closest approach marked. Writes ``path``."""
    import matplotlib
    import matplotlib.pyplot as plt

    from jaxflock.analysis.common import save_figure

    matplotlib.use("Agg", force=False)
    kinds = [k for k in result if k not in ("t", "x_p")]
    fig, axes = plt.subplots(2, len(kinds), figsize=(5.2 * len(kinds), 6.0), sharex=True,
                             squeeze=False)
    t = result["t"]
    for j, kind in enumerate(kinds):
        x = result[kind]["x"]
        d = np.linalg.norm(x - result["x_p"][:, None, :], axis=2).min(axis=1)
        t_close = t[int(np.argmin(d))]
        for ax, comp, label in ((axes[0, j], 2, "altitude (m)"),
                                (axes[1, j], 1, "eastward displacement (m)")):
            ax.plot(t, x[:, :, comp] - x[0, :, comp], lw=0.8, color="tab:blue", alpha=0.7)
            ax.axvline(t_close, color="tab:red", ls="--", lw=0.8,
                       label=f"closest pass, {d.min():.1f} m")
            ax.set_ylabel(label)
            ax.grid(alpha=0.3)
        axes[0, j].set_title(f"response = {kind}")
        axes[0, j].legend(loc="best", fontsize=8)
        axes[1, j].set_xlabel("time (s)")
    title = "A pursuer overtaking the flock a few metres off its flank"
    if R_esc is not None:
        title += f" (R_esc = {R_esc:g} m)"
    return save_figure(fig, path, title)
