"""The D_p,min search of Section VI: the least start distance from which herding succeeds, by
simulation, next to Theorem 2's prediction (eq. 20) from the same run's measured theta, tau_e and
tau_f.

Search (for many scenarios at once; each scenario's result depends only on its own row and key):

1. Bracket: ``candidates`` start distances evenly spaced in ``[lo, hi]``, each run with the
   scenario's key (the same key at every distance, so success(D) is as
   close to monotone as the dynamics allow).
2. Let ``f`` be the largest failing candidate and ``s`` the next one above it: D_p,min lies in
   ``(f, s]`` -- "herding beyond this distance succeeds" (the paper's meaning), so a success
   below a failure does not count.
3. Refine: ``candidates`` points evenly inside ``(f, s)``, new ``(f, s)`` as in 2;
   repeat while ``s - f > tol``. Each round divides the bracket by ``candidates + 1``: a
   (candidates+1)-section search, bisection generalised to a vmapped batch of points per round
   (the initial bracket needs ``candidates >= 2``).

How it runs: a round's answer needs only its largest failing candidate and those above it, so
the candidates run from the top down in chunks of the compiled batch program and those below a
known failure never run; each scenario moves to its next round as soon as its own round is
decided (``dpmin_search``). The answer is that of running every candidate, bit for bit.

Reported: ``dpmin_m = s`` (the least start distance verified to succeed), ``dpmin_lo_m = f``,
``dpmin_evaluations`` (the rollouts the scenario ran), ``dpmin_status`` (``ok``; ``below_lo``: every candidate succeeded, D_p,min <= lo, reported as lo;
``above_hi``: the largest candidate failed, NaN; ``start_fragmented``: the row's initial flock
is already in several groups under the R_com graph, so no start distance can succeed: no rollout
is run and dpmin_m is NaN), and the summary metrics of the run at ``s``
(as float64, NaN where there is none),
including ``theta_rad``, ``tau_e_s``, ``tau_f_s`` and ``dpmin_theorem2_m`` (eq. 20 with
R_div = R_PZ + s of the row), and ``dpmin_eq18_m``: eq. (18) with rho_F the largest push
||F_p|| over the permissible set X_p (R_min <= distance <= R_fear) of the row's initial flock
(``geometry.push_bound``), k_g and ||v_d|| of the flock's parameters.
"""
from __future__ import annotations

import collections
import math
from typing import Any, Sequence

import numpy as np

from jaxflock.sweep.batch import dispatch, gather
from jaxflock.theory import dpmin_theorem2

__all__ = ["dpmin_search", "theorem2", "eq18", "n_rounds", "start_fragmented"]


def eq18(kind, cfg, row: dict) -> float:
    """Eq. (18) for a row: R_div cot(theta_max), sin(theta_max) = rho_F / (k_g ||v_d||), rho_F
    of the row's initial flock at its approach bound R_min (m; NaN where the kind has no flock
    or R_min >= R_fear)."""
    from jaxflock.herding.geometry import push_bound
    from jaxflock.theory import dpmin_eq18

    try:
        sc = kind.build(dict(row, start_distance=100.0), cfg)
        fp, hp = sc.flock, sc.herd
        x0 = np.asarray(sc.x0, float)[np.asarray(sc.mask, bool)]
        R_min, R_fear = float(hp.R_min), float(fp.R_fear)
    except (AttributeError, KeyError, TypeError):
        return float("nan")
    if not 0 < R_min < R_fear:
        return float("nan")
    rho_F, _ = push_bound(x0, None, float(fp.k_p), R_fear, R_min)
    v_d = np.asarray(fp.v_d, float)
    return float(dpmin_eq18(float(kind.R_div(row)), rho_F, float(fp.k_g),
                            float(np.hypot(v_d[0], v_d[1]))))


def start_fragmented(kind, cfg, row: dict) -> bool:
    """Whether the row's initial flock is already in more than one group of the graph
    ``||x_i - x_j|| <= R_com`` (``metrics.n_components``, the world's own fragmentation test at
    t = 0): then every run of it counts as fragmented and a D_p,min search would report
    ``above_hi`` for no herding reason (a 256-bird dense Table I flock relaxes into several
    groups). False where the kind has no flock."""
    from jaxflock import metrics

    try:
        sc = kind.build(dict(row, start_distance=100.0), cfg)
        x0, mask, R_com = sc.x0, sc.mask, sc.flock.R_com
    except (AttributeError, KeyError, TypeError):
        return False
    return bool(int(metrics.n_components(x0, R_com, mask)) > 1)


