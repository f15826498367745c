"""The certificate: G's spectrum read against Assumptions 1-2, Lemma 1 and the time-scale
separation of Section III-C (step 3 of ``jaxflock.stability``), and ``certify`` (all steps)."""
from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from jaxflock.params import FlockParams, parse_graph
from jaxflock.stability.equilibrium import Equilibrium, _plane, find_equilibrium, initial_flock
from jaxflock.stability.jacobian import (ZERO_RTOL, _evaluate, _float64, rigid_modes,
                                         split_jacobian)

__all__ = ["StabilityReport", "analyse", "certify"]


# Spectral analysis
# ---------------------------------------------------------------------------------------------
@dataclasses.dataclass
class StabilityReport:
    """What ``analyse`` finds (see its docstring); ``as_dict()`` gives the CLI's JSON."""

    n: int
    graph: str
    k_g: float
    zero_eigenvalues: int
    max_real_nonzero: float
    slowest_rate: float
    assumption1: bool
    assumption2: bool
    zero_eigenvalues_A: int
    rigid_rank: int
    null_space_rigid: bool
    semisimple: bool
    null_space_form: bool
    stable: bool
    cg_modes: int
    modes_slower_than_k_g: int
    timescale_ratio: float
    timescale_separated: bool
    components: int
    strongly_connected: bool
    planar: bool
    collinear: bool
    zero_tol: float
    spectral_gap: float
    edges: int
    edges_compressed: int
    min_spacing: float
    max_spacing: float
    in_plane: dict | None
    out_of_plane: dict | None
    messages: list
    eigenvalues: np.ndarray
    equilibrium: Equilibrium | None = None

    def as_dict(self, spectrum: bool = False) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
               if f.name not in ("eigenvalues", "equilibrium")}
        if self.equilibrium is not None:
            eq = self.equilibrium
            out.update(residual=eq.residual, residual_relax=eq.residual_relax,
                       converged=eq.converged, relax_time_s=eq.relax_time,
                       newton_steps=eq.newton_steps, kicks=eq.kicks,
                       drift_speed=float(np.linalg.norm(eq.drift)), steady_motion=eq.motion)
        if spectrum:
            out["eigenvalues"] = [[float(e.real), float(e.imag)] for e in self.eigenvalues]
        return out


def _components(adj: np.ndarray) -> tuple[int, bool]:
    from scipy.sparse.csgraph import connected_components  # heavy: imported on use

    weak, _ = connected_components(adj, directed=True, connection="weak")
    strong, _ = connected_components(adj, directed=True, connection="strong")
    return int(weak), bool(strong == 1)


def _nullity(M: np.ndarray, rtol: float) -> tuple[int, np.ndarray]:
    """Numerical nullity and a null-space basis (columns) of M by SVD."""
    _, s, vh = np.linalg.svd(M)
    tol = rtol * (s[0] if s.size and s[0] > 0 else 1.0)
    k = int(np.sum(s <= tol))
    return k, vh[M.shape[0] - k:].conj().T if k else np.zeros((M.shape[1], 0))


def _block_summary(G_block, tol):
    ev = np.linalg.eigvals(G_block)
    zero = np.abs(ev) <= tol
    nz = ev[~zero]
    return dict(
        zero_eigenvalues=int(zero.sum()),
        max_real_nonzero=float(nz.real.max()) if nz.size else float("nan"),
        unstable=int(np.sum(nz.real > tol)),
        slowest_rate=float((-nz.real).min()) if nz.size else float("nan"),
    )


