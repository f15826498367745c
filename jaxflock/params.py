"""Parameters: ``FlockParams`` (traced, eq. 4-5 gains and radii) and ``SimConfig`` (static).

``FlockParams`` is a pytree of float leaves: ``vmap`` over any field, differentiate with respect
to any field, fit with optax. ``SimConfig`` is frozen and hashable: it fixes array shapes and loop
lengths, so one compiled program serves every ``FlockParams``.
"""
from __future__ import annotations

import dataclasses
import math
from typing import Any, ClassVar

import numpy as np

from jaxflock import paper, struct
from jaxflock.errors import ParameterError

__all__ = ["FlockParams", "StaticConfig", "SimConfig", "ParameterError", "PAPER_TABLE_I",
           "DEFAULT_V_D"]

#: Table I of the paper, as decoded in docs/model.md (the only assignment that reproduces the
#: paper's own numbers 5.34 m for eq. 11 with c = 0.5 and 6.4 m for eq. 12).
PAPER_TABLE_I: dict[str, float] = paper.TABLE_I
#: The paper never gives ||v_d|| for its simulations. We use 1 m/s due north (docs/parameters.md):
#: it reproduces the order of magnitude of the paper's herding distances.
DEFAULT_V_D = (1.0, 0.0, 0.0)


def numeric_overrides(prefix: str, values: dict, overrides: dict,
                      known: str | None = None) -> dict:
    """``values`` (the defaults of a ``PREFIX.KEY`` parameter group: response, wind, obs) updated
    with ``overrides``, each a plain number (float); ParameterError names an unknown key (and
    the ``known`` ones: by default every key of ``values``) or a value that is not a number."""
    unknown = set(overrides) - set(values)
    if unknown:
        known = known or ", ".join(f"{prefix}.{k}" for k in values)
        raise ParameterError(f"unknown {PREFIX_NAMES.get(prefix, prefix)} parameter(s): "
                             f"{', '.join(f'{prefix}.{k}' for k in sorted(unknown))} "
                             f"(known: {known})")
    for k, v in overrides.items():
        if isinstance(v, (bool, str)) or not isinstance(v, (int, float)):
            raise ParameterError(f"{prefix}.{k} must be a number, got {v!r}")
    return dict(values, **{k: float(v) for k, v in overrides.items()})


PREFIX_NAMES = {"obs": "observation"}


@struct.dataclass
class FlockParams:
    """Gains and radii of the flock model, eqs. (4)-(5). All leaves are floats (m, s, m/s).

    Attributes:
      k_s: spring gain of the separation/cohesion term, 1/s^2.
      k_a: velocity-alignment gain, 1/s.
      k_g: gain towards the preferred velocity v_d, 1/s.
      k_p: evasion gain (per bird), m^3/s^2.
      R_safe: equilibrium spacing of neighbours, m.
      R_com: communication (neighbourhood) radius, m.
      R_fear: radius within which birds react to the pursuer, m.
      R_agg: radius within which birds manoeuvre aggressively (lower bound on approach), m.
      v_d: (3,) preferred velocity, m/s (horizontal).
    """

    k_s: Any
    k_a: Any
    k_g: Any
    k_p: Any
    R_safe: Any
    R_com: Any
    R_fear: Any
    R_agg: Any
    v_d: Any

    @classmethod
    def paper(cls, v_d=DEFAULT_V_D, **overrides: float) -> "FlockParams":
        """Table I of the paper with ``v_d`` (default 1 m/s north); keyword overrides win."""
        values: dict[str, Any] = dict(PAPER_TABLE_I)
        overrides = dict(overrides)
        unknown = set(overrides) - set(values) - {"v_d"}
        if unknown:
            raise ParameterError(f"unknown FlockParams field(s): {', '.join(sorted(unknown))}")
        v_d = overrides.pop("v_d", v_d)
        for k, v in overrides.items():
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number, np.ndarray)):
                raise ParameterError(f"{k} must be a number, got {v!r}")
        values.update({k: float(v) for k, v in overrides.items()})
        try:
            values["v_d"] = np.asarray(v_d, dtype=float)
        except (TypeError, ValueError):
            raise ParameterError(f"v_d must be 3 numbers (m/s), got {v_d!r}") from None
        p = cls(**values)
        p.validate()
        return p

    def replace(self, **changes: Any) -> "FlockParams":
        return dataclasses.replace(self, **changes)

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in dataclasses.fields(cls))

    def validate(self) -> "FlockParams":
        """Check concrete values; raise ``ParameterError`` naming the first bad field."""

        def scalar(name: str) -> float:
            value = np.asarray(getattr(self, name), dtype=float)
            if value.ndim != 0:
                raise ParameterError(f"{name} must be a scalar, got shape {value.shape}")
            if not math.isfinite(float(value)):
                raise ParameterError(f"{name} must be finite, got {float(value)}")
            return float(value)

        for name in ("k_s", "k_a", "k_p"):
            if scalar(name) < 0:
                raise ParameterError(f"{name} must be >= 0, got {scalar(name)}")
        if scalar("k_g") <= 0:
            raise ParameterError(f"k_g must be > 0, got {scalar('k_g')}")
        if not 0 < scalar("R_safe") < scalar("R_com"):
            raise ParameterError(
                f"R_safe must satisfy 0 < R_safe < R_com, got R_safe={scalar('R_safe')}, "
                f"R_com={scalar('R_com')}"
            )
        if not 0 < scalar("R_agg") < scalar("R_fear"):
            raise ParameterError(
                f"R_agg must satisfy 0 < R_agg < R_fear, got R_agg={scalar('R_agg')}, "
                f"R_fear={scalar('R_fear')}"
            )
        v_d = np.asarray(self.v_d, dtype=float)
        if v_d.shape != (3,):
            raise ParameterError(f"v_d must have 3 components, got shape {v_d.shape}")
        if not np.all(np.isfinite(v_d)):
            raise ParameterError(f"v_d must be finite, got {v_d.tolist()}")
        return self


