"""Fit eq. (4)'s gains from a track: a synthetic flock with known gains, engaged by a scripted
pursuer, then least squares (Section VII-B) on its positions, without and with tracker noise.

    python examples/fit_gains.py [--out DIR]          # writes DIR/fit_gains.png

The command-line version reads CSV or Parquet tracks: ``jaxflock fit lstsq --birds FILE``
(docs/identification.md). There are no real bird tracks here: the gains recovered are the ones the
synthetic flock was simulated with, which is what makes the check meaningful. Least squares needs
clean tracks: differencing turns centimetres of position noise into large acceleration noise, and
the noisy fit below is visibly off; the gradient fit through the simulator (``jaxflock fit
gradient``) is the method for noisy tracks.
"""
import os

import matplotlib.pyplot as plt
import numpy as np

from jaxflock.identify import Smoothing, fit_lstsq_arrays
from jaxflock.identify import synthetic

from _common import out_dir, quick

out = out_dir(__doc__)

# 8 birds for 30 s, sampled every 0.1 s; the pursuer sweeps in to 9 m of the centroid and out.
flock = synthetic.flock_tracks(seed=0, n=8, duration=20.0 if quick() else 30.0)
true = {k: float(getattr(flock.params, k)) for k in ("k_s", "k_a", "k_g", "k_p")}

# Positions only (the velocities are differenced from them); the radii are taken as known.
clean = fit_lstsq_arrays(flock.x, 0.1, x_p=flock.x_p)
noisy_x = synthetic.add_noise(flock.x, 0.02, seed=1)            # 2 cm of position noise
noisy = fit_lstsq_arrays(noisy_x, 0.1, x_p=flock.x_p, smoothing=Smoothing(7, 3))

print(f"{'gain':5s} {'true':>9s} {'clean fit':>10s} {'noisy fit':>10s}")
for k, v in true.items():
    print(f"{k:5s} {v:9.4g} {getattr(clean, k):10.4g} {getattr(noisy, k):10.4g}")

names = list(true)
err_clean = [max(1e-4, 100 * abs(getattr(clean, k) / true[k] - 1)) for k in names]
err_noisy = [max(1e-4, 100 * abs(getattr(noisy, k) / true[k] - 1)) for k in names]
fig, ax = plt.subplots(figsize=(6, 4))
i = np.arange(len(names))
ax.bar(i - 0.2, err_clean, 0.4, label="positions exact")
ax.bar(i + 0.2, err_noisy, 0.4, label="2 cm noise, Savitzky-Golay (7, 3)")
ax.set_xticks(i, names)
ax.set_yscale("log")
ax.set_ylabel("relative error of the fitted gain (%)")
ax.set_title("least squares of eq. (4) on a synthetic track")
ax.legend()
path = os.path.join(out, "fit_gains.png")
fig.savefig(path, dpi=110)
print("figure:", path)
