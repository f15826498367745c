"""Figures of a run, for Python and for the command line.

Every function takes ``ax=None`` (draw on your Axes, or a new figure when None), returns the
matplotlib Figure, and saves it only when given ``path`` (PNG). None of them changes the
matplotlib backend: in Jupyter the figures show inline; the ``jaxflock`` command selects the
non-interactive Agg backend itself. ``herding_animation`` writes a GIF (or an MP4 where ffmpeg
exists) and returns its path.

Python::

    import jax
    from jaxflock import plot, presets
    from jaxflock.herding import herd_jit

    scen, cfg, info = presets.build("paper-fig17")
    summary, traj = herd_jit(jax.random.PRNGKey(0), scen, cfg)
    fig = plot.herding_figure(traj, scen, summary=summary)      # top view and radius
    plot.herding_animation(traj, scen, "fig17.gif", summary=summary)

Axes: north-east-up (m); the top views draw east across and north up.
"""
from __future__ import annotations

import os

import numpy as np

from jaxflock.fsio import save_figure

__all__ = ["flock_figure", "herding_figure", "herding_animation", "plot_spectrum"]


def _pyplot():
    """matplotlib.pyplot, imported on first use (matplotlib is heavy); the backend is left as
    it is."""
    import matplotlib.pyplot as plt

    return plt


def _finish(fig, path, dpi):
    """Save ``fig`` to ``path`` (its folder made) and release it from pyplot; no path: keep it."""
    if path is None:
        return fig
    plt = _pyplot()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    save_figure(fig, path, dpi=dpi)  # atomically: a killed run leaves no half-written PNG
    plt.close(fig)
    return fig