@dataclasses.dataclass(frozen=True)
class StaticConfig:
    """The static fields every rollout config has, and their checks (frozen, hashable: a jit
    static argument). ``SimConfig`` (flock rollouts) and ``herding.HerdConfig`` extend it.

    Attributes:
      n_max: bird-axis size (birds padded to it with a mask).
      steps: integration steps of a rollout.
      dt: time step, s.
      stride: record every ``stride`` steps (memory O(steps / stride)).
      integrator: ``"euler"`` (semi-implicit) or ``"rk4"``.
      graph: ``"undirected"`` (eq. 1, J_i = N_i), ``"knn:K"`` (directed, K nearest in R_com) or
        ``"sknn:K"`` (the knn graph symmetrised: undirected); see ``graph_spec``.
    """

    n_max: int = 16
    steps: int = 1000
    dt: float = 0.05
    stride: int | None = 10
    integrator: str = "euler"
    graph: str = "undirected"

    #: the least number of steps a rollout may have
    min_steps: ClassVar[int] = 0

    def __post_init__(self) -> None:
        if int(self.n_max) < 1:
            raise ParameterError(f"n_max must be >= 1, got {self.n_max}")
        self.check_fields()
        if int(self.steps) < self.min_steps:
            raise ParameterError(f"steps must be >= {self.min_steps}, got {self.steps}")
        if not (math.isfinite(self.dt) and self.dt > 0):
            raise ParameterError(f"dt must be finite and > 0, got {self.dt}")
        self.check_stride()
        if self.integrator not in ("euler", "rk4"):
            raise ParameterError(f"integrator must be 'euler' or 'rk4', got {self.integrator!r}")
        parse_graph(self.graph)

    def check_fields(self) -> None:
        """Checks of a subclass's own fields (run after n_max's)."""

    def check_stride(self) -> None:
        if int(self.stride) < 1:
            raise ParameterError(f"stride must be >= 1, got {self.stride}")

    def replace(self, **changes: Any):
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class SimConfig(StaticConfig):
    """Static configuration of a flock rollout (``StaticConfig``'s fields): fixes shapes and loop
    lengths, so one compiled program serves every ``FlockParams``."""

    stride: int = 10


def graph_spec(graph: str) -> tuple[int | None, bool]:
    """The neighbour sets J_i of eq. (2) that ``graph`` names -> (K, symmetric).

    ``"undirected"`` -> (None, True): J_i = N_i (eq. 1). ``"knn:K"`` -> (K, False): the K nearest
    birds of N_i (directed). ``"sknn:K"`` -> (K, True): j in J_i when j is among i's K nearest or
    i among j's (the knn graph made undirected, so the pair forces still cancel and f = 0 in
    eq. 14). Raises ParameterError otherwise.
    """
    if graph == "undirected":
        return None, True
    if isinstance(graph, str):
        for prefix, symmetric in (("knn:", False), ("sknn:", True)):
            if graph.startswith(prefix):
                try:
                    k = int(graph[len(prefix):])
                except ValueError:
                    k = 0
                if k >= 1:
                    return k, symmetric
    raise ParameterError("graph must be 'undirected', 'knn:K' or 'sknn:K' with K >= 1, "
                         f"got {graph!r}")


def parse_graph(graph: str) -> int | None:
    """Validate ``graph`` (see graph_spec) and return its K (None for ``"undirected"``)."""
    return graph_spec(graph)[0]
