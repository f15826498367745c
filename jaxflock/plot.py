"""Figures. Uses the non-interactive Agg backend; every function writes a PNG and returns its path."""
from __future__ import annotations

import os

import numpy as np
from jaxflock.fsio import save_figure

__all__ = ["flock_figure", "herding_figure", "herding_animation", "plot_spectrum"]


def _pyplot():
    """matplotlib.pyplot on the Agg backend (imported on first use: matplotlib is heavy)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def flock_figure(t, x, mask, path, R_F=None, title="flock"):
    """Top view of a flock-only rollout (snapshots, CG track) and its radius against time.

    Args:
      t: (R,) s; x: (R, n, 3) m; mask: (n,) bool; R_F: (R,) radius in m (eq. 3) or None.
    """
    plt = _pyplot()
    t = np.asarray(t)
    x = np.asarray(x)[:, np.asarray(mask, bool)]
    cg = x.mean(1)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.5), gridspec_kw=dict(width_ratios=[1.6, 1]))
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
    ax2.plot(t, R_F)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("flock radius R_F (m)")
    ax2.set_title("radius (eq. 3)")
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def _herding_arrays(traj, mask):
    valid = np.asarray(traj["valid"], bool)
    t = np.asarray(traj["t"])[valid]
    x = np.asarray(traj["x"])[valid][:, np.asarray(mask, bool)]
    x_p = np.asarray(traj["x_ps"] if "x_ps" in traj else np.asarray(traj["x_p"])[:, None])[valid]
    return t, x, x_p  # x_p (R, k, 3): every pursuer


def _pz_axes(ax, R_PZ, R_div, side, v_d):
    vd = np.asarray(v_d, float)
    vh = vd / max(np.linalg.norm(vd[:2]), 1e-12)
    vp = np.cross([0.0, 0.0, 1.0], vh)
    a = np.linspace(0, 2 * np.pi, 200)
    ax.fill(R_PZ * np.sin(a), R_PZ * np.cos(a), color="tab:red", alpha=0.15, lw=0)
    ax.plot(R_PZ * np.sin(a), R_PZ * np.cos(a), color="tab:red", lw=1, label="PZ")
    xd = side * R_div * vp
    # the chosen locus (a vertical line: a point in top view) and the line through it along v_d
    ax.plot([xd[1]], [xd[0]], "r*", ms=11, label="x_div locus")
    L = 2000.0
    ax.plot([xd[1] - L * vh[1], xd[1] + L * vh[1]], [xd[0] - L * vh[0], xd[0] + L * vh[0]],
            color="tab:red", ls=":", lw=0.8, label="line through x_div || v_d")


def herding_figure(traj, mask, path, *, R_PZ, R_div, side, v_d, title="herding", n_snap=6):
    """Fig. 16 style: (a) top view, snapshots, CG track dashed, PZ, chosen x_div locus, pursuer
    path; (b) flock radius (eq. 3) against time. East is horizontal, north vertical.

    Args:
      traj: dict from ``jaxflock.herding.herd`` (t, x, x_p, valid); mask: (n_max,) bool.
      R_PZ, R_div: m; side: +-1 chosen locus; v_d: (3,).
    """
    plt = _pyplot()
    t, x, x_p = _herding_arrays(traj, mask)
    cg = x.mean(1)
    R_F = np.max(np.linalg.norm(x - cg[:, None], axis=-1), axis=1)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 5.5), gridspec_kw=dict(width_ratios=[1.5, 1]))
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
    ax2.plot(t, R_F)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("flock radius R_F (m)")
    ax2.set_title("(b) flock radius (eq. 3)")
    ax2.set_ylim(0, max(R_F.max() * 1.15, 1.0))
    ax2.grid(alpha=0.3)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    return path


def herding_animation(traj, mask, path, *, R_PZ, R_div, side, v_d, frames=150, fps=15,
                      window=60.0):
    """GIF (PillowWriter) of a herding run in top view, following the flock (window in m)."""
    plt = _pyplot()
    from matplotlib.animation import FuncAnimation, PillowWriter

    t, x, x_p = _herding_arrays(traj, mask)
    cg = x.mean(1)
    idx = np.linspace(0, len(t) - 1, min(frames, len(t))).astype(int)
    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    _pz_axes(ax, R_PZ, R_div, side, v_d)
    ax.plot(cg[:, 1], cg[:, 0], "k--", lw=0.6)
    birds, = ax.plot([], [], "o", ms=4, color="tab:blue")
    purs, = ax.plot([], [], "^", ms=7, color="tab:orange", mec="k")
    trails = [ax.plot([], [], color="tab:orange", lw=0.6)[0] for _ in range(x_p.shape[1])]
    label = ax.text(0.02, 0.96, "", transform=ax.transAxes, fontsize=9)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_aspect("equal", adjustable="box")

    def update(k):
        birds.set_data(x[k, :, 1], x[k, :, 0])
        purs.set_data(x_p[k, :, 1], x_p[k, :, 0])
        lo = max(0, k - 30)
        for i, trail in enumerate(trails):
            trail.set_data(x_p[lo:k + 1, i, 1], x_p[lo:k + 1, i, 0])
        ax.set_xlim(cg[k, 1] - window / 2, cg[k, 1] + window / 2)
        ax.set_ylim(cg[k, 0] - window / 2, cg[k, 0] + window / 2)
        label.set_text(f"t = {t[k]:.0f} s")
        return (birds, purs, *trails, label)

    anim = FuncAnimation(fig, update, frames=idx, blit=False)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    anim.save(path, writer=PillowWriter(fps=fps))
    plt.close(fig)
    return path


def plot_spectrum(report, path: str, title: str | None = None) -> str:
    """The eigenvalues of G (a ``stability.StabilityReport``) in the complex plane (symlog real axis: the shape modes sit at
    1e-4 - 1e-2 1/s, the velocity modes near -k_a n), zero eigenvalues and -k_g marked; PNG."""
    plt = _pyplot()
    ev = np.asarray(report.eigenvalues)
    zero = np.abs(ev) <= report.zero_tol
    fig, ax = plt.subplots(figsize=(6.4, 4.0))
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
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return path
