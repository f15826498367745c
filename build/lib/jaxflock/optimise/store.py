"""A trained policy's folder: ``policy.json`` ({"policy": NAME, "theta": [...], ...}) beside the
spec that trained it, the training log and the fitness figure. ``--set policy=DIR`` and
``simulate --policy DIR`` read it through ``load`` / ``resolve_policy``."""
from __future__ import annotations

import json
import os
from pathlib import Path

from jaxflock.params import ParameterError

__all__ = ["POLICY_FILE", "load", "resolve_policy"]

POLICY_FILE = "policy.json"


def load(folder) -> dict:
    """The policy record of a trained policy's folder (ParameterError if it is not one)."""
    f = Path(folder) / POLICY_FILE
    if not f.is_file():
        raise ParameterError(f"{folder} is not a trained policy folder (no {POLICY_FILE})")
    try:
        rec = json.loads(f.read_text())
    except json.JSONDecodeError as exc:
        raise ParameterError(f"{f}: not valid JSON ({exc.msg})") from exc
    if not isinstance(rec.get("policy"), str) or not isinstance(rec.get("theta"), list):
        raise ParameterError(f"{f}: needs 'policy' (a name) and 'theta' (a list)")
    return rec


def resolve_policy(value):
    """``policy`` setting -> (registered name, {KEY: value} overrides from a folder or {})."""
    if isinstance(value, str) and ("/" in value or os.path.isdir(value)) and not _registered(value):
        rec = load(value)
        return rec["policy"], {"theta": [float(t) for t in rec["theta"]]}
    return value, {}


def _registered(name: str) -> bool:
    from jaxflock.herding.policies import names

    return name in names()
