"""Figures. Uses the non-interactive Agg backend; every function writes a PNG and returns its path."""
from __future__ import annotations

import os

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

__all__ = ["flock_figure"]


def flock_figure(t, x, mask, path, R_F=None, title="flock"):
    """Top view of a flock-only rollout (snapshots, CG track) and its radius against time.

    Args:
      t: (R,) s; x: (R, n, 3) m; mask: (n,) bool; R_F: (R,) radius in m (eq. 3) or None.
    """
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
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
