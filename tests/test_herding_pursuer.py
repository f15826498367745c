"""Algorithm 1's motions: FLY keeps out of R_min around the flock, ENGAGE holds station, the
engagement aborts when two neighbours of N_p approach R_com."""
import jax
import jax.numpy as jnp
import numpy as np
import pytest

from jaxflock import FlockParams, flocks
from jaxflock.herding import HerdParams, MotionParams, MWaypointParams, pursuer

MP = MotionParams.calibrated()

P = FlockParams.paper()


def _segment_clearance(a, b, xb, k=400):
    s = np.linspace(0, 1, k)[:, None]
    pts = a[None] * (1 - s) + b[None] * s
    return np.linalg.norm(pts[:, None] - xb[None], axis=-1).min()


@pytest.mark.parametrize("R_min", [5.0, 8.0])
def test_fly_goes_round_the_flock(R_min):
    x, mask = flocks.dense(16, 3.0)
    x, mask = jnp.asarray(x), jnp.asarray(mask)
    xb = np.asarray(x)[np.asarray(mask)]
    R_F = np.linalg.norm(xb, axis=1).max()
    hp = HerdParams.calibrated(R_min=R_min)
    start = np.array([-(R_F + R_min + 3.0), 0.3, 0.0])
    goal = np.array([R_F + R_min + 1.0, -0.2, 0.0])
    assert _segment_clearance(start, goal, xb) < R_min  # the straight line cuts the flock
    fly = jax.jit(lambda xp, tgt: pursuer.fly(xp, tgt, x, mask, jnp.zeros(3), hp, MP))
    xp, dt, dmin = jnp.asarray(start), 0.05, np.inf
    for _ in range(1200):
        u = fly(xp, jnp.asarray(goal))
        assert float(jnp.linalg.norm(u)) <= hp.v_p_max * (1 + 1e-9)
        xp = xp + dt * u
        dmin = min(dmin, float(np.linalg.norm(xb - np.asarray(xp), axis=1).min()))
    assert np.linalg.norm(np.asarray(xp) - goal) < MWaypointParams.calibrated().eps_fly  # arrived
    assert dmin >= R_min - 0.25  # never inside the approach bound (tolerance 0.25 m)


def test_command_matches_fly_and_engage():
    x, mask = flocks.dense(16, 3.0)
    x, mask = jnp.asarray(x), jnp.asarray(mask)
    hp = HerdParams.calibrated(R_min=5.0)
    v_cg = jnp.array([1.0, 0.2, 0.0])
    for xp, tgt in [((-12.0, 1.0, 0.0), (9.0, 0.0, 0.0)), ((0.0, -9.0, 0.0), (0.5, -8.0, 0.0)),
                    ((-5.4, 3.0, 0.0), (-6.0, 3.5, 0.0))]:
        xp, tgt = jnp.asarray(xp), jnp.asarray(tgt)
        np.testing.assert_allclose(pursuer.command(xp, tgt, x, mask, v_cg, hp, MP, False),
                                   pursuer.fly(xp, tgt, x, mask, v_cg, hp, MP), rtol=1e-12,
                                   atol=1e-12)
        np.testing.assert_allclose(pursuer.command(xp, tgt, x, mask, v_cg, hp, MP, True),
                                   pursuer.engage(xp, tgt, x, mask, v_cg, hp, MP), rtol=1e-12,
                                   atol=1e-12)


def test_engage_holds_station_relative_to_cg():
    x, mask = flocks.dense(16, 3.0)
    x, mask = jnp.asarray(x), jnp.asarray(mask)
    hp = HerdParams.calibrated(R_min=5.0)
    v_cg = jnp.array([1.0, 0.0, 0.0])
    tgt = jnp.array([0.0, -12.0, 0.0])
    u = pursuer.engage(tgt, tgt, x, mask, v_cg, hp, MP)
    np.testing.assert_allclose(u, v_cg, atol=1e-12)  # on station: move with the CG


def test_engage_abort_near_R_com():
    R_com, R_fear = P.R_com, P.R_fear
    x_p = jnp.zeros(3)
    mask = jnp.ones(2, bool)

    def birds(sep, dist=8.0):
        half = sep / 2
        y = np.sqrt(max(dist**2 - half**2, 0.0))
        return jnp.array([[-half, y, 0.0], [half, y, 0.0]])

    abort = lambda xb: bool(pursuer.engage_abort(xb, mask, x_p, R_fear, R_com, 0.9))
    assert abort(birds(14.0, 9.5))  # both in N_p, 14 m > 0.9 R_com, still neighbours
    assert not abort(birds(12.0, 9.5))  # well inside R_com
    assert not abort(birds(16.0, 9.9))  # no longer neighbours (> R_com): not a pair of N_p
    far = jnp.array([[-7.0, 9.0, 0.0], [7.0, 12.0, 0.0]])  # the second bird outside R_fear
    assert float(jnp.linalg.norm(far[1])) > R_fear
    assert not abort(far)


@pytest.mark.parametrize("n", [1, 2, 3, 5, 16])
def test_engage_abort_equals_the_full_pair_matrix(n):
    """The (n // 2, n) cyclic pair table decides as the (n, n) matrix of every pair (NumPy)."""
    rng = np.random.default_rng(n)
    R_com, R_fear, frac = P.R_com, P.R_fear, 0.9
    hits = 0
    for _ in range(60):
        x = rng.normal(size=(n, 3)) * rng.uniform(2.0, 9.0)
        mask = rng.uniform(size=n) > 0.2
        x_p = rng.normal(size=3) * 4.0
        in_np = mask & (np.sum((x - x_p) ** 2, axis=-1) < R_fear**2)
        d2 = np.sum((x[:, None] - x[None]) ** 2, axis=-1)
        want = bool(np.any(in_np[:, None] & in_np[None] & (d2 <= R_com**2)
                           & (d2 > (frac * R_com) ** 2)))
        hits += want
        assert bool(pursuer.engage_abort(jnp.asarray(x), jnp.asarray(mask), jnp.asarray(x_p),
                                         R_fear, R_com, frac)) == want
    assert n < 3 or hits > 0  # the draws reach the abort
