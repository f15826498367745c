"""Pursuer policies of the herding world: the interface and registry in ``base``,
the shipped policies ``mwaypoint`` (Algs. 1-2), ``hold`` and ``drive``."""
from jaxflock.herding.policies.base import (Context, Observation, Policy, PolicyInfo, get,
                                            names, register)
from jaxflock.herding.policies import learned, mwaypoint, simple  # noqa: F401  (registers)

__all__ = ["Context", "Observation", "Policy", "PolicyInfo", "get", "names", "register"]
