"""The Section III certificate (jaxflock.stability): autodiff Jacobian against an independent
NumPy linearisation (eq. 10 where it holds, the full one elsewhere), six zero eigenvalues for
relaxed connected 3-D flocks, the planar special case, a disconnected flock, and the linear
prediction of a planar flock's buckling checked against the nonlinear simulation."""
import functools

import numpy as np
import pytest

from jaxflock import FlockParams, stability
from jaxflock.integrate import flock_rollout

P = FlockParams.paper()


# ----------------------------------------------------------------------------- NumPy reference
def _adjacency(x, R_com, k=None):
    n = len(x)
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)
    adj = (d <= R_com) & ~np.eye(n, dtype=bool)
    if k is not None:
        for i in range(n):
            cand = [j for j in np.argsort(d[i]) if adj[i, j]]
            keep = set(cand[:k])
            for j in range(n):
                adj[i, j] = j in keep
    return adj


def _reference_G(x, p, adj, eq10=True):
    """G of eq. (9) with loops. eq10: A from eq. (10), (3 / R_safe^2) e e^T per edge (valid
    when ||e|| = R_safe); else d/de [(1 - R^3/|e|^3) e] = Q I + 3 R^3 e e^T / |e|^5.
    Index of (component c, bird i) in the paper's stacking: c * n + i."""
    n = len(x)
    k_s, k_a, k_g, R = (float(p.k_s), float(p.k_a), float(p.k_g), float(p.R_safe))
    A = np.zeros((3 * n, 3 * n))
    B = k_g * np.eye(3 * n)
    for i in range(n):
        for j in range(n):
            if not adj[i, j]:
                continue
            e = x[j] - x[i]
            d = np.sqrt(e @ e)
            if eq10:
                M = 3.0 / R**2 * np.outer(e, e)
            else:
                M = (1 - R**3 / d**3) * np.eye(3) + 3 * R**3 / d**5 * np.outer(e, e)
            for a in range(3):
                B[a * n + i, a * n + i] += k_a
                B[a * n + i, a * n + j] -= k_a
                for b in range(3):
                    # acceleration_i = k_s sum_j Q e_ij  =>  -k_s A = d acc / d x
                    A[a * n + i, b * n + j] -= M[a, b]
                    A[a * n + i, b * n + i] += M[a, b]
    G = np.zeros((6 * n, 6 * n))
    G[: 3 * n, 3 * n:] = np.eye(3 * n)
    G[3 * n:, : 3 * n] = -k_s * A
    G[3 * n:, 3 * n:] = -B
    return G, A


def _rotation(seed):
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((3, 3)))
    return q


def _tetrahedron(R):
    v = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    v = v / np.linalg.norm(v[0] - v[1]) * R
    return v @ _rotation(3).T + np.array([3.0, -2.0, 7.0])


# ----------------------------------------------------------------------------- eq. 10
def test_autodiff_G_equals_eq10_on_stress_free_tetrahedron():
    x = _tetrahedron(float(P.R_safe))
    d = np.linalg.norm(x[:, None] - x[None], axis=-1)[np.triu_indices(4, 1)]
    np.testing.assert_allclose(d, 5.0, rtol=1e-14)  # every edge at R_safe: eq. 10 holds
    force = np.asarray(stability.comoving_force(stability._flat(x), P))
    assert np.abs(force).max() < 1e-15  # it is an equilibrium of eq. 7
    G = stability.jacobian(x, P)
    G_ref, A_ref = _reference_G(x, P, _adjacency(x, float(P.R_com)))
    np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-14)
    # By hand: per edge (3 / R^2) e e^T = 3 e^ e^T, and a regular tetrahedron of unit springs has
    # stiffness eigenvalues 4 (breathing), 2 (x3), 1 (x2): A has 0 (x6), 3, 3, 6, 6, 6, 12.
    evA = np.sort(np.linalg.eigvalsh(A_ref))
    np.testing.assert_allclose(evA, [0] * 6 + [3, 3, 6, 6, 6, 12], atol=1e-12)
    r = stability.analyse(x, P)
    assert r.zero_eigenvalues == 6 and r.assumption1 and r.assumption2
    assert r.max_real_nonzero < 0 and r.cg_modes == 3
    # slowest mode: the softest stiffness 3 with damping k_g + k_a * 4 (K4 Laplacian), the slow
    # root of s^2 + b s + 3 k_s = 0
    b = float(P.k_g) + 4 * float(P.k_a)
    assert r.slowest_rate == pytest.approx((b - np.sqrt(b * b - 12 * float(P.k_s))) / 2, rel=1e-9)


