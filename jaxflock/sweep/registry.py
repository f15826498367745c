"""The scenario kinds by name (a spec's ``[sweep] kind``): one registry for the spec parser,
the engine and the commands."""
from __future__ import annotations

from typing import Any

from jaxflock.errors import ParameterError
from jaxflock.sweep.herding_kind import HerdingKind, StrictHerding
from jaxflock.sweep.kinds import FlockKind

__all__ = ["KINDS", "DEFAULT_KIND", "get_kind"]

#: Scenario kinds by name (spec ``[sweep] kind``).
#: ``herding-strict``: herding whose success also needs the pursuer never inside the PZ (the
#: constraint the optimised policies are held to; ``jaxflock policy eval`` scores them so).
_HERDING = HerdingKind()
KINDS: dict[str, Any] = {"herding": _HERDING, "herding-strict": StrictHerding(_HERDING),
                         "flock": FlockKind()}
DEFAULT_KIND = "herding"


def get_kind(name: str):
    """The kind named ``name``; ParameterError listing the known ones otherwise."""
    if name not in KINDS:
        raise ParameterError(f"unknown kind {name!r} (known: {', '.join(KINDS)})")
    return KINDS[name]
