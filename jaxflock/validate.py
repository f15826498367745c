"""Checks of user input where it enters, and the size limits that refuse what cannot run.

Every check raises ``ParameterError`` (the CLI prints it as one line and exits 2) naming the key,
the value and the rule. The size limits (``Limits``) are estimates made *before* anything is
allocated or compiled:

- steps per scenario: at most ``max_steps`` (default 10^8);
- memory: the estimated peak (state, records, pair temporaries of eq. 4, scenario inputs, the
  sweep's scenario table) at most ``memory_fraction`` (default 80 %) of the memory available now;
- the time step: ``dt`` within the explicit step's stability limit for the model's gains
  (``step_limit``, a bound derived from eq. 4-5; docs/limits.md);
- counts that size a run (seeds, candidates, samples, populations, workers, bootstrap
  resamples): each at most its cap in ``CAPS``.

``jaxflock --no-limits COMMAND ...`` (or ``limits(enforce=False)``) lifts both for those who know
better; docs/parameters.md lists them.
"""
from __future__ import annotations

import argparse
import contextlib
import dataclasses
import functools
import math
import os
from typing import Any, Iterator

from jaxflock.errors import ParameterError

__all__ = ["Limits", "LIMITS", "limits", "finite_float", "check_number", "check_int",
           "check_bool", "check_out_dir", "read_text", "available_memory", "estimate_run_bytes",
           "check_run", "check_count", "V_D_MIN", "step_limit", "check_step", "CAPS",
           "check_cap", "NumericalFailure", "check_finite_state", "check_heading", "human_bytes", "seed_int"]

#: The least horizontal ||v_d|| (m/s) a herding scenario accepts: its flight time, and so its
#: loop length, grows as 1 / ||v_d|| (a vanishing heading never reaches the PZ).
V_D_MIN = 0.01


@dataclasses.dataclass
class Limits:
    """The size limits (see the module docstring)."""

    enforce: bool = True
    max_steps: float = 1e8
    memory_fraction: float = 0.8
    check_dt: bool = True


#: Caps on the counts that size a run (memory or time grow with each): name -> (default cap,
#: what it counts). ``jaxflock --no-limits`` lifts them all; docs/limits.md lists them.
CAPS: dict[str, tuple[float, str]] = {
    "seeds": (10_000, "seeds of one evaluation (policy eval --seeds)"),
    "candidates": (1_000, "start distances tried per dpmin round"),
    "population": (100_000, "evolution-strategy population (training spec [es] population)"),
    "scenarios_per_generation": (100_000, "training scenarios per generation"),
    "generations": (1_000_000, "training generations"),
    "n_samples": (100_000, "Alg. 2's sampled locations per refresh (n_samples)"),
    "n_pool": (1_000_000, "Alg. 2's candidate pool (n_pool)"),
    "block": (100_000, "steps per planning block (block; the loop unrolls a block)"),
    "bootstrap": (1_000_000, "bootstrap resamples of an analysis (--bootstrap)"),
    "steps": (100_000_000, "gradient-fit optimiser steps (fit gradient --steps)"),
}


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


def check_cap(name: str, count: float, key: str | None = None) -> None:
    """Refuse ``count`` above ``CAPS[name]`` while limits are enforced (one line naming ``key``,
    the count, the cap and how to lift it)."""
    cap, what = CAPS[name]
    if LIMITS.enforce and count > cap:
        shown = f"{int(count)}" if float(count).is_integer() else f"{count:.6g}"
        raise ParameterError(f"{key or name} = {shown} exceeds the cap {cap:g} on {what} "
                             "(jaxflock --no-limits lifts the cap)")


# ------------------------------------------------------------------------------------------
# the time step against the model's stiffness
# ------------------------------------------------------------------------------------------
#: Where the explicit steps are stable on a linear mode of decay rate c and stiffness w^2:
#: semi-implicit Euler needs c dt + (w dt)^2 / 2 < 2 (its characteristic polynomial
#: z^2 - (2 - c dt - w^2 dt^2) z + 1 - c dt); classical RK4's real-axis limit is 2.78 / rate.
RK4_LIMIT = 2.78


@functools.lru_cache(maxsize=64)
def hex_neighbours(ratio: float) -> int:
    """Birds within ``ratio`` spacings of one bird of a planar hexagonal flock (the densest
    arrangement the spacing term of eq. 4 holds at the equilibrium spacing R_safe)."""
    if not ratio > 0:
        return 0
    m = int(math.ceil(2.0 * ratio)) + 1
    count = 0
    for i in range(-m, m + 1):
        for j in range(-m, m + 1):
            x, y = i + 0.5 * j, j * math.sqrt(3.0) / 2.0
            r2 = x * x + y * y
            if 0 < r2 <= ratio * ratio + 1e-9:
                count += 1
    return count


