"""A trained policy's folder: ``policy.json`` ({"policy": NAME, "theta": [...], ...}) beside the
spec that trained it, the training log and the fitness figure. ``--set policy=DIR`` and
``simulate --policy DIR`` read it through ``load`` / ``resolve_policy``."""
from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path

from jaxflock.errors import ParameterError

__all__ = ["POLICY_FILE", "load", "resolve_policy", "describe", "theta_digest"]

POLICY_FILE = "policy.json"


def load(folder) -> dict:
    """The policy record of a trained policy's folder (ParameterError naming the file if it is
    not one: missing, binary, not UTF-8, not JSON, not an object with 'policy' (a name) and
    'theta' (a list of finite numbers))."""
    from jaxflock.validate import read_text

    f = Path(folder) / POLICY_FILE
    if not Path(folder).is_dir():
        raise ParameterError(f"{folder} is not a trained policy folder (no {POLICY_FILE}: "
                             f"{'not a folder' if os.path.exists(folder) else 'no such folder'})")
    if not f.is_file():
        raise ParameterError(f"{folder} is not a trained policy folder (no {POLICY_FILE})")
    text = read_text(f, "policy file")
    try:
        rec = json.loads(text)
    except (json.JSONDecodeError, RecursionError) as exc:
        raise ParameterError(f"{f}: not valid JSON ({getattr(exc, 'msg', exc)})") from None
    if not isinstance(rec, dict):
        raise ParameterError(f"{f}: must hold a JSON object, got {type(rec).__name__}")
    if not isinstance(rec.get("policy"), str) or not isinstance(rec.get("theta"), list):
        raise ParameterError(f"{f}: needs 'policy' (a name) and 'theta' (a list)")
    theta = rec["theta"]
    for i, t in enumerate(theta):
        if isinstance(t, bool) or not isinstance(t, (int, float)) or not math.isfinite(t):
            raise ParameterError(f"{f}: theta[{i}] must be a finite number, got {t!r}")
    return rec


def theta_digest(theta) -> str:
    """sha256 (hex) of theta as float64 little-endian bytes: names a trained policy's numbers."""
    import numpy as np

    return hashlib.sha256(np.asarray(theta, dtype="<f8").tobytes()).hexdigest()


def describe(value) -> dict:
    """{"policy_folder": absolute path, "policy_theta_sha256": digest} of a trained policy's
    folder given as ``policy``, else {} (a registered name)."""
    if isinstance(value, str) and _is_folder(value):
        rec = load(value)
        return {"policy_folder": os.path.abspath(value),
                "policy_theta_sha256": theta_digest([float(t) for t in rec["theta"]])}
    return {}


def _is_folder(value: str) -> bool:
    """Whether ``policy = value`` names a folder: a path (with a separator) or an existing
    folder that is not a registered name; a registered name that is also a trained policy's
    folder here is refused as ambiguous."""
    if "/" in value or os.sep in value:
        return True
    if _registered(value):
        if os.path.isfile(os.path.join(value, POLICY_FILE)):
            raise ParameterError(
                f"policy {value!r} is ambiguous: a registered policy and a trained policy's "
                f"folder ./{value}; write ./{value} for the folder or rename it")
        return False
    return os.path.isdir(value)


def resolve_policy(value):
    """``policy`` setting -> (registered name, {KEY: value} overrides from a folder or {})."""
    if isinstance(value, str) and _is_folder(value):
        rec = load(value)
        return rec["policy"], {"theta": [float(t) for t in rec["theta"]]}
    return value, {}


def _registered(name: str) -> bool:
    from jaxflock.herding.policies import names

    return name in names()
