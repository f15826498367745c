"""Checks of user input where it enters, and the size limits that refuse what cannot run.

Every check raises ``ParameterError`` (the CLI prints it as one line and exits 2) naming the key,
the value and the rule. The size limits (``Limits``) are estimates made *before* anything is
allocated or compiled:

- steps per scenario: at most ``max_steps`` (default 10^8);
- memory: the estimated peak (state, records, pair temporaries of eq. 4, scenario inputs, the
  sweep's scenario table) at most ``memory_fraction`` (default 80 %) of the memory available now.

``jaxflock --no-limits COMMAND ...`` (or ``limits(enforce=False)``) lifts both for those who know
better; docs/parameters.md lists them.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import math
import os
from typing import Any, Iterator

from jaxflock.params import ParameterError

__all__ = ["Limits", "LIMITS", "limits", "finite_float", "check_number", "check_int",
           "check_bool", "check_out_dir", "read_text", "available_memory", "estimate_run_bytes",
           "check_run", "check_count", "V_D_MIN", "check_heading", "human_bytes", "seed_int"]

#: The least horizontal ||v_d|| (m/s) a herding scenario accepts: its flight time, and so its
#: loop length, grows as 1 / ||v_d|| (a vanishing heading never reaches the PZ).
V_D_MIN = 0.01


@dataclasses.dataclass
class Limits:
    """The size limits (see the module docstring)."""

    enforce: bool = True
    max_steps: float = 1e8
    memory_fraction: float = 0.8


#: The limits in force (the CLI's ``--no-limits`` sets ``enforce`` False for one command).
LIMITS = Limits()


@contextlib.contextmanager
def limits(**changes: Any) -> Iterator[Limits]:
    """Change the limits inside a ``with`` block (e.g. ``limits(enforce=False)``)."""
    old = dataclasses.replace(LIMITS)
    for k, v in changes.items():
        setattr(LIMITS, k, v)
    try:
        yield LIMITS
    finally:
        for f in dataclasses.fields(Limits):
            setattr(LIMITS, f.name, getattr(old, f.name))


# ------------------------------------------------------------------------------------------
# values
# ------------------------------------------------------------------------------------------
def finite_float(text: str) -> float:
    """argparse ``type=``: a finite float (``nan``/``inf`` are refused with one line)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid number {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be a finite number, got {text!r}")
    return value


def check_number(key: str, value: Any, *, lo: float | None = None, hi: float | None = None,
                 lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a finite float within [lo, hi] (open ends with ``*_open``), else one line
    naming the key, the value and the rule."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ParameterError(f"{key} must be a number, got {value!r}")
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(f"{key} must be finite, got {value!r}")
    if lo is not None and (v < lo or (lo_open and v == lo)):
        raise ParameterError(f"{key} must be {'>' if lo_open else '>='} {lo:g}, got {value!r}")
    if hi is not None and (v > hi or (hi_open and v == hi)):
        raise ParameterError(f"{key} must be {'<' if hi_open else '<='} {hi:g}, got {value!r}")
    return v


def check_int(key: str, value: Any, lo: int | None = None) -> int:
    """``value`` as an integer (an integral float is accepted) >= lo."""
    if isinstance(value, bool) or not isinstance(value, (int, float)) or (
            isinstance(value, float) and not (math.isfinite(value) and value == int(value))):
        raise ParameterError(f"{key} must be an integer, got {value!r}")
    v = int(value)
    if lo is not None and v < lo:
        raise ParameterError(f"{key} must be an integer >= {lo}, got {value!r}")
    return v


def check_bool(key: str, value: Any) -> bool:
    """``value`` must be a real boolean (TOML true/false): ``"yes"`` or 1 are refused."""
    if not isinstance(value, bool):
        raise ParameterError(f"{key} must be true or false, got {value!r}")
    return value


def check_heading(v_d, key: str = "v_d") -> float:
    """The horizontal speed of ``v_d`` (m/s); refused below ``V_D_MIN``."""
    speed = math.hypot(float(v_d[0]), float(v_d[1]))
    if not (math.isfinite(speed) and speed >= V_D_MIN):
        raise ParameterError(f"{key} must have a horizontal speed >= {V_D_MIN:g} m/s (the "
                             f"flock's heading; flight times grow as 1/||v_d||), got "
                             f"{list(map(float, v_d))}")
    return speed


# ------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------
def check_out_dir(path: str | os.PathLike, flag: str = "--out") -> str:
    """An output folder that exists or can be created, and is writable: checked before any
    work is done. Nothing is created here. Returns the path."""
    path = os.fspath(path)
    if not path:
        raise ParameterError(f"{flag} must be a folder name, got ''")
    if os.path.exists(path):
        if not os.path.isdir(path):
            raise ParameterError(f"{flag} {path} exists and is not a folder")
        if not _can_write_in(path):
            raise ParameterError(f"{flag} {path} is not writable")
        return path
    parent = os.path.abspath(path)
    while True:
        up = os.path.dirname(parent)
        if up == parent or os.path.exists(up):
            parent = up
            break
        parent = up
    if not os.path.isdir(parent):
        raise ParameterError(f"{flag} {path} cannot be created: {parent} is not a folder")
    if not _can_write_in(parent):
        raise ParameterError(f"{flag} {path} cannot be created: {parent} is not writable")
    return path


def _can_write_in(folder: str) -> bool:
    """Whether a file can be created in ``folder``: tried (a probe file, removed at once),
    since permission bits do not tell for root or for special file systems (/sys, /proc)."""
    import tempfile

    if not os.access(folder, os.W_OK | os.X_OK):
        return False
    try:
        fd, probe = tempfile.mkstemp(prefix=".jaxflock-probe-", dir=folder)
    except OSError:
        return False
    os.close(fd)
    try:
        os.remove(probe)
    except OSError:  # pragma: no cover
        pass
    return True


def read_text(path: str | os.PathLike, what: str = "file") -> str:
    """The text of a (UTF-8) input file, or one line: missing, a folder, unreadable, binary."""
    path = os.fspath(path)
    if os.path.isdir(path):
        raise ParameterError(f"{what} {path} is a folder, not a file")
    if not os.path.exists(path):
        raise FileNotFoundError(2, "No such file", path)
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise ParameterError(f"cannot read {what} {path}: {exc.strerror or exc}") from None
    if b"\x00" in data:
        raise ParameterError(f"{what} {path} is not a text file (binary content)")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{what} {path} is not UTF-8 text (byte {exc.start})") from None


# ------------------------------------------------------------------------------------------
# sizes
# ------------------------------------------------------------------------------------------
def available_memory() -> int:
    """Bytes of memory available now (MemAvailable of /proc/meminfo; else free pages)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):  # pragma: no cover - exotic platforms
        return 1 << 62


def human_bytes(b: float) -> str:
    for unit in ("B", "KB", "MB", "GB", "TB", "PB"):
        if abs(b) < 1000 or unit == "PB":
            return f"{b:.3g} {unit}"
        b /= 1000.0
    return f"{b:.3g} PB"  # pragma: no cover


#: (n, n) float temporaries alive at once in eq. (4)'s pair terms (distances, masks, weights,
#: gradients of the fit): a generous constant of the estimate.
PAIR_TEMPORARIES = 24


def estimate_run_bytes(n_max: int, *, lanes: int = 1, records: int = 0, scenarios: int = 1,
                       per_scenario_bytes: int = 0, table_rows: int = 0,
                       table_columns: int = 0, itemsize: int = 8,
                       pair_temporaries: int = PAIR_TEMPORARIES) -> int:
    """Estimated peak bytes of a run: per lane the state (positions, velocities, scratch) and
    the pair temporaries of eq. (4), the recorded frames, the scenario inputs held at once and
    the scenario table (counted, never built)."""
    n = int(n_max)
    state = 16 * n * 3 * itemsize
    pairs = int(pair_temporaries) * n * n * itemsize
    rec = int(records) * n * 6 * itemsize
    inputs = int(scenarios) * (int(per_scenario_bytes) or (8 * n * 3 * itemsize + 512))
    table = int(table_rows) * max(int(table_columns), 1) * 64
    return int(lanes) * (state + pairs) + rec + inputs + table


def check_run(what: str, *, steps: float = 0, bytes_: float = 0) -> None:
    """Refuse (ParameterError, one line with the estimate) a run over the limits in force."""
    if not LIMITS.enforce:
        return
    if steps > LIMITS.max_steps:
        raise ParameterError(
            f"{what}: {steps:.3g} steps per scenario exceed the limit {LIMITS.max_steps:.3g} "
            "(raise dt or shorten the time; jaxflock --no-limits lifts the limit)")
    avail = available_memory()
    cap = LIMITS.memory_fraction * avail
    if bytes_ > cap:
        raise ParameterError(
            f"{what}: needs about {human_bytes(bytes_)} of memory, more than "
            f"{LIMITS.memory_fraction:.0%} of the {human_bytes(avail)} available "
            "(jaxflock --no-limits lifts the limit)")


def check_count(what: str, count: float, limit: float) -> None:
    """Refuse a count (scenarios, candidates) above ``limit`` while limits are enforced."""
    if LIMITS.enforce and count > limit:
        raise ParameterError(f"{what}: {count:.3g} exceeds the limit {limit:.3g} "
                             "(jaxflock --no-limits lifts the limit)")


def seed_int(text: str) -> int:
    """argparse ``type=``: a seed, an integer in [0, 2^31)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"invalid integer {text!r}") from None
    if not 0 <= value < 2**31:
        raise argparse.ArgumentTypeError(f"a seed must be in [0, 2^31), got {text!r}")
    return value


def flatten_dotted(table, prefix: str = "") -> dict[str, Any]:
    """{"response": {"a_max": v}} -> {"response.a_max": v} (TOML dotted keys), other keys kept."""
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, dict):
            out.update(flatten_dotted(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out