def step_limit(*, n: int, k_s: float, k_a: float, k_g: float, R_safe: float, R_com: float,
               k_p: float = 0.0, R_min: float | None = None, n_pursuers: int = 1,
               integrator: str = "euler") -> tuple[float, str]:
    """The largest stable time step (s) for the gains of eq. (4)-(5), and how it was bounded.

    The bound linearises eq. (4) about a flock at its equilibrium spacing R_safe:

    - neighbours per bird: d = min(n - 1, the birds within R_com of one bird of a planar
      hexagonal flock at spacing R_safe) (36 for Table I);
    - the graph Laplacian's largest eigenvalue: lam <= min(n, 2 d);
    - decay rate c = k_g + k_a lam (alignment and the pull to v_d damp velocities);
    - stiffness w^2 = 3 k_s lam (the spacing term's radial slope at R_safe,
      k_s (1 + 2 R_safe^3 / r^3)) + 2 k_p / R_min^3 per pursuer (eq. 5's slope at the
      approach bound R_min).

    Semi-implicit Euler is stable while c dt + (w dt)^2 / 2 < 2; RK4 while
    dt max(c, w) < 2.78. Returns (dt_max, a text naming the largest rates)."""
    n = max(int(n), 1)
    d = min(n - 1, hex_neighbours(float(R_com) / float(R_safe)) if R_safe > 0 else n - 1)
    lam = float(min(n, 2 * d)) if n > 1 else 0.0
    c = float(k_g) + float(k_a) * lam
    w2 = 3.0 * float(k_s) * lam
    if k_p and R_min:
        w2 += 2.0 * float(k_p) * max(int(n_pursuers), 1) / float(R_min) ** 3
    if integrator == "rk4":
        rate = max(c, math.sqrt(w2))
        dt_max = RK4_LIMIT / rate if rate > 0 else math.inf
    elif w2 > 0:
        dt_max = (-c + math.sqrt(c * c + 4.0 * w2)) / w2
    else:
        dt_max = 2.0 / c if c > 0 else math.inf
    why = (f"decay rate k_g + k_a*{lam:g} = {c:.3g} 1/s, stiffness {w2:.3g} 1/s^2 "
           f"({integrator} step)")
    return dt_max, why


def check_step(what: str, dt: float, **model: Any) -> float:
    """Refuse a time step at or above ``step_limit`` (while limits are enforced): one line with
    the limit, the rates and the remedy. Returns the limit."""
    dt_max, why = step_limit(**model)
    if LIMITS.enforce and LIMITS.check_dt and not float(dt) < dt_max:
        other = "rk4" if model.get("integrator", "euler") == "euler" else "euler"
        alt, _ = step_limit(**dict(model, integrator=other))
        hint = f"; integrator {other} would allow dt < {alt:.3g} s" if alt > dt else ""
        raise ParameterError(
            f"{what}: dt = {float(dt):g} s is at or above the stable step {dt_max:.3g} s for "
            f"these gains ({why}): the explicit step would blow up; use dt < {dt_max:.3g} s"
            f"{hint} (jaxflock --no-limits lifts the check)")
    return dt_max


class NumericalFailure(ParameterError):
    """The integration blew up (non-finite or exploding state): a numerical failure, not a
    result (exit 2)."""


#: A flock radius above this (m) is taken as a blown-up integration, not as physics.
EXPLODED_RADIUS_M = 1e6
#: A bird faster than this relative to the flock's CG (m/s; or 20 ||v_d|| if larger) is taken as
#: a blown-up integration: eq. (4)-(5) keep relative speeds of Table I flocks below 1 m/s.
EXPLODED_SPEED_MPS = 50.0


def check_finite_state(what: str, *values: Any, radius: float | None = None,
                       dt: float | None = None, v=None, v_d=None) -> None:
    """Raise ``NumericalFailure`` if any of ``values`` holds a non-finite number, ``radius``
    exceeds ``EXPLODED_RADIUS_M``, or a bird of the velocities ``v`` (frames, birds, 3) moves
    faster than ``EXPLODED_SPEED_MPS`` (or 20 ||v_d||) relative to the CG."""
    import numpy as np

    bad = any(not np.all(np.isfinite(np.asarray(x, dtype=float))) for x in values + (v,)
              if x is not None)
    if radius is not None and not (math.isfinite(float(radius))
                                   and float(radius) <= EXPLODED_RADIUS_M):
        bad = True
    if v is not None and not bad:
        vv = np.asarray(v, dtype=float)
        if vv.size:
            rel = np.linalg.norm(vv - vv.mean(axis=-2, keepdims=True), axis=-1)
            cap = max(EXPLODED_SPEED_MPS,
                      20.0 * float(np.linalg.norm(np.asarray(v_d, float))) if v_d is not None
                      else 0.0)
            bad = bool(rel.max() > cap)
    if bad:
        tail = f" (dt = {dt:g} s)" if dt is not None else ""
        raise NumericalFailure(
            f"{what}: numerical failure: the integration blew up{tail} (non-finite or exploding "
            "state), so no result is reported; use a smaller dt")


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
