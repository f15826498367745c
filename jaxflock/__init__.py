"""jaxflock: a JAX batch simulator of the robotic herding of bird flocks.

Implements Paranjape, Chung, Kim and Shim, "Robotic Herding of a Flock of Birds Using an
Unmanned Aerial Vehicle", IEEE T-RO 2018: the flock model (eqs. 1-5), the m-waypoint herding
algorithm (Algorithms 1-2), its analysis and parameter identification.

The names below are imported on first use (PEP 562), so ``import jaxflock`` and the command
line's ``--help`` do not pay for importing JAX.
"""
from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"

#: public name -> (module, attribute); attribute None: the module itself
_LAZY: dict[str, tuple[str, str | None]] = {
    "FlockParams": ("jaxflock.params", "FlockParams"),
    "SimConfig": ("jaxflock.params", "SimConfig"),
    "ParameterError": ("jaxflock.errors", "ParameterError"),
    "acceleration": ("jaxflock.dynamics", "acceleration"),
    "flock_rollout": ("jaxflock.integrate", "flock_rollout"),
    "rollout": ("jaxflock.integrate", "rollout"),
    "Trajectory": ("jaxflock.integrate", "Trajectory"),
    "HerdParams": ("jaxflock.herding", "HerdParams"),
    "HerdConfig": ("jaxflock.herding", "HerdConfig"),
    "Scenario": ("jaxflock.herding", "Scenario"),
    "make_scenario": ("jaxflock.herding", "make_scenario"),
    "herd": ("jaxflock.herding", "herd"),
    "herd_batch": ("jaxflock.herding", "herd_batch"),
}
_SUBMODULES = ("dynamics", "integrate", "metrics", "flocks", "theory", "stability", "herding",
               "presets", "identify")

__all__ = [
    "FlockParams", "SimConfig", "ParameterError", "acceleration", "flock_rollout", "rollout",
    "Trajectory", "herding", "presets", "identify", "HerdParams", "HerdConfig", "Scenario", "make_scenario",
    "herd", "herd_batch", "dynamics", "integrate", "metrics", "flocks", "theory", "stability", "__version__",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
    elif name in _SUBMODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value  # later look-ups skip this function
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # pragma: no cover - for type checkers and IDEs only
    from jaxflock import dynamics, flocks, herding, identify, integrate, metrics, presets  # noqa: F401
    from jaxflock import stability, theory  # noqa: F401
    from jaxflock.dynamics import acceleration  # noqa: F401
    from jaxflock.errors import ParameterError  # noqa: F401
    from jaxflock.herding import (HerdConfig, HerdParams, Scenario, herd, herd_batch,  # noqa: F401
                                  make_scenario)
    from jaxflock.integrate import Trajectory, flock_rollout, rollout  # noqa: F401
    from jaxflock.params import FlockParams, SimConfig  # noqa: F401
