"""The one JSON encoder of jaxflock: every command's ``--json``, report.json and the analyses'
JSON files go through ``jsonable``.

NumPy scalars and arrays become Python numbers and lists; NaN becomes null; +-inf becomes
+-1e308 (valid JSON that still compares as "larger than everything").
"""
from __future__ import annotations

import json
import math
from typing import Any

import numpy as np

__all__ = ["jsonable", "dumps"]


def jsonable(obj: Any) -> Any:
    """Plain-JSON form of nested results (dicts, lists, tuples, NumPy and JAX values)."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v) for v in obj]
    if hasattr(obj, "tolist"):
        return jsonable(np.asarray(obj).tolist())
    if isinstance(obj, float) and not math.isfinite(obj):
        return None if math.isnan(obj) else (1e308 if obj > 0 else -1e308)
    return obj


def dumps(obj: Any, **kwargs: Any) -> str:
    """``json.dumps(jsonable(obj))`` (strict JSON: no NaN)."""
    return json.dumps(jsonable(obj), allow_nan=False, **kwargs)
