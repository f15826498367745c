"""Eq. (3), connected components and least distances against the NumPy reference."""
import numpy as np
import jax

from jaxflock import flocks, metrics, FlockParams

import reference_numpy as ref


N_MAX = 44
centroid = jax.jit(metrics.centroid)
radius = jax.jit(metrics.radius)
n_components = jax.jit(metrics.n_components)
least_pair_distance = jax.jit(metrics.least_pair_distance)
mean_nearest = jax.jit(metrics.mean_nearest_distance)


def test_centroid_radius_components_match_reference():
    rng = np.random.default_rng(5)
    counts = set()
    for k in range(40):
        n = int(rng.integers(1, 40))
        x = rng.uniform(-30, 30, (n, 3)) * rng.uniform(0.2, 1.0)
        xp = np.concatenate([x, rng.normal(0, 50, (N_MAX - n, 3))])  # junk padding rows
        perm = rng.permutation(N_MAX)  # padding anywhere on the axis
        mask = (np.arange(N_MAX) < n)[perm]
        xp = xp[perm]
        cg, R = ref.centroid_radius(x)
        np.testing.assert_allclose(centroid(xp, mask), cg, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(radius(xp, mask), R, rtol=1e-12, atol=1e-12)
        c = ref.n_components(x, 15.0)
        counts.add(c)
        assert int(n_components(xp, 15.0, mask)) == c
        if n >= 2:
            d = np.min([np.linalg.norm(x[i] - x[j]) for i in range(n) for j in range(n) if i != j])
            np.testing.assert_allclose(least_pair_distance(xp, mask), d, rtol=1e-12)
            nn = np.mean([min(np.linalg.norm(x[i] - x[j]) for j in range(n) if j != i)
                          for i in range(n)])
            np.testing.assert_allclose(mean_nearest(xp, mask), nn, rtol=1e-12)
        else:
            assert np.isnan(mean_nearest(xp, mask))
    assert len(counts) >= 3  # the cases cover connected and fragmented flocks


def test_components_of_a_chain_and_a_split():
    x, mask = flocks.linear(9, 14.0)
    assert int(metrics.n_components(x, 15.0, mask)) == 1  # a chain: long path through the graph
    x2 = x.copy()
    x2[5:] += np.array([0.0, 2.0, 0.0])  # the gap 5-6... becomes 16 m apart
    assert int(metrics.n_components(x2, 15.0, mask)) == 2
    assert int(metrics.n_components(x2, 16.5, mask)) == 1


def test_radius_gradient_finite_for_a_single_bird():
    x = np.zeros((3, 3))
    mask = np.array([True, False, False])
    g = jax.grad(lambda xx: metrics.radius(xx, mask))(x)
    assert np.all(np.isfinite(g))


def test_dense_and_relaxed_flocks():
    p = FlockParams.paper()
    x, mask = flocks.dense(16, p.R_safe, n_max=20)
    assert mask.sum() == 16 and x.shape == (20, 3)
    np.testing.assert_allclose(metrics.least_pair_distance(x, mask), 5.0, rtol=1e-12)
    np.testing.assert_allclose(metrics.centroid(x, mask), 0.0, atol=1e-12)
    xr, vr = flocks.relax(x, mask, p, t=150.0)
    assert int(metrics.n_components(xr, p.R_com, mask)) == 1
    np.testing.assert_allclose(metrics.centroid(xr, mask), 0.0, atol=1e-9)
    # with R_com = 15 m nearly every bird sees every other, and cohesion makes the flock compact
    R = float(metrics.radius(xr, mask))
    assert 3.0 < R < 7.0, R
    np.testing.assert_array_equal(np.asarray(vr)[mask], np.tile(p.v_d, (16, 1)))
    xl, ml = flocks.linear(5, 8.0)
    np.testing.assert_allclose(metrics.radius(xl, ml), 16.0)