@_float64
def analyse(x, p: FlockParams, graph: str = "undirected",
            equilibrium: Equilibrium | None = None) -> StabilityReport:
    """Spectral certificate of Section III at the equilibrium ``x``.

    Zero test: an eigenvalue is zero when ``|lambda| <= ZERO_RTOL * max |lambda(G)|`` (the
    rounding scale of a 6n x 6n eigenproblem is ~1e-15 of that; ``spectral_gap`` reports the
    least non-zero |lambda| over the tolerance, so a count that hinges on the tolerance shows).

    * Assumption 1: A (= -G_vx / k_s) has exactly six zero eigenvalues; ``null_space_rigid``:
      N(A) equals N_u (Lemma 1's rigid motions). A flock whose interaction graph has several
      components has six per component and fails, with a message.
    * Assumption 2: (1) every eigenvalue of G has real part <= tol; (2) the zero eigenvalue is
      semisimple (nullity(G^2) == nullity(G)); (3) N(G) = {[n; 0] : n in N(A)}.
    * Time-scale separation: the 6-dimensional CG subspace (translations of x~ and of v~) is
      invariant with eigenvalues 0 (x3) and -k_g (x3); the internal spectrum is G on the
      quotient. ``slowest_rate`` = least decay rate -Re(lambda) over its non-zero eigenvalues
      (1/s); ``timescale_ratio`` = slowest_rate / k_g, ``timescale_separated`` = ratio > 1 (the
      flock re-synchronises faster than its CG relaxes to v_d); ``modes_slower_than_k_g``
      counts the internal non-zero modes that decay slower than the CG.
    * A planar equilibrium: G is rotated to (in-plane 1, in-plane 2, normal) coordinates, where
      it is block diagonal; ``in_plane`` and ``out_of_plane`` summarise the two blocks.

    Args:
      x: (n, 3) equilibrium positions, m.
      p: FlockParams.
      graph: ``"undirected"``, ``"knn:K"`` or ``"sknn:K"``.
      equilibrium: optional, attached to the report (its residual is reported).

    Returns:
      StabilityReport.
    """
    x = np.asarray(x, float)
    n = x.shape[0]
    k_s, k_g, R_safe = float(p.k_s), float(p.k_g), float(p.R_safe)
    ev_all = _evaluate(x, p, graph)
    G = np.asarray(ev_all["G"], float)
    A, B = split_jacobian(G, k_s)
    ev = np.linalg.eigvals(G)
    scale = float(np.abs(ev).max())
    tol = ZERO_RTOL * scale
    zero = np.abs(ev) <= tol
    nonzero = ev[~zero]
    messages: list[str] = []

    # graph facts
    adj = np.asarray(ev_all["adj"], bool)
    dist = np.sqrt(np.asarray(ev_all["d2"], float))
    components, strong = _components(adj)
    iu = np.triu_indices(n, 1)
    edges = int(adj.sum())
    compressed = int(np.sum(adj & (dist < R_safe)))

    a1 = _assumption1(x, A, graph, components, strong, equilibrium, messages)
    a2 = _assumption2(G, a1["NA"], a1["nullA"], zero, nonzero, tol, n, messages)
    internal = _internal_spectrum(G, ev, tol, scale, k_g, n)
    slowest, ratio = internal["slowest_rate"], internal["timescale_ratio"]

    # spacing and plane
    d_pairs = dist[iu]
    planar, collinear, vt = _plane(x, R_safe)
    in_plane = out_of_plane = None
    if planar and not collinear:
        in_plane, out_of_plane = _plane_blocks(G, vt, n, tol, compressed, edges, messages)
    nz_abs = np.abs(nonzero)
    gap = float(nz_abs.min() / tol) if nz_abs.size else float("inf")
    if gap < 100:
        messages.append(f"small spectral gap: the least non-zero |eigenvalue| is only {gap:.3g} "
                        f"times the zero tolerance")
    assumption1, assumption2 = a1["assumption1"], a2["assumption2"]
    if equilibrium is not None and not _equilibrium_messages(equilibrium, messages):
        assumption1 = assumption2 = False
    if a2["stable"] and not ratio > 1:
        messages.append(f"no time-scale separation: the slowest internal mode decays at "
                        f"{slowest:.3g} 1/s, {ratio:.3g} times k_g = {k_g:g} 1/s")

    return StabilityReport(
        n=n, graph=graph, k_g=k_g, zero_eigenvalues=int(zero.sum()),
        max_real_nonzero=float(nonzero.real.max()) if nonzero.size else float("nan"),
        slowest_rate=slowest, assumption1=assumption1, assumption2=assumption2,
        zero_eigenvalues_A=a1["zA"], rigid_rank=a1["rigid_rank"],
        null_space_rigid=a1["null_space_rigid"], semisimple=a2["semisimple"],
        null_space_form=a2["null_space_form"], stable=a2["stable"],
        cg_modes=internal["cg_modes"], modes_slower_than_k_g=internal["slower"],
        timescale_ratio=float(ratio), timescale_separated=bool(ratio > 1),
        components=components, strongly_connected=strong, planar=planar, collinear=collinear,
        zero_tol=float(tol), spectral_gap=gap, edges=edges, edges_compressed=compressed,
        min_spacing=float(d_pairs.min()), max_spacing=float(d_pairs.max()),
        in_plane=in_plane, out_of_plane=out_of_plane, messages=messages, eigenvalues=ev,
        equilibrium=equilibrium,
    )


