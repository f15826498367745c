"""Eqs. (1)-(5) against the independent NumPy reference, padding, gradient safety, physics."""
import numpy as np
import pytest
import jax
import jax.numpy as jnp

from jaxflock import FlockParams
from jaxflock.dynamics import acceleration
from jaxflock.params import ParameterError, SimConfig

import reference_numpy as ref

P = FlockParams.paper(v_d=(1.0, 0.5, 0.0))
FIELDS = ("k_s", "k_a", "k_g", "k_p", "R_safe", "R_com", "R_fear", "R_agg")


def pdict(p):
    return {f: (np.asarray(getattr(p, f), float)) for f in FIELDS + ("v_d",)}


def random_state(rng, n, pursuer="inside", approach=True):
    """Birds in a box that makes some pairs neighbours and some not; a pursuer near bird 0."""
    side = 6.0 * n ** (1 / 3) + 4.0
    x = rng.uniform(-side, side, (n, 3))
    v = rng.normal(0.0, 1.0, (n, 3)) + np.array([1.0, 0.0, 0.0])
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    dist = rng.uniform(2.0, 9.5) if pursuer == "inside" else rng.uniform(10.5, 30.0)
    x_p = x[0] - dist * u
    # approaching: pursuer moves towards bird 0 (r . rdot < 0 for bird 0)
    v_p = v[0] + (2.0 if approach else -2.0) * u
    return x, v, x_p, v_p


def cases():
    rng = np.random.default_rng(1234)
    out = []
    sizes = [2, 3, 5, 8, 16, 24, 32, 48, 64]
    for k in range(54):
        n = sizes[k % len(sizes)]
        pursuer = "inside" if k % 3 else "outside"
        approach = bool(k % 2)
        out.append(random_state(rng, n, pursuer, approach))
    return out


CASES = cases()


def relerr(a, b):
    return float(np.linalg.norm(np.asarray(a, float) - b) / max(np.linalg.norm(b), 1e-30))


@pytest.mark.parametrize("dtype,tol", [(np.float64, 1e-10), (np.float32, 1e-4)])
def test_acceleration_matches_reference_on_random_states(dtype, tol):
    worst = 0.0
    evasion_seen = {"on": 0, "off": 0}
    for x, v, x_p, v_p in CASES:
        x, v, x_p, v_p = (np.asarray(a, dtype) for a in (x, v, x_p, v_p))
        got = acceleration(x, v, x_p, v_p, P)
        assert got.dtype == dtype
        want = ref.acceleration(x, v, x_p, v_p, pdict(P))
        worst = max(worst, relerr(got, want))
        h0 = ref.evasion(x[0].astype(float), v[0].astype(float), x_p.astype(float),
                         v_p.astype(float), 10.0, 5.0)
        evasion_seen["on" if np.any(h0) else "off"] += 1
    assert worst <= tol, worst
    # the cases exercise both branches of eq. (5)
    assert evasion_seen["on"] >= 10 and evasion_seen["off"] >= 10


@pytest.mark.parametrize("K", [1, 3, 6])
def test_knn_graph_matches_reference(K):
    for x, v, x_p, v_p in CASES[:27]:
        got = acceleration(x, v, x_p, v_p, P, graph=f"knn:{K}")
        want = ref.acceleration(x, v, x_p, v_p, pdict(P), knn=K)
        assert relerr(got, want) <= 1e-10


