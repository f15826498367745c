"""The readings of Algorithms 1-2 as switches (docs/interpretations.md): name -> (code 0, code 1).

Each is a traced float holding 0.0 or 1.0 (so a sweep may vary it per row): ``selection``,
``sampling`` and ``node_advance`` are fields of m-waypoint's ``MWaypointParams``, ``fly_path``
of the policies' shared ``pursuer.MotionParams``. The names are accepted wherever a value enters
(``--set selection=paper``, TOML, sweep axes).
"""
from __future__ import annotations

import math

import numpy as np

from jaxflock.errors import ParameterError

__all__ = ["SWITCHES", "DEFAULT_SWITCHES", "switch_code", "switch_name"]

SWITCHES = {
    "selection": ("greedy", "paper"),
    "sampling": ("box", "paper"),
    "node_advance": ("latched", "paper"),
    # FLY between waypoints (m-waypoint): code 0 ``inside`` slides round the flock at the
    # node's clearance; code 1 ``outside`` keeps R_fear + fly_fear_margin from every bird
    "fly_path": ("inside", "outside"),
}

#: the switches' defaults (the calibrated structures and the presets), chosen from the ablation
#: of docs/interpretations.md: the printed algorithms (paper / paper / paper) came out closest
#: to the paper's five numbers; selection is the one switch that moves them beyond the seed
#: spread
DEFAULT_SWITCHES = dict(selection=1.0, sampling=1.0, node_advance=1.0, fly_path=0.0)


def switch_code(key: str, value) -> float:
    """0.0 or 1.0 for a switch given by name (``"paper"``) or code (0/1); ParameterError else."""
    names = SWITCHES[key]
    if isinstance(value, str):
        if value not in names:
            raise ParameterError(f"{key} must be one of {' | '.join(names)}, got {value!r}")
        return float(names.index(value))
    if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)) \
            or float(value) not in (0.0, 1.0):
        raise ParameterError(f"{key} must be one of {' | '.join(names)}, got {value!r}")
    return float(value)


def switch_name(key: str, code) -> str:
    return SWITCHES[key][int(round(float(code)))]


def calibrated_values(defaults: dict, overrides: dict, what: str) -> dict:
    """``defaults`` with ``overrides`` applied (switch names coded, numbers to float); an
    unknown name: ParameterError naming ``what`` (the structure)."""
    unknown = set(overrides) - set(defaults)
    if unknown:
        raise ParameterError(f"unknown {what} field(s): {', '.join(sorted(unknown))}")
    values = dict(defaults)
    values.update({k: switch_code(k, v) if k in SWITCHES else float(v)
                   for k, v in overrides.items()})
    return values


def check_scalars(obj, names) -> dict:
    """{field: float} of ``names`` of ``obj``; ParameterError on a non-finite or non-scalar."""
    vals = {}
    for name in names:
        v = np.asarray(getattr(obj, name), dtype=float)
        if v.ndim != 0 or not math.isfinite(float(v)):
            raise ParameterError(f"{name} must be a finite scalar, got {v.tolist()}")
        vals[name] = float(v)
    return vals