def test_autodiff_G_equals_eq10_on_equilateral_triangle():
    R = float(P.R_safe)
    x = np.array([[0, 0, 0], [R, 0, 0], [R / 2, R * np.sqrt(3) / 2, 0]]) @ _rotation(5).T
    G = stability.jacobian(x, P)
    G_ref, _ = _reference_G(x, P, _adjacency(x, float(P.R_com)))
    np.testing.assert_allclose(G, G_ref, rtol=0, atol=1e-14)


@pytest.mark.parametrize("graph, k", [("undirected", None), ("knn:3", 3)])
def test_autodiff_G_equals_full_linearisation_off_equilibrium(graph, k):
    # Away from R_safe eq. 10 drops Q(e0) de; the full linearisation keeps it. Random
    # (non-equilibrium) positions: the Jacobian of eq. 7 is the same formula anywhere.
    rng = np.random.default_rng(7)
    x = rng.uniform(-6, 6, (7, 3))
    G = stability.jacobian(x, P, graph)
    adj = _adjacency(x, float(P.R_com), k)
    G_full, _ = _reference_G(x, P, adj, eq10=False)
    np.testing.assert_allclose(G, G_full, rtol=0, atol=1e-13)
    G_eq10, _ = _reference_G(x, P, adj, eq10=True)
    assert np.abs(G - G_eq10).max() > 1e-3  # eq. 10 is not the Jacobian off R_safe
    # the library's own closed form agrees too (both forms)
    np.testing.assert_allclose(stability.closed_form_jacobian(x, P, graph), G_full, atol=1e-13)
    np.testing.assert_allclose(stability.closed_form_jacobian(x, P, graph, form="eq10"), G_eq10,
                               atol=1e-13)


def test_planar_stress_free_rhombus_has_more_than_six_zeros():
    # Two equilateral triangles sharing an edge, R_com below the long diagonal (sqrt(3) R_safe):
    # five edges at R_safe, so eq. 10 is exact, and every edge lies in the plane: the
    # out-of-plane stiffness vanishes (4 zeros) on top of the 3 in-plane rigid modes.
    p = FlockParams.paper(R_com=8.0)
    R = float(p.R_safe)
    x = np.array([[0, 0, 0], [R, 0, 0], [R / 2, R * np.sqrt(3) / 2, 0],
                  [R / 2, -R * np.sqrt(3) / 2, 0]])
    r = stability.analyse(x, p)
    assert r.planar and r.edges == 10
    assert r.out_of_plane["zero_eigenvalues"] == 4
    assert r.in_plane["zero_eigenvalues"] == 3
    assert r.zero_eigenvalues == 7 and r.zero_eigenvalues_A == 7
    assert not r.assumption1 and any("mechanism" in m for m in r.messages)
    assert r.stable  # no growing mode: the extra zero is neutral, not unstable


# ----------------------------------------------------------------------------- relaxed flocks
@functools.lru_cache(maxsize=None)
def _certified(n, shape="3d", graph="undirected"):
    return stability.certify(n, P, graph, shape, seed=0)


