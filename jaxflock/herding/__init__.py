"""The m-waypoint herding algorithm (Algorithms 1-2 of Paranjape et al. 2018) in pure JAX.

``geometry`` (Section II-C, eqs. 14-17), ``waypoints`` (Alg. 2), ``pursuer`` (Alg. 1's FLY and
ENGAGE, the policies' shared motion layer: MotionParams), ``rollout`` (the herding scan),
``scenario`` (the world's HerdParams, HerdConfig, Scenario), ``policies`` (the pursuer policies;
m-waypoint's own MWaypointParams / MWaypointConfig in ``policies.mwaypoint``).
"""
import jax
import jax.numpy as jnp

from jaxflock.herding.scenario import (HerdConfig, HerdParams, Scenario, make_scenario, SHAPES,
                                      calibrated_parts)
from jaxflock.herding.pursuer import MotionParams
from jaxflock.herding.policies.mwaypoint import MWaypointConfig, MWaypointParams
from jaxflock.herding.rollout import herd, herd_batch, herd_jit, SUMMARY_FIELDS, HerdState
from jaxflock.herding import geometry, waypoints, pursuer

__all__ = [
    "HerdParams", "HerdConfig", "Scenario", "make_scenario", "herd", "herd_batch", "herd_jit",
    "MotionParams", "MWaypointParams", "MWaypointConfig", "calibrated_parts",
    "SUMMARY_FIELDS", "HerdState", "geometry", "waypoints", "pursuer", "stack_scenarios", "SHAPES",
]


def stack_scenarios(scenarios):
    """Stack a list of Scenarios (same n_max) into one batched Scenario for ``herd_batch``."""
    return jax.tree_util.tree_map(lambda *a: jnp.stack([jnp.asarray(v) for v in a]), *scenarios)