def flock_figure(t, x=None, mask=None, path=None, R_F=None, title="flock", ax=None):
    """Top view of a flock-only rollout (snapshots, CG track) and its radius against time.

    Args:
      t: (R,) s, or a ``jaxflock.Trajectory`` (then ``x`` is taken from it).
      x: (R, n, 3) m; mask: (n,) bool (None: every bird); R_F: (R,) radius in m (eq. 3) or None
        (computed).
      path: PNG to write (None: only return the figure).
      ax: a pair of Axes (top view, radius) to draw on; None: a new figure.
    Returns:
      the matplotlib Figure.
    """
    plt = _pyplot()
    if x is None and hasattr(t, "x"):
        t, x = t.t, t.x
    t = np.asarray(t)
    x = np.asarray(x)
    mask = np.ones(x.shape[1], bool) if mask is None else np.asarray(mask, bool)
    x = x[:, mask]
    cg = x.mean(1)
    if ax is None:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5),
                                      gridspec_kw=dict(width_ratios=[1.6, 1]))
    else:
        ax, ax2 = ax
        fig = ax.figure
    for k in np.linspace(0, len(t) - 1, 6).astype(int):
        ax.plot(x[k, :, 1], x[k, :, 0], "o", ms=3, label=f"t = {t[k]:.0f} s")
    ax.plot(cg[:, 1], cg[:, 0], "k--", lw=0.8, label="CG track")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="datalim")
    ax.legend(fontsize=7)
    ax.set_title(f"{title}: top view")
    if R_F is None:
        R_F = np.max(np.linalg.norm(x - cg[:, None], axis=-1), axis=1)
    ax2.plot(t, np.asarray(R_F))
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("flock radius R_F (m)")
    ax2.set_title("radius (eq. 3)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    return _finish(fig, path, 110)


def _herding_arrays(traj, mask):
    valid = np.asarray(traj["valid"], bool)
    t = np.asarray(traj["t"])[valid]
    x = np.asarray(traj["x"])[valid][:, np.asarray(mask, bool)]
    x_p = np.asarray(traj["x_ps"] if "x_ps" in traj else np.asarray(traj["x_p"])[:, None])[valid]
    return t, x, x_p  # x_p (R, k, 3): every pursuer


def _geometry(scenario, summary, mask, R_PZ, R_div, side, v_d):
    """(mask, R_PZ, R_div, side, v_d) from a Scenario and the run's summary, where not given.

    ``scenario`` may be a ``Scenario`` or (the older form) the bird mask itself."""
    if scenario is not None and not hasattr(scenario, "mask"):
        mask = scenario if mask is None else mask
        scenario = None
    if scenario is not None:
        mask = scenario.mask if mask is None else mask
        R_PZ = float(np.asarray(scenario.herd.R_PZ)) if R_PZ is None else R_PZ
        if R_div is None:
            R_div = float(np.asarray(scenario.herd.R_PZ) + np.asarray(scenario.herd.s))
        v_d = np.asarray(scenario.flock.v_d, float) if v_d is None else v_d
    if side is None and summary is not None:
        side = float(np.asarray(summary["side"]))
    missing = [k for k, v in dict(mask=mask, R_PZ=R_PZ, R_div=R_div, v_d=v_d).items() if v is None]
    if missing:
        raise TypeError(f"give the Scenario, or {', '.join(missing)}")
    side = 1.0 if side is None or not np.isfinite(side) or side == 0 else float(side)
    return np.asarray(mask, bool), float(R_PZ), float(R_div), side, np.asarray(v_d, float)


def _pz_axes(ax, R_PZ, R_div, side, v_d, line_length=2000.0):
    vd = np.asarray(v_d, float)
    vh = vd / max(np.linalg.norm(vd[:2]), 1e-12)
    vp = np.cross([0.0, 0.0, 1.0], vh)
    a = np.linspace(0, 2 * np.pi, 200)
    ax.fill(R_PZ * np.sin(a), R_PZ * np.cos(a), color="tab:red", alpha=0.15, lw=0)
    ax.plot(R_PZ * np.sin(a), R_PZ * np.cos(a), color="tab:red", lw=1, label="PZ")
    xd = side * R_div * vp
    # the chosen locus (a vertical line: a point in top view) and the line through it along v_d
    ax.plot([xd[1]], [xd[0]], "r*", ms=11, label="x_div locus")
    L = line_length
    ax.plot([xd[1] - L * vh[1], xd[1] + L * vh[1]], [xd[0] - L * vh[0], xd[0] + L * vh[0]],
            color="tab:red", ls=":", lw=0.8, label="line through x_div || v_d")


def _default_title(summary):
    if summary is None:
        return "herding"
    hd = float(np.asarray(summary["herding_distance_m"]))
    return "herding" + (f", herding distance {hd:.0f} m" if np.isfinite(hd) else ", failed")


def herding_figure(traj, scenario=None, path=None, *, summary=None, mask=None, R_PZ=None,
                   R_div=None, side=None, v_d=None, title=None, n_snap=6, ax=None):
    """Fig. 16 style: (a) top view, snapshots, CG track dashed, PZ, chosen x_div locus, pursuer
    path; (b) flock radius (eq. 3) against time. East is horizontal, north vertical.

    Args:
      traj: the trajectory dict of ``jaxflock.herding.herd`` / ``herd_jit`` (t, x, x_ps,
        valid; JAX or NumPy arrays).
      scenario: the run's ``Scenario`` (gives the bird mask, R_PZ, R_div = R_PZ + s, v_d), or
        the bird mask (then give R_PZ, R_div, v_d).
      path: PNG to write (None: only return the figure).
      summary: the run's summary dict (gives the chosen locus ``side`` and the title's
        herding distance).
      mask, R_PZ, R_div, side, v_d: override what the scenario and summary give.
      ax: one Axes (the top view only) or a pair (top view, radius); None: a new figure.
    Returns:
      the matplotlib Figure.
    """
    plt = _pyplot()
    mask, R_PZ, R_div, side, v_d = _geometry(scenario, summary, mask, R_PZ, R_div, side, v_d)
    title = _default_title(summary) if title is None else title
    t, x, x_p = _herding_arrays(traj, mask)
    cg = x.mean(1)
    R_F = np.max(np.linalg.norm(x - cg[:, None], axis=-1), axis=1)
    if ax is None:
        fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.5),
                                      gridspec_kw=dict(width_ratios=[1.5, 1]))
    elif isinstance(ax, (list, tuple, np.ndarray)):
        ax, ax2 = ax
        fig = ax.figure
    else:
        fig, ax2 = ax.figure, None
    _pz_axes(ax, R_PZ, R_div, side, v_d)
    k_p = x_p.shape[1]
    for i in range(k_p):
        ax.plot(x_p[:, i, 1], x_p[:, i, 0], color=f"{0.35 + 0.4 * i / max(k_p - 1, 1):.2f}",
                lw=0.6, label="pursuer path" if k_p == 1 else f"pursuer {i + 1} path")
    ax.plot(cg[:, 1], cg[:, 0], "k--", lw=1.0, label="CG track")
    for j, k in enumerate(np.linspace(0, len(t) - 1, n_snap).astype(int)):
        col = plt.cm.viridis(j / max(n_snap - 1, 1))
        ax.plot(x[k, :, 1], x[k, :, 0], "o", ms=3, color=col, label=f"t = {t[k]:.0f} s")
        ax.plot(x_p[k, :, 1], x_p[k, :, 0], "^", ms=6, color=col, mec="k", mew=0.5, ls="none")
    lo = np.minimum(x[..., :2].reshape(-1, 2).min(0), [-R_PZ, -R_PZ]) - 20
    hi = np.maximum(x[..., :2].reshape(-1, 2).max(0), [R_PZ, R_PZ]) + 20
    ax.set_xlim(min(lo[1], -R_div - 20), max(hi[1], R_div + 20))
    ax.set_ylim(lo[0], hi[0])
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    # lateral axis stretched (not equal aspect): the 30 m deviation is what matters
    ax.legend(fontsize=6.5, loc="best")
    ax.set_title(f"(a) {title}: snapshots (birds o, pursuer ^; east stretched)", fontsize=10)
    if ax2 is not None:
        ax2.plot(t, R_F)
        ax2.set_xlabel("t (s)")
        ax2.set_ylabel("flock radius R_F (m)")
        ax2.set_title("(b) flock radius (eq. 3)")
        ax2.set_ylim(0, max(R_F.max() * 1.15, 1.0))
        ax2.grid(alpha=0.3)
    fig.tight_layout()
    return _finish(fig, path, 110)


