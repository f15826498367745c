"""The approach bound as a hard constraint (eq. 13: ||r_pi|| >= R_min for every bird), enforced
on the pursuer's velocity at every integration step.

``filter_velocity`` is a pure function of one pursuer and one flock, shared machinery for any
pursuer policy: the policy proposes a velocity u, the filter returns the velocity closest to it
(a few projection passes) that keeps every bird at least ``R_min + margin`` away after a step
of ``dt``, given the birds' predicted positions x_i + dt v_i.

Why it holds: with r_i = x_p - (x_i + dt v_i) and n_i = r_i / ||r_i||, the pursuer's distance
after the step is ||r_i + dt u|| >= n_i . (r_i + dt u) (Cauchy-Schwarz), so the linear
constraint n_i . u >= (R_min + margin - ||r_i||) / dt implies the bound. Each pass adds the
missing outward speed of every violated constraint along its n_i, then applies the speed limit.
The prediction error of the birds' positions is about |a_i| dt^2 (a few mm at dt = 0.05 s for
Table I's accelerations), which ``margin`` (5 mm) absorbs. Where the constraints cannot all be
met within the speed limit (a pursuer started inside the flock, birds closing from opposite
sides) the speed limit wins and the shortfall shows in the run's ``approach_violation_m``.
"""
from __future__ import annotations

import jax.numpy as jnp

__all__ = ["filter_velocity", "filter_velocity_T", "MARGIN"]

#: target clearance beyond R_min, m (absorbs the O(a dt^2) error of the birds' prediction)
MARGIN = 0.005


def _norm(v, axis=-1):
    n2 = jnp.sum(v * v, axis=axis)
    ok = n2 > 1e-24
    return jnp.where(ok, jnp.sqrt(jnp.where(ok, n2, 1.0)), 0.0)


def filter_velocity(x_p, u, x, mask, R_min, dt, v=None, v_max=None, margin=MARGIN,
                    passes: int = 3):
    """The pursuer velocity (3,) nearest ``u`` that keeps every bird beyond R_min after ``dt``.

    Args:
      x_p: (3,) pursuer position, m. u: (3,) commanded velocity, m/s.
      x: (n, 3) bird positions, m; mask: (n,) bool (padded birds ignored).
      R_min: the approach bound, m. dt: the step the velocity is held for, s.
      v: optional (n, 3) bird velocities (the prediction x + dt v); None: birds held still.
      v_max: optional speed limit applied after every pass (None: no limit).
      margin: clearance aimed at beyond R_min, m. passes: static number of projection passes.
    Returns:
      (3,) filtered velocity, m/s. Equal to ``u`` when no bird would come within
      R_min + margin.
    """
    return filter_velocity_T(x_p, u, x.T, mask, R_min, dt, None if v is None else v.T, v_max,
                             margin, passes)


def filter_velocity_T(x_p, u, xT, mask, R_min, dt, vT=None, v_max=None, margin=MARGIN,
                      passes: int = 3):
    """``filter_velocity`` on the birds-last layout: xT, vT (3, n) (what the rollout holds)."""
    xb = xT if vT is None else xT + dt * vT
    r = x_p[:, None] - xb  # (3, n) from each bird's predicted position to the pursuer
    d = _norm(r, axis=0)
    nrm = r / jnp.maximum(d, 1e-9)[None, :]
    need = (R_min + margin - d) / dt  # least outward speed along n_i
    # only birds that one step at the speed limit (or at ||u||) could bring inside matter
    reach = (d - R_min - margin) <= dt * (_norm(u) if v_max is None else v_max) + 1e-6
    act = mask & reach
    for _ in range(passes):
        c = jnp.sum(nrm * u[:, None], axis=0) - need
        short = jnp.where(act & (c < 0.0), -c, 0.0)
        u = u + jnp.sum(short[None, :] * nrm, axis=1)
        if v_max is not None:
            s = _norm(u)
            u = u * jnp.minimum(1.0, v_max / jnp.maximum(s, 1e-12))
    return u
