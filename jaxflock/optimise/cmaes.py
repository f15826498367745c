"""CMA-ES (Hansen's ``cma`` package, the reference implementation) for the trainer, with a
resume that is bit-exact by construction and needs no pickle.

``cma.CMAEvolutionStrategy`` is deterministic given its seed, its normal draws and the fitness
values it is told. The draws come from our own ``numpy.random.Generator`` (the ``randn``
option), seeded by the spec's ``es.seed``; the checkpoint stores every generation's fitness
vector; a resume builds a fresh strategy and replays ``ask`` / ``tell`` with the recorded
fitness (host-side NumPy, no rollout), which reproduces the interrupted run's state exactly.
The strategy minimises: it is told ``-fitness``.
"""
from __future__ import annotations

import numpy as np

__all__ = ["CMA"]


class CMA:
    """A CMA-ES over theta (dim,), population ``popsize``, initial step ``sigma0``."""

    def __init__(self, theta0, sigma0: float, popsize: int, seed: int):
        import cma

        self._rng = np.random.default_rng([int(seed), 7])
        self.es = cma.CMAEvolutionStrategy(
            np.asarray(theta0, np.float64), float(sigma0),
            {"popsize": int(popsize), "seed": int(seed) + 1, "verbose": -9,
             "randn": lambda lam, n: self._rng.standard_normal((lam, n)),
             "maxiter": 10**9, "tolfun": 0, "tolx": 0, "tolfunhist": 0, "tolstagnation": 10**9,
             "tolflatfitness": 10**9, "CMA_mirrors": 0})
        self.told: list[np.ndarray] = []

    @property
    def mean(self) -> np.ndarray:
        return np.asarray(self.es.mean, np.float64).copy()

    def ask(self) -> np.ndarray:
        """(popsize, dim) the generation's members."""
        self._pop = np.asarray(self.es.ask(), np.float64)
        return self._pop

    def tell(self, fitness) -> None:
        f = np.asarray(fitness, np.float64)
        self.es.tell(list(self._pop), list(-f))
        self.told.append(f.copy())

    @classmethod
    def replay(cls, theta0, sigma0: float, popsize: int, seed: int, told) -> "CMA":
        """The strategy after the generations whose fitness vectors are ``told`` (G, popsize)."""
        s = cls(theta0, sigma0, popsize, seed)
        for f in np.asarray(told, np.float64).reshape(-1, int(popsize)):
            s.ask()
            s.tell(f)
        return s