def theorem2(R_div: float, theta: float, tau_e: float, tau_f: float) -> float:
    """Eq. (20): R_div cot(theta) (1 + tau_f / tau_e), m. NaN where the measurement has no
    engagement (theta outside (0, pi/2], tau_e <= 0, tau_f < 0 or a NaN)."""
    vals = (R_div, theta, tau_e, tau_f)
    if not all(math.isfinite(float(v)) for v in vals):
        return float("nan")
    if not (R_div > 0 and 0 < theta <= math.pi / 2 and tau_e > 0 and tau_f >= 0):
        return float("nan")
    return float(dpmin_theorem2(float(R_div), float(theta), float(tau_e), float(tau_f)))


def n_rounds(settings) -> int:
    """Refinement rounds after the bracket: each divides the bracket width by candidates + 1."""
    h0 = (settings.hi - settings.lo) / (settings.candidates - 1)
    if h0 <= settings.tol:
        return 0
    return int(math.ceil(math.log(h0 / settings.tol) / math.log(settings.candidates + 1) - 1e-12))


def _update(cands: np.ndarray, succ: np.ndarray, f: float, s: float):
    """Given candidate distances inside (f, s) and their success, the new bracket (f', s')
    and the index of s' among the candidates (-1 if s' = s)."""
    fail = np.flatnonzero(~succ)
    if len(fail) == 0:
        return f, float(cands[0]), 0
    j = int(fail[-1])
    if j == len(cands) - 1:
        return float(cands[j]), s, -1
    return float(cands[j]), float(cands[j + 1]), j + 1


class _Search:
    """One scenario's search: the round's candidates, what is known of them, the bracket."""

    def __init__(self, cands: np.ndarray):
        self.round = 0
        self.f, self.s = math.nan, math.nan
        self.status = "ok"
        self.best: dict[str, Any] | None = None
        self.evals = 0
        self.finished = False
        self.start(cands)

    def start(self, cands: np.ndarray) -> None:
        self.cands = cands
        self.res: dict[int, dict[str, Any]] = {}
        self.floor = -1  # the largest candidate index known to fail (-1: none yet)
        self.next = len(cands) - 1  # the next candidate to run, from the top down

    def pending(self) -> bool:
        return not self.finished and self.next > self.floor

    def decided(self) -> bool:
        """The round's answer is known: every candidate above the largest failure has run (and
        succeeded), and that failure is the largest there is (or every candidate succeeded)."""
        return all(i in self.res for i in range(self.floor + 1, len(self.cands)))