@pytest.mark.parametrize("K", [1, 2, 4])
def test_symmetric_knn_graph_matches_reference_and_cancels(K):
    differs = 0
    for x, v, x_p, v_p in CASES[:27]:
        got = acceleration(x, v, x_p, v_p, P, graph=f"sknn:{K}")
        want = ref.acceleration(x, v, x_p, v_p, pdict(P), knn=K, symmetric=True)
        assert relerr(got, want) <= 1e-10
        directed = acceleration(x, v, x_p, v_p, P, graph=f"knn:{K}")
        differs += relerr(got, directed) > 1e-6
        # undirected: without the pursuer the pair forces cancel (f = 0 in eq. 14)
        bare = np.asarray(acceleration(x, v, None, None, P, graph=f"sknn:{K}"))
        pair = bare - float(P.k_g) * (np.asarray(P.v_d)[None, :] - np.asarray(v))
        assert np.abs(pair.sum(0)).max() <= 1e-10 * max(1.0, np.abs(pair).max())
    assert differs >= 5  # symmetrising changes J_i on these states


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_pairs_exactly_at_R_com_are_neighbours(dtype):
    # integer coordinates: the separation is exactly R_com = 15 m in both dtypes
    x = np.array([[0, 0, 0], [15, 0, 0], [15, 15, 0], [40, 0, 0]], dtype)
    v = np.array([[1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 0]], dtype)
    got = np.asarray(acceleration(x, v, None, None, P), float)
    want = ref.acceleration(x, v, None, None, pdict(P))
    assert relerr(got, want) <= (1e-10 if dtype == np.float64 else 1e-5)
    # bird 3 (25 m from its nearest) feels only k_g
    np.testing.assert_allclose(got[3], 0.2 * (np.array([1.0, 0.5, 0]) - v[3]), rtol=1e-5)
    # bird 0 does feel bird 1 at exactly R_com (spring pulls it +x, alignment towards v_1)
    k_s, R_s = 0.02, 5.0
    expect0 = k_s * (1 - R_s**3 / 15**3) * np.array([15, 0, 0]) + 0.4 * (v[1] - v[0]) \
        + 0.2 * (np.array([1.0, 0.5, 0]) - v[0])
    np.testing.assert_allclose(got[0], expect0, rtol=1e-5)


def test_evasion_branches_of_eq5():
    x = np.zeros((1, 3))
    v = np.zeros((1, 3))
    p = P.replace(k_s=0.0, k_a=0.0, k_g=1e-9, v_d=np.zeros(3))
    # pursuer 4 m south, approaching: H = r / |r|^3 = (4, 0, 0) / 64
    a = acceleration(x, v, np.array([-4.0, 0, 0]), np.array([1.0, 0, 0]), p)
    np.testing.assert_allclose(a[0], 10.0 * np.array([4.0, 0, 0]) / 64, rtol=1e-12)
    # receding: r . rdot > 0 -> no force
    a = acceleration(x, v, np.array([-4.0, 0, 0]), np.array([-1.0, 0, 0]), p)
    np.testing.assert_allclose(a[0], 0.0, atol=1e-12)
    # r . rdot == 0 exactly (pursuer static, bird static): strict inequality -> no force
    a = acceleration(x, v, np.array([-4.0, 0, 0]), np.zeros(3), p)
    np.testing.assert_allclose(a[0], 0.0, atol=1e-12)
    # outside R_fear (exactly at R_fear counts as outside: strict <)
    a = acceleration(x, v, np.array([-10.0, 0, 0]), np.array([1.0, 0, 0]), p)
    np.testing.assert_allclose(a[0], 0.0, atol=1e-12)


@pytest.mark.parametrize("graph", ["undirected", "knn:3"])
def test_padding_changes_nothing(graph):
    rng = np.random.default_rng(7)
    for x, v, x_p, v_p in CASES[:18]:
        n = len(x)
        junk = rng.normal(0, 3.0, (5, 3)) + x[np.arange(5) % n]  # junk rows right inside the flock
        xp = np.concatenate([x, junk])
        vp = np.concatenate([v, rng.normal(size=(5, 3))])
        mask = np.arange(n + 5) < n
        perm = rng.permutation(n + 5)  # padding need not be at the end
        got = np.asarray(acceleration(xp[perm], vp[perm], x_p, v_p, P, mask=mask[perm], graph=graph))
        inv = np.argsort(perm)
        got = got[inv]
        want = np.asarray(acceleration(x, v, x_p, v_p, P, graph=graph))
        np.testing.assert_allclose(got[:n], want, rtol=1e-12, atol=1e-13)
        assert np.all(got[n:] == 0.0)


