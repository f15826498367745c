"""What a pursuer policy does: where it pushes from, for how long, how often it breaks off
(what an optimised policy does differently from m-waypoint).

``jaxflock analyse behaviour POLICY [POLICY ...] --preset NAME --start D --seeds K --seed0 S``
runs every policy (a registered name or a trained policy's folder) on the same scenarios (seeds
S..S+K-1 of the preset, the same start distance D and keys) with the trajectory recorded every
``stride`` steps, and measures, from the recorded states alone (any policy, whatever its own
``mode`` says):

* **pushing**: a record at which eq. (5) acts on at least one bird (||r_pi|| < R_fear and
  r_pi . (v_i - v_p) < 0), the pursuer's velocity v_p taken as the central difference of its
  recorded positions (the records are ``stride * dt`` apart, 2 s by default: an approximation,
  so short bursts between records are not seen);
* **lateral push**: the flock-mean evasive acceleration k_p mean_i H(r_pi) (eq. 5) along the
  lateral unit vector l towards the chosen locus (side * v_perp), m/s^2; its mean over the run
  is what moves the CG sideways;
* **station**: the pursuer's position relative to the CG in the flight frame (forward along
  v_hat, lateral along l: negative lateral = the far side, pushing towards the locus) while
  pushing;
* **episodes**: maximal runs of pushing records (their count, median duration) and the gaps
  between them (the pursuer flying round or repositioning), and the share of records whose
  policy mode was ENGAGE (m-waypoint's own state; learned / station policies report ENGAGE
  throughout).

With k > 1 pursuers only pursuer 0 is measured (the push, the station and the episodes are
its own); the learned policies compared here are one-pursuer policies.

The figure: per policy, the station cloud in the flight frame coloured by the lateral push,
and the lateral push against time for the first seed.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["push_series", "episodes", "measure", "run", "markdown", "figure"]


def push_series(t, x, v, mask, x_p, k_p, R_fear, lateral):
    """Eq. (5) on recorded states: (lateral push (R,), pushing (R,) bool, active birds (R,),
    nearest-bird distance (R,)).

    t (R,), x, v (R, n, 3) birds, mask (n,) bool, x_p (R, 3) pursuer, lateral (3,) unit vector.
    v_p is ``numpy.gradient(x_p, t)`` (central differences; one-sided at the ends)."""
    t = np.asarray(t, float)
    x_p = np.asarray(x_p, float)
    v_p = np.gradient(x_p, t, axis=0) if len(t) > 1 else np.zeros_like(x_p)
    r = np.asarray(x, float) - x_p[:, None, :]
    rdot = np.asarray(v, float) - v_p[:, None, :]
    d = np.sqrt(np.sum(r * r, axis=-1))
    on = (d < R_fear) & (np.sum(r * rdot, axis=-1) < 0) & np.asarray(mask, bool)[None, :]
    safe = np.where(on, d, 1.0)
    H = np.where(on[..., None], r / safe[..., None] ** 3, 0.0)
    m = np.asarray(mask, bool)
    acc = k_p * H[:, m].mean(axis=1)  # flock-mean evasive acceleration (R, 3)
    nearest = np.where(m[None, :], d, np.inf).min(axis=1)
    return acc @ np.asarray(lateral, float), on.any(axis=1), on.sum(axis=1), nearest


def episodes(flags, dt):
    """(durations of the True runs, durations of the False runs between them), seconds."""
    f = np.asarray(flags, bool)
    if f.size == 0:
        return np.zeros(0), np.zeros(0)
    edges = np.flatnonzero(np.diff(f.astype(int))) + 1
    runs = np.split(f, edges)
    on = np.array([len(r) * dt for r in runs if r[0]])
    off = [len(r) * dt for r in runs if not r[0]]
    # gaps between pushes only: not the approach before the first, nor the tail after the last
    if runs and not runs[0][0]:
        off = off[1:]
    if runs and not runs[-1][0] and off:
        off = off[:-1]
    return on, np.array(off)


def measure(traj, scen, summary, k_p, R_fear, side, v_hat, v_perp):
    """The behaviour figures of one recorded run (a dict) and its series (for the figure)."""
    valid = np.asarray(traj["valid"], bool)
    mask = np.asarray(scen.mask, bool)
    t = np.asarray(traj["t"])[valid]
    x = np.asarray(traj["x"])[valid]
    v = np.asarray(traj["v"])[valid]
    x_p = np.asarray(traj["x_ps"])[valid][:, 0]
    mode = np.asarray(traj["mode"])[valid]
    lateral = float(side) * np.asarray(v_perp, float)
    push, on, nact, nearest = push_series(t, x, v, mask, x_p, k_p, R_fear, lateral)
    cg = x[:, mask].mean(axis=1)
    rel = x_p - cg
    fwd, lat = rel @ np.asarray(v_hat, float), rel @ lateral
    dt = float(t[1] - t[0]) if len(t) > 1 else float("nan")
    ep_on, ep_off = episodes(on, dt)
    first = int(np.argmax(on)) if on.any() else len(on)
    after = slice(first, None)  # from the first push on: the approach is not behaviour
    n_after = max(len(on) - first, 1)
    stats = dict(
        success=bool(summary["success"]), herding_distance_m=float(summary["herding_distance_m"]),
        sim_time_s=float(summary["sim_time_s"]), first_push_s=float(t[first]) if on.any()
        else float("nan"),
        pushing_share=float(on[after].sum() / n_after),
        engage_mode_share=float((mode[after] == 1).sum() / n_after),
        mean_lateral_push=float(push[after].mean()) if on.any() else 0.0,
        mean_push_while_pushing=float(push[on].mean()) if on.any() else 0.0,
        birds_pushed=float(nact[on].mean()) if on.any() else 0.0,
        n_push_episodes=int(len(ep_on)),
        median_push_s=float(np.median(ep_on)) if len(ep_on) else float("nan"),
        median_gap_s=float(np.median(ep_off)) if len(ep_off) else float("nan"),
        station_forward_m=float(np.median(fwd[on])) if on.any() else float("nan"),
        station_lateral_m=float(np.median(lat[on])) if on.any() else float("nan"),
        station_angle_deg=float(np.degrees(np.arctan2(np.median(fwd[on]),
                                                      -np.median(lat[on]))))
        if on.any() else float("nan"),
        nearest_while_pushing_m=float(np.median(nearest[on])) if on.any() else float("nan"),
    )
    series = dict(t=t, push=push, on=on, fwd=fwd, lat=lat)
    return stats, series


def _scenario(policy, preset, n, seed, start, stride, sets):
    from jaxflock import presets

    over = dict(sets or {})
    over.update(seed=int(seed), start_distance=float(start), policy=policy, stride=int(stride))
    if n is not None:
        over["n"] = int(n)
    return presets.build(preset, over)


def run(policies, preset, start, seeds=4, seed0=1000, n=None, stride=40, sets=None,
        progress=None):
    """Every policy on seeds seed0..seed0+seeds-1 (``seeds`` a count) or on the list ``seeds``,
    from ``start`` m: {policy: {"runs": [stats], "median": {key: median over seeds}, "series":
    series of the first seed}}."""
    import jax

    from jaxflock.herding import herd_jit

    out = {}
    for pol in policies:
        runs, first = [], None
        for s in (seeds if isinstance(seeds, (list, tuple)) else range(seed0, seed0 + seeds)):
            scen, cfg, info = _scenario(pol, preset, n, s, start, stride, sets)
            summ, traj = herd_jit(jax.random.PRNGKey(int(info["seed"])), scen, cfg)
            summ = jax.tree_util.tree_map(np.asarray, summ)
            traj = jax.tree_util.tree_map(np.asarray, traj)
            v_d = np.asarray(scen.flock.v_d, float)
            v_hat = np.array([v_d[0], v_d[1], 0.0]) / math.hypot(v_d[0], v_d[1])
            v_perp = np.cross([0.0, 0.0, 1.0], v_hat)
            fp = scen.flock
            st, ser = measure(traj, scen, summ, float(fp.k_p), float(fp.R_fear),
                              float(summ["side"]), v_hat, v_perp)
            st["seed"] = s
            runs.append(st)
            if first is None:
                first = ser
            if progress is not None:
                progress(pol, s)
        keys = [k for k in runs[0] if k not in ("seed", "success")]
        med = {k: float(np.nanmedian([r[k] for r in runs])) if any(
            np.isfinite(r[k]) for r in runs) else float("nan") for k in keys}
        med["success"] = int(sum(r["success"] for r in runs))
        med["runs"] = len(runs)
        out[pol] = dict(runs=runs, median=med, series=first,
                        R_min=float(info["R_min"]), policy_name=cfg.policy)
    return out


_COLUMNS = [("success", "success", "{}"), ("herding_distance_m", "herding distance (m)", "{:.0f}"),
            ("pushing_share", "share of time pushing", "{:.2f}"),
            ("engage_mode_share", "share in ENGAGE mode", "{:.2f}"),
            ("mean_lateral_push", "mean lateral push (mm/s^2)", "x1000:{:.1f}"),
            ("mean_push_while_pushing", "lateral push while pushing (mm/s^2)", "x1000:{:.1f}"),
            ("birds_pushed", "birds under eq. (5) while pushing", "{:.1f}"),
            ("n_push_episodes", "push episodes", "{:.0f}"),
            ("median_push_s", "median push (s)", "{:.0f}"),
            ("median_gap_s", "median gap (s)", "{:.0f}"),
            ("station_forward_m", "station forward of CG (m)", "{:.1f}"),
            ("station_lateral_m", "station lateral (m, < 0: far side)", "{:.1f}"),
            ("station_angle_deg", "station angle from the far side (deg, > 0: ahead)", "{:.0f}"),
            ("nearest_while_pushing_m", "nearest bird while pushing (m)", "{:.2f}")]


def _fmt(spec, v):
    if v is None or (isinstance(v, float) and not math.isfinite(v)):  # None: NaN through JSON
        return "n/a"
    if spec.startswith("x1000:"):
        return spec[6:].format(1000.0 * v)
    return spec.format(v)


def markdown(res) -> str:
    """One row per measure, one column per policy (medians over seeds; success: count)."""
    pols = list(res)
    head = "| measure (median over seeds) | " + " | ".join(pols) + " |"
    lines = [head, "|---|" + "---|" * len(pols)]
    for key, label, spec in _COLUMNS:
        cells = []
        for p in pols:
            m = res[p]["median"]
            cells.append(f"{m['success']}/{m['runs']}" if key == "success" else _fmt(spec, m[key]))
        lines.append(f"| {label} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def figure(res, path, title=None):
    """Per policy: the station cloud (flight frame, coloured by the lateral push) and the
    lateral push against time (first seed)."""
    import matplotlib.pyplot as plt

    from jaxflock.analysis.common import save_figure

    pols = list(res)
    fig, axes = plt.subplots(2, len(pols), figsize=(3.6 * len(pols), 6.4), squeeze=False)
    vmax = max(1e-9, max(float(np.abs(res[p]["series"]["push"]).max()) for p in pols))
    for j, p in enumerate(pols):
        s = res[p]["series"]
        ax = axes[0, j]
        on = s["on"]
        ax.scatter(s["lat"][~on], s["fwd"][~on], s=4, c="0.8", label="not pushing")
        sc = ax.scatter(s["lat"][on], s["fwd"][on], s=6, c=s["push"][on] * 1000.0,
                        cmap="coolwarm", vmin=-vmax * 1000.0,
                        vmax=vmax * 1000.0, label="pushing")
        ax.plot([0], [0], "k+", ms=10)
        R = res[p]["R_min"]
        ax.set_xlim(-30, 30)
        ax.set_ylim(-30, 30)
        ax.set_aspect("equal")
        ax.set_xlabel("lateral from CG (m; locus to the right)")
        ax.set_ylabel("forward of CG (m)")
        ax.set_title(f"{p} (R_min {R:g} m)", fontsize=9)
        fig.colorbar(sc, ax=ax, shrink=0.8, label="lateral push (mm/s^2)")
        ax = axes[1, j]
        ax.plot(s["t"], s["push"] * 1000.0, lw=0.8)
        ax.set_xlabel("t (s)")
        ax.set_ylabel("lateral push (mm/s^2)")
    return save_figure(fig, path, title=title)