@pytest.mark.parametrize("n", [5, 16, 30])
def test_relaxed_3d_flocks_have_six_zero_eigenvalues_and_decay(n):
    r = _certified(n)
    eq = r.equilibrium
    assert eq.converged and eq.residual < 1e-12  # m/s^2, a polished equilibrium
    assert not r.planar and r.components == 1
    assert r.zero_eigenvalues == 6 and r.zero_eigenvalues_A == 6
    assert r.spectral_gap > 100  # the count does not hinge on the tolerance
    assert r.assumption1 and r.null_space_rigid
    assert r.assumption2 and r.semisimple and r.null_space_form
    assert r.max_real_nonzero < 0
    assert r.cg_modes == 3  # the CG velocity relaxes at exactly k_g (Section V)
    ev = r.eigenvalues
    nonzero = ev[np.abs(ev) > r.zero_tol]
    assert np.all(nonzero.real < 0)
    # Lemma 1: the rigid motions are in N(A)
    A = stability.split_jacobian(stability.jacobian(eq.x, P), P.k_s)[0]
    U = stability.rigid_modes(eq.x)
    assert np.abs(A @ U).max() < 1e-10 * np.abs(A).max()
    # Table I: the slowest internal mode is far slower than the CG (no time-scale separation)
    assert 0 < r.slowest_rate < float(P.k_g)
    assert not r.timescale_separated


def test_planar_flock_in_plane_stable_out_of_plane_buckles():
    r = _certified(16, "dense")
    assert r.planar and r.equilibrium.converged
    assert r.out_of_plane["coupling_to_in_plane"] < 1e-14  # the blocks decouple exactly
    # in-plane: 2 translations + 1 rotation, the rest decays
    assert r.in_plane["zero_eigenvalues"] == 3 and r.in_plane["unstable"] == 0
    assert r.in_plane["max_real_nonzero"] < 0
    # out of plane: 1 translation + 2 tilts are zero; compressed edges make the rest grow
    assert r.out_of_plane["zero_eigenvalues"] == 3
    assert r.out_of_plane["unstable"] > 0 and r.edges_compressed > 0
    assert r.zero_eigenvalues == 6 and r.assumption1 and not r.assumption2
    # Why (docs/theory.md): force balance gives the virial sum_edges Q_ij e_ij e_ij^T = 0, so
    # Q (increasing in |e|) averages <= 0 over the edges, and the out-of-plane stiffness, the
    # Q-weighted Laplacian, has a negative direction unless every edge sits at R_safe.
    x = r.equilibrium.x
    e = x[None, :, :] - x[:, None, :]
    d = np.linalg.norm(e, axis=-1)
    edge = (d <= float(P.R_com)) & ~np.eye(16, dtype=bool)
    Q = np.where(edge, 1 - float(P.R_safe) ** 3 / np.where(edge, d, 1.0) ** 3, 0.0)
    virial = np.einsum("ij,ija,ijb->ab", Q, e, e)
    assert np.abs(virial).max() < 1e-10
    assert Q[edge].mean() < 0


def test_planar_pentagon_buckling_rate_matches_nonlinear_simulation():
    r = stability.certify(5, P, "undirected", "dense", seed=0, t_relax=300.0)
    rate = r.out_of_plane["max_real_nonzero"]
    assert rate > 0
    x = r.equilibrium.x.copy()
    rng = np.random.default_rng(1)
    x[:, 2] += 1e-6 * rng.standard_normal(5)
    v = np.broadcast_to(np.asarray(P.v_d), x.shape)
    spreads = []
    for _ in range(3):  # 3 x 40 s
        x, v = flock_rollout(x, v, P, steps=800, dt=0.05)
        z = np.asarray(x)[:, 2]
        spreads.append(np.std(z - np.mean(z)))
    measured = np.log(spreads[2] / spreads[1]) / 40.0
    assert spreads[2] < 0.1  # still linear
    assert measured == pytest.approx(rate, rel=0.05)


def test_disconnected_flock_fails_assumption1():
    r = stability.certify(10, P, "undirected", "split", seed=0, t_relax=300.0)
    assert r.components == 2
    assert r.zero_eigenvalues_A == 12 and r.zero_eigenvalues == 12
    assert not r.assumption1
    assert any("disconnected" in m and "Assumption 1 fails" in m for m in r.messages)
