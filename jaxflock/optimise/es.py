"""OpenAI-ES (Salimans et al. 2017) with antithetic sampling, centred-rank fitness shaping and
Adam, in NumPy float64 on the host (the rollouts are the JAX part).

Why not evosax: its 0.3.x API changed and its JAX pin was not checked against the JAX 0.10.x
this package pins; the strategy is ~40 lines and, being host-side
float64 NumPy driven by one seed per generation, its resume after a kill is bit-exact by
construction (the whole state is four arrays and a counter in the checkpoint).

State: ``mean`` (dim,), Adam moments ``m``, ``v`` (dim,), ``step`` (int). Generation g draws its
noise from ``numpy.random.default_rng([seed, g])`` only, so a generation depends on the state
and g alone.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["ESState", "init", "ask", "tell", "centered_ranks"]


class ESState(NamedTuple):
    mean: np.ndarray
    m: np.ndarray
    v: np.ndarray
    step: int


def init(theta0) -> ESState:
    th = np.asarray(theta0, dtype=np.float64).copy()
    return ESState(th, np.zeros_like(th), np.zeros_like(th), 0)


def ask(state: ESState, seed: int, gen: int, pop: int, sigma: float):
    """(eps (pop/2, dim), population (pop, dim)): mean + sigma [eps; -eps]."""
    if pop < 2 or pop % 2:
        raise ValueError(f"population must be even and >= 2, got {pop}")
    rng = np.random.default_rng([int(seed), int(gen)])
    eps = rng.standard_normal((pop // 2, state.mean.size))
    return eps, np.concatenate([state.mean + sigma * eps, state.mean - sigma * eps])


def centered_ranks(f, ties: str = "index") -> np.ndarray:
    """Ranks of f mapped to [-0.5, 0.5]. ``ties="index"``: ties broken by index (the first
    trainings' rule, kept so that their runs reproduce; with antithetic pairs it turns a tied
    generation -- every member succeeding -- into a random step along -sum(eps));
    ``ties="average"``: tied members share their mean rank, so a tie gives no step."""
    f = np.asarray(f)
    r = np.empty(f.size)
    r[np.argsort(f, kind="stable")] = np.arange(f.size)
    if ties == "average":
        _, inv = np.unique(f, return_inverse=True)
        r = (np.bincount(inv, weights=r) / np.bincount(inv))[inv]
    elif ties != "index":
        raise ValueError(f"ties must be 'index' or 'average', got {ties!r}")
    return r / max(f.size - 1, 1) - 0.5


def tell(state: ESState, eps, fitness, sigma: float, lr: float, b1=0.9, b2=0.999,
         weight_decay: float = 0.0, ties: str = "index") -> ESState:
    """One Adam ascent step on the ES gradient estimate of the (rank-shaped) fitness."""
    h = eps.shape[0]
    r = centered_ranks(fitness, ties)
    g = (r[:h] - r[h:]) @ eps / (2 * h * sigma) - weight_decay * state.mean
    t = state.step + 1
    m = b1 * state.m + (1 - b1) * g
    v = b2 * state.v + (1 - b2) * g * g
    mh = m / (1 - b1 ** t)
    vh = v / (1 - b2 ** t)
    return ESState(state.mean + lr * mh / (np.sqrt(vh) + 1e-8), m, v, t)
