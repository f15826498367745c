"""jaxflock: a JAX batch simulator of the robotic herding of bird flocks.

Implements Paranjape, Chung, Kim and Shim, "Robotic Herding of a Flock of Birds Using an
Unmanned Aerial Vehicle", IEEE T-RO 2018: the flock model (eqs. 1-5), the m-waypoint herding
algorithm (Algorithms 1-2), its analysis and parameter identification.
"""
__version__ = "0.1.0"

from jaxflock.params import FlockParams, SimConfig, ParameterError  # noqa: E402
from jaxflock import dynamics, integrate, metrics, flocks, theory, stability  # noqa: E402
from jaxflock.dynamics import acceleration  # noqa: E402
from jaxflock.integrate import flock_rollout, rollout, Trajectory  # noqa: E402
from jaxflock import herding, presets, identify  # noqa: E402
from jaxflock.herding import (  # noqa: E402
    HerdParams, HerdConfig, Scenario, make_scenario, herd, herd_batch,
)

__all__ = [
    "FlockParams", "SimConfig", "ParameterError", "acceleration", "flock_rollout", "rollout",
    "Trajectory", "herding", "presets", "identify", "HerdParams", "HerdConfig", "Scenario", "make_scenario",
    "herd", "herd_batch", "dynamics", "integrate", "metrics", "flocks", "theory", "stability", "__version__",
]