def _view(points, margin=0.15, least=60.0):
    """(centre east, centre north, half width) of a square view holding ``points`` ((m, 2)
    north-east), ``margin`` of its size around them, at least ``least`` m across."""
    lo, hi = points.min(0), points.max(0)
    c = (lo + hi) / 2
    half = max(float((hi - lo).max()) * (1 + 2 * margin) / 2, least / 2)
    return c[1], c[0], half


def herding_animation(traj, scenario=None, path=None, *, summary=None, mask=None, R_PZ=None,
                      R_div=None, side=None, v_d=None, title=None, frames=150, fps=15,
                      window=60.0, ax=None):
    """Animation of a herding run in top view: the birds, the pursuer(s) and their recent
    trail, the CG track up to the current frame, the PZ, the chosen x_div locus, a legend, a
    title and the time. The view follows the flock and always keeps the PZ in it (a square at
    least ``window`` m across).

    Args: as ``herding_figure``; ``path``: ``.gif`` (Pillow) or ``.mp4`` (needs ffmpeg);
      ``frames``: at most this many frames, evenly spaced over the run; ``fps``: frames per
      second.
    Returns:
      ``path`` once written; without ``path`` the ``matplotlib.animation.FuncAnimation`` (in
      Jupyter: ``IPython.display.HTML(anim.to_jshtml())``).
    """
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation

    mask, R_PZ, R_div, side, v_d = _geometry(scenario, summary, mask, R_PZ, R_div, side, v_d)
    title = _default_title(summary) if title is None else title
    t, x, x_p = _herding_arrays(traj, mask)
    cg = x.mean(1)
    idx = np.linspace(0, len(t) - 1, min(frames, len(t))).astype(int)
    fig, ax = plt.subplots(figsize=(6.0, 6.8)) if ax is None else (ax.figure, ax)
    _pz_axes(ax, R_PZ, R_div, side, v_d)
    track, = ax.plot([], [], "k--", lw=0.8, label="CG track")
    birds, = ax.plot([], [], "o", ms=4, color="tab:blue", label="birds", ls="none")
    purs, = ax.plot([], [], "^", ms=7, color="tab:orange", mec="k", ls="none",
                    label="pursuer" if x_p.shape[1] == 1 else "pursuers")
    trails = [ax.plot([], [], color="tab:orange", lw=0.6)[0] for _ in range(x_p.shape[1])]
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, fontsize=9, va="top")
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="box")
    ax.set_title(title, fontsize=10)
    # the legend below the axes: inside, it would hide the flock wherever the view puts it
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=3, frameon=False)
    fig.subplots_adjust(left=0.14, right=0.96, top=0.94, bottom=0.2)
    pz = np.array([[-R_PZ, -R_PZ], [R_PZ, R_PZ]])
    locus = side * R_div * np.cross([0.0, 0.0, 1.0], v_d / max(np.linalg.norm(v_d[:2]), 1e-12))

    def update(k):
        birds.set_data(x[k, :, 1], x[k, :, 0])
        purs.set_data(x_p[k, :, 1], x_p[k, :, 0])
        track.set_data(cg[:k + 1, 1], cg[:k + 1, 0])
        lo = max(0, k - 30)
        for i, trail in enumerate(trails):
            trail.set_data(x_p[lo:k + 1, i, 1], x_p[lo:k + 1, i, 0])
        pts = np.concatenate([x[k, :, :2], pz, locus[None, :2]])
        ce, cn, half = _view(pts, least=window)
        ax.set_xlim(ce - half, ce + half)
        ax.set_ylim(cn - half, cn + half)
        label.set_text(f"t = {t[k]:.0f} s")
        return (birds, purs, track, *trails, label)

    anim = FuncAnimation(fig, update, frames=idx, blit=False)
    if path is None:
        return anim
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if str(path).lower().endswith(".mp4"):
        from matplotlib.animation import FFMpegWriter

        if not FFMpegWriter.isAvailable():
            plt.close(fig)
            raise RuntimeError("writing an MP4 needs ffmpeg on PATH (write a .gif instead)")
        writer = FFMpegWriter(fps=fps)
    else:
        from matplotlib.animation import PillowWriter

        writer = PillowWriter(fps=fps)
    anim.save(path, writer=writer)
    plt.close(fig)
    return path