def _assumption1(x, A, graph: str, components: int, strong: bool, equilibrium,
                 messages: list[str]) -> dict:
    """Assumption 1: A has exactly six zero eigenvalues and N(A) is N_u, Lemma 1's rigid
    motions. Appends the reasons of a failure to ``messages``; returns the facts."""
    n = x.shape[0]
    evA = np.linalg.eigvals(A)
    tolA = ZERO_RTOL * max(float(np.abs(evA).max()), 1e-300)
    zA = int(np.sum(np.abs(evA) <= tolA))
    U = rigid_modes(x)
    su = np.linalg.svd(U, compute_uv=False)
    rigid_rank = int(np.sum(su > 1e-9 * su[0]))
    nullA, NA = _nullity(A, ZERO_RTOL)
    Uq = np.linalg.svd(U, full_matrices=False)[0][:, :rigid_rank]  # orthonormal basis of N_u
    resid = NA - Uq @ (Uq.T @ NA) if NA.size else np.zeros((3 * n, 0))
    null_space_rigid = bool(nullA == rigid_rank and (resid.size == 0 or np.abs(resid).max() < 1e-6))
    assumption1 = bool(zA == 6 and null_space_rigid)
    if components > 1:
        messages.append(
            f"the flock is disconnected: its interaction graph has {components} components, so "
            f"A has {zA} zero eigenvalues (six rigid motions per component), not six; "
            f"Assumption 1 fails")
    elif not strong and graph != "undirected":
        messages.append("the directed graph is not strongly connected (Assumption 1 is only "
                        "guaranteed for strongly connected, balanced digraphs)")
    if components == 1 and zA != 6:
        if rigid_rank < 6:
            messages.append(f"the equilibrium is collinear or degenerate: only {rigid_rank} rigid "
                            f"modes exist, A has {zA} zero eigenvalues")
        elif zA > 6:
            messages.append(f"A has {zA} zero eigenvalues, not six: the equilibrium has "
                            f"{zA - 6} non-rigid zero-stiffness (mechanism) modes")
        else:
            messages.append(f"A has only {zA} zero eigenvalues: rigid rotations are not in N(A), "
                            f"so the birds' forces do not vanish (a drifting steady state of a "
                            f"directed graph, or no equilibrium)")
    if equilibrium is not None and float(np.linalg.norm(equilibrium.drift)) > 1e-9:
        messages.append(f"the steady state drifts at {np.linalg.norm(equilibrium.drift):.3g} m/s "
                        f"relative to v_d (every bird feels the same net force, f(x, v) != 0 in "
                        f"eq. 14): not an equilibrium of eq. (7) in the strict sense")
    return dict(zA=zA, rigid_rank=rigid_rank, nullA=nullA, NA=NA,
                null_space_rigid=null_space_rigid, assumption1=assumption1)


def _assumption2(G, NA, nullA: int, zero, nonzero, tol: float, n: int,
                 messages: list[str]) -> dict:
    """Assumption 2: (1) every eigenvalue of G has real part <= tol; (2) the zero eigenvalue is
    semisimple; (3) N(G) = {[n; 0] : n in N(A)}. Appends failures to ``messages``."""
    stable = bool(nonzero.size == 0 or nonzero.real.max() <= tol)
    null_G, NG = _nullity(G, ZERO_RTOL)
    null_GT, MG = _nullity(G.T, ZERO_RTOL)
    # Semisimple zero eigenvalue <=> no Jordan chain <=> the left and right null spaces pair
    # non-degenerately: M^T N (cosines of their principal angles) is nonsingular. Unlike
    # nullity(G^2), this does not square the small non-zero eigenvalues into the tolerance.
    if null_G and null_G == null_GT:
        pairing = float(np.linalg.svd(MG.conj().T @ NG, compute_uv=False).min())
    else:
        pairing = 0.0
    semisimple = bool(null_G == int(zero.sum()) and pairing > 1e-6)
    if NG.size:
        v_part = np.abs(NG[3 * n:]).max()
        nx = NG[: 3 * n]
        if nullA:
            nx_res = nx - NA @ np.linalg.lstsq(NA, nx, rcond=None)[0]
            in_nullA = np.abs(nx_res).max() < 1e-6
        else:
            in_nullA = False
        null_space_form = bool(v_part < 1e-6 and in_nullA and null_G == nullA)
    else:
        null_space_form = False
    assumption2 = bool(stable and semisimple and null_space_form)
    if not stable:
        messages.append(f"G has {int(np.sum(nonzero.real > tol))} eigenvalue(s) with positive "
                        f"real part (largest {nonzero.real.max():.3g} 1/s): the equilibrium is "
                        f"unstable; Assumption 2 fails")
    if not semisimple:
        messages.append(f"the zero eigenvalue is not semisimple (algebraic {int(zero.sum())}, "
                        f"geometric {null_G}, least left/right null-space cosine {pairing:.3g})")
    return dict(stable=stable, semisimple=semisimple, null_space_form=null_space_form,
                assumption2=assumption2)


