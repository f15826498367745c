"""Compatibility module: the herding rollout now lives in ``jaxflock.herding.world`` (the
world) and ``jaxflock.herding.policies`` (m-waypoint and the other pursuer policies)."""
from jaxflock.herding.world import (  # noqa: F401
    APPROACH_TOL, PROGRESS_HOOK, SUMMARY_FIELDS, TRACE_COUNT, HerdState, herd, herd_batch,
    herd_jit)
from jaxflock.herding.policies.mwaypoint import ENGAGE, FLY  # noqa: F401