def plot_spectrum(report, path=None, title: str | None = None, ax=None):
    """The eigenvalues of G (a ``stability.StabilityReport``) in the complex plane (symlog real
    axis: the shape modes sit at 1e-4 - 1e-2 1/s, the velocity modes near -k_a n), zero
    eigenvalues and -k_g marked. Saved to ``path`` (PNG) where given; returns the Figure."""
    plt = _pyplot()
    ev = np.asarray(report.eigenvalues)
    zero = np.abs(ev) <= report.zero_tol
    fig, ax = plt.subplots(figsize=(6.4, 4.0)) if ax is None else (ax.figure, ax)
    ax.scatter(ev[~zero].real, ev[~zero].imag, s=12, color="C0", label="non-zero")
    ax.scatter(np.zeros(int(zero.sum())), np.zeros(int(zero.sum())), s=40, marker="x",
               color="C3", label=f"zero ({int(zero.sum())})")
    ax.axvline(-report.k_g, color="0.5", ls="--", lw=0.8, label=f"-k_g = {-report.k_g:g} 1/s")
    ax.axvline(0.0, color="k", lw=0.6)
    ax.set_xscale("symlog", linthresh=1e-4)
    re_max = float(np.abs(ev.real).max()) if ev.size else 1.0
    ax.set_xlim(-2.0 * re_max, max(2.0 * float(ev.real.max()), 1e-3))
    im_max = max(float(np.abs(ev.imag).max()) if ev.size else 0.0, 1e-3 * re_max)
    ax.set_ylim(-1.2 * im_max, 1.2 * im_max)
    ax.set_xlabel("Re lambda (1/s)")
    ax.set_ylabel("Im lambda (1/s)")
    shape = "planar" if report.planar else "3-D"
    ax.set_title(title or f"Spectrum of G (eq. 9): {report.n} birds, {shape}, {report.graph}")
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    return _finish(fig, path, 120)