def _internal_spectrum(G, ev, tol: float, scale: float, k_g: float, n: int) -> dict:
    """The CG subspace (translations of x~ and of v~: eigenvalues 0 x3 and -k_g x3) and the
    internal spectrum, G on the quotient: its slowest decay rate and the time-scale ratio."""
    T = np.zeros((6 * n, 6))
    for c in range(3):
        T[c * n:(c + 1) * n, c] = 1.0
        T[3 * n + c * n: 3 * n + (c + 1) * n, 3 + c] = 1.0
    T /= np.sqrt(n)
    full_q, _ = np.linalg.qr(np.concatenate([T, np.eye(6 * n)], axis=1))
    W = full_q[:, 6:6 * n]
    ev_int = np.linalg.eigvals(W.T @ G @ W)
    int_nz = ev_int[np.abs(ev_int) > tol]
    slowest = float((-int_nz.real).min()) if int_nz.size else float("nan")
    slower = int(np.sum(-int_nz.real < k_g))
    cg_modes = int(np.sum(np.abs(ev + k_g) <= 1e-6 * max(k_g, scale * 1e-8)))
    return dict(slowest_rate=slowest, slower=slower, cg_modes=cg_modes,
                timescale_ratio=slowest / k_g)


def _plane_blocks(G, vt, n: int, tol: float, compressed: int, edges: int,
                  messages: list[str]):
    """A planar equilibrium: G rotated to (in-plane 1, in-plane 2, normal) coordinates, where
    it is block diagonal -> (in-plane summary, out-of-plane summary)."""
    Rm = vt  # rows: in-plane 1, in-plane 2, normal
    T3 = np.kron(Rm, np.eye(n))
    T6 = np.kron(np.eye(2), T3)
    Gr = T6 @ G @ T6.T
    idx_in = np.concatenate([np.arange(0, 2 * n), 3 * n + np.arange(0, 2 * n)])
    idx_out = np.concatenate([np.arange(2 * n, 3 * n), 3 * n + np.arange(2 * n, 3 * n)])
    coupling = max(np.abs(Gr[np.ix_(idx_in, idx_out)]).max(),
                   np.abs(Gr[np.ix_(idx_out, idx_in)]).max())
    in_plane = _block_summary(Gr[np.ix_(idx_in, idx_in)], tol)
    out_of_plane = _block_summary(Gr[np.ix_(idx_out, idx_out)], tol)
    out_of_plane["coupling_to_in_plane"] = float(coupling)
    if out_of_plane["unstable"]:
        messages.append(
            f"planar equilibrium: stable in its plane ({in_plane['unstable']} unstable "
            f"in-plane modes) but {out_of_plane['unstable']} out-of-plane mode(s) grow "
            f"(largest rate {out_of_plane['max_real_nonzero']:.3g} 1/s): compressed edges "
            f"({compressed} of {edges} directed edges shorter than R_safe) buckle the "
            f"sheet; see docs/theory.md")
    return in_plane, out_of_plane


def _equilibrium_messages(equilibrium, messages: list[str]) -> bool:
    """What the equilibrium search says about the spectrum (rigid motion, divergence,
    non-convergence) into ``messages``; False when it did not converge (Assumptions 1-2 are
    statements about an equilibrium and are then reported false)."""
    if equilibrium.motion.get("omega_rad_s", 0.0) > 1e-7:
        mo = equilibrium.motion
        messages.append(f"after relaxation the flock moves rigidly: it rotates at "
                        f"{mo['omega_rad_s']:.3g} rad/s and drifts at {mo['cg_drift_m_s']:.3g} m/s "
                        f"relative to v_d (non-rigid part {mo['nonrigid_m_s']:.2g} m/s)")
    if equilibrium.diverged:
        messages.append("the relaxation diverged (dt too large for semi-implicit Euler on this "
                        "flock): no equilibrium was found; lower --dt")
    if not equilibrium.converged:
        messages.append(f"the equilibrium search did not converge (residual "
                        f"{equilibrium.residual:.3g} m/s^2): the spectrum is of a near-equilibrium "
                        f"and Assumptions 1-2, which are statements about an equilibrium, are "
                        f"reported false")
        return False
    return True


@_float64
def certify(n: int, p: FlockParams, graph: str = "undirected", shape: str = "3d", seed: int = 0,
            t_relax: float = 1000.0, dt: float = 0.05) -> StabilityReport:
    """``initial_flock`` -> ``find_equilibrium`` -> ``analyse`` for n birds (the CLI's path)."""
    parse_graph(graph)
    x0 = initial_flock(shape, n, p, seed)
    eq = find_equilibrium(x0, p, graph, t_relax=t_relax, dt=dt)
    return analyse(eq.x, p, graph, equilibrium=eq)

