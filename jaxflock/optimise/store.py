"""A trained policy's folder: ``policy.json`` ({"policy": NAME, "theta": [...], ...}) beside the
spec that trained it, the training log and the fitness figure. ``--set policy=DIR`` and
``simulate --policy DIR`` read it through ``load`` / ``resolve_policy``."""
from __future__ import annotations

import json
import os
from pathlib import Path

from jaxflock.params import ParameterError

__all__ = ["POLICY_FILE", "load", "resolve_policy", "atomic_write_bytes", "atomic_write_text"]

POLICY_FILE = "policy.json"


def atomic_write_bytes(path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary file in the same folder, fsync,
    rename over the target, fsync the folder (a kill leaves the old file or the new one)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp.{os.getpid()}")
    with open(tmp, "wb") as fh:
        fh.write(data)
        fh.flush()
        os.fsync(fh.fileno())
    os.replace(tmp, path)
    fd = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def atomic_write_text(path, text: str) -> None:
    atomic_write_bytes(path, text.encode())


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