def _loss(x, v, x_p, v_p, p, mask=None):
    return jnp.sum(acceleration(x, v, x_p, v_p, p, mask=mask) ** 2)


@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_values_and_gradients_finite_in_degenerate_states(dtype):
    x = np.array([[0, 0, 0], [0, 0, 0], [3, 0, 0], [9, 1, 0], [0, 0, 0]], dtype)  # 0,1 coincide
    v = np.array([[1, 0, 0], [0, 1, 0], [1, 1, 0], [0, 0, 0], [5, 5, 5]], dtype)
    mask = np.array([True, True, True, True, False])  # row 4 padded, sitting on bird 0
    pars = jax.tree_util.tree_map(lambda a: jnp.asarray(a, dtype), P)
    for x_p in (x[2], x[0]):  # pursuer sitting on bird 2, and on the coincident pair
        x_p = np.asarray(x_p, dtype)
        v_p = np.array([-1, 0, 0], dtype)
        a = acceleration(x, v, x_p, v_p, pars, mask=mask)
        assert np.all(np.isfinite(a))
        g_p, g_x, g_v, g_xp = jax.grad(_loss, argnums=(4, 0, 1, 2))(x, v, x_p, v_p, pars, mask)
        for leaf in jax.tree_util.tree_leaves((g_p, g_x, g_v, g_xp)):
            assert np.all(np.isfinite(leaf))
        for f in FIELDS:  # every FlockParams field receives a finite gradient
            assert np.isfinite(float(getattr(g_p, f)))
        assert np.all(np.isfinite(g_p.v_d))


def test_gradient_matches_finite_difference():
    x, v, x_p, v_p = CASES[10]
    f = lambda k_s, k_p: _loss(x, v, x_p, v_p, P.replace(k_s=k_s, k_p=k_p))  # noqa: E731
    g = jax.grad(f, argnums=(0, 1))(0.02, 10.0)
    h = 1e-6
    fd_s = (f(0.02 + h, 10.0) - f(0.02 - h, 10.0)) / (2 * h)
    fd_p = (f(0.02, 10.0 + h * 100) - f(0.02, 10.0 - h * 100)) / (200 * h)
    np.testing.assert_allclose(g[0], fd_s, rtol=1e-5)
    np.testing.assert_allclose(g[1], fd_p, rtol=1e-5)


def test_params_validation_names_the_field():
    with pytest.raises(ParameterError, match="k_g"):
        FlockParams.paper(k_g=0.0)
    with pytest.raises(ParameterError, match="k_s"):
        FlockParams.paper(k_s=-1.0)
    with pytest.raises(ParameterError, match="R_safe"):
        FlockParams.paper(R_safe=20.0)
    with pytest.raises(ParameterError, match="R_agg"):
        FlockParams.paper(R_agg=12.0)
    with pytest.raises(ParameterError, match="v_d"):
        FlockParams.paper(v_d=(np.nan, 0.0, 0.0))
    with pytest.raises(ParameterError, match="unknown"):
        FlockParams.paper(k_x=1.0)
    with pytest.raises(ParameterError, match="graph"):
        SimConfig(graph="knn:0")
    with pytest.raises(ParameterError, match="dt"):
        SimConfig(dt=-0.1)


def test_paper_table_I():
    p = FlockParams.paper()
    assert (p.R_safe, p.R_com, p.R_fear, p.R_agg) == (5.0, 15.0, 10.0, 5.0)
    assert (p.k_s, p.k_a, p.k_g, p.k_p) == (0.02, 0.4, 0.2, 10.0)
    np.testing.assert_array_equal(p.v_d, [1.0, 0.0, 0.0])


def test_vmap_over_params_field():
    x, v, x_p, v_p = CASES[4]
    ks = jnp.array([0.0, 0.02, 0.05])
    batched = jax.vmap(lambda k: acceleration(x, v, x_p, v_p, P.replace(k_s=k)))(ks)
    for i, k in enumerate(np.asarray(ks)):
        want = ref.acceleration(x, v, x_p, v_p, dict(pdict(P), k_s=float(k)))
        assert relerr(batched[i], want) <= 1e-10