def dpmin_search(kind, cfg, rows: Sequence[dict], ids: Sequence[int], root_seed: int, settings,
                 chunk_size: int, mesh=None, lanes: int = 4,
                 depth: int = 3) -> dict[str, np.ndarray]:
    """D_p,min for each row (see the module docstring). Returns {column: (len(rows),)}.

    A round's answer is the largest failing candidate and the one above it, so candidates run
    from the top down and those below a known failure are never run: each chunk of
    ``chunk_size`` rollouts takes, scenario by scenario, the highest candidates not yet run,
    and a scenario whose round is decided starts its next round at once (no wait for the
    other scenarios). Every rollout is one of the candidates the full rounds would run, with
    the same inputs and key, in the same compiled program: the results are those of running
    every candidate, bit for bit, whatever the chunk size, the order or the neighbours.
    ``dpmin_evaluations`` counts the rollouts a scenario ran.

    Args:
      kind: a scenario kind with ``supports_dpmin`` (it reads ``start_distance`` of a row and
        reports ``success``, ``theta_rad``, ``tau_e_s``, ``tau_f_s``) and ``R_div(row)``.
      cfg: the bucket's static config. rows, ids: the scenarios and their ids.
      root_seed: spec seed; chunk_size: rollouts per compiled call; mesh: optional device mesh;
      lanes: vmap width (see ``batch.compiled``); depth: chunks in flight at once (3: two
        running, one queued, as ``batch.evaluate`` keeps them).
    """
    K = int(settings.candidates)
    S = len(rows)
    lo, hi = float(settings.lo), float(settings.hi)
    rounds = n_rounds(settings)
    bracket = np.linspace(lo, hi, K)
    searches = [_Search(bracket) for _ in range(S)]
    for sr, row in zip(searches, rows):
        if start_fragmented(kind, cfg, row):
            sr.status, sr.finished = "start_fragmented", True

    def resolve(i: int) -> None:
        """Close scenario i's decided round; start its next one (or finish it)."""
        sr = searches[i]
        j, c = sr.floor, sr.cands
        if sr.round == 0:
            if j < 0:
                sr.status, sr.f, sr.s, sr.best = "below_lo", math.nan, lo, sr.res[0]
            elif j == K - 1:
                sr.status, sr.f, sr.s = "above_hi", hi, math.nan
            else:
                sr.f, sr.s, sr.best = float(c[j]), float(c[j + 1]), sr.res[j + 1]
        elif j < 0:
            sr.s, sr.best = float(c[0]), sr.res[0]
        elif j == K - 1:
            sr.f = float(c[j])
        else:
            sr.f, sr.s, sr.best = float(c[j]), float(c[j + 1]), sr.res[j + 1]
        if sr.round < rounds and sr.status == "ok" and sr.s - sr.f > settings.tol:
            sr.round += 1
            sr.start(sr.f + (sr.s - sr.f) * np.arange(1, K + 1) / (K + 1))
        else:
            sr.finished = True

    def next_chunk() -> list[tuple[int, int, int]]:
        """Up to chunk_size (scenario, round, candidate index): each scenario's highest
        candidates not yet run, one per scenario per pass."""
        out: list[tuple[int, int, int]] = []
        while len(out) < chunk_size:
            took = False
            for i, sr in enumerate(searches):
                if len(out) < chunk_size and sr.pending():
                    out.append((i, sr.round, sr.next))
                    sr.next -= 1
                    took = True
            if not took:
                break
        return out

    def launch(work: list[tuple[int, int, int]]):
        inputs = [kind.build(dict(rows[i], start_distance=float(searches[i].cands[c])), cfg)
                  for i, _, c in work]
        rid = [int(ids[i]) for i, _, _ in work]
        return work, dispatch(kind, cfg, inputs, rid, root_seed, chunk_size, mesh, lanes)

    queue: collections.deque = collections.deque()
    while True:
        while len(queue) < max(int(depth), 1):
            work = next_chunk()
            if not work:
                break
            queue.append(launch(work))
        if not queue:
            break
        work, pending = queue.popleft()
        res = gather(pending)
        touched = []
        for a, (i, r, c) in enumerate(work):
            sr = searches[i]
            sr.evals += 1
            if r != sr.round or sr.finished:
                continue  # a round already decided without it
            sr.res[c] = {k: v[a] for k, v in res.items()}
            if not bool(res["success"][a]):
                sr.floor = max(sr.floor, c)
            touched.append(i)
        for i in dict.fromkeys(touched):
            sr = searches[i]
            while not sr.finished and sr.decided():
                resolve(i)
    return _columns(kind, cfg, rows, searches)


def _columns(kind, cfg, rows: Sequence[dict], searches) -> dict[str, np.ndarray]:
    """The search's columns per scenario, then the metrics of the run at dpmin_m."""
    S = len(rows)
    f = np.asarray([sr.f for sr in searches], np.float64)
    s = np.asarray([sr.s for sr in searches], np.float64)
    status = np.array([sr.status for sr in searches], dtype=object)
    best = [sr.best for sr in searches]
    evals = np.asarray([sr.evals for sr in searches], dtype=np.int64)
    # columns: the search's own, then the metrics of the run at dpmin_m (NaN where none)
    names: list[str] = []
    for b in best:
        if b is not None:
            names = list(b)
            break
    out: dict[str, np.ndarray] = dict(dpmin_m=s, dpmin_lo_m=f,
                                      dpmin_status=status.astype(str),
                                      dpmin_evaluations=evals)
    th2 = np.full(S, np.nan)
    for i in range(S):
        if best[i] is not None:
            b = best[i]
            th2[i] = theorem2(kind.R_div(rows[i]), float(b["theta_rad"]), float(b["tau_e_s"]),
                              float(b["tau_f_s"]))
    out["dpmin_theorem2_m"] = th2
    out["dpmin_eq18_m"] = np.asarray([eq18(kind, cfg, rows[i]) for i in range(S)], np.float64)
    for k in names:
        # float64 throughout (bools as 0/1): rows without a successful run hold NaN, and every
        # part of a sweep must have the same column types
        out[k] = np.asarray([float(b[k]) if b is not None else np.nan for b in best],
                            dtype=np.float64)
    return out
