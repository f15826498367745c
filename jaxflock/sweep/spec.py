"""Sweep specs: a TOML file -> a validated ``SweepSpec`` -> a scenario table (pandas).

A spec names a *scenario kind* (what one scenario is: ``herding``, the default, or ``flock``), a
mode (``simulate``: one rollout per scenario; ``dpmin``: the D_p,min search of Section VI per
scenario), fixed values, and axes over any parameter the kind knows (flock gains and radii of
FlockParams, herder parameters, initial condition: ``n``, ``shape``, ``start_distance``, ...)::

    [sweep]
    kind = "herding"          # or "flock"
    mode = "simulate"         # or "dpmin"
    seed = 0                  # root seed: keys are fold_in(PRNGKey(seed), scenario_id)
    repeats = 4               # initial-condition seeds 0..3 (or: seeds = 4, seeds = [3, 7])
    buckets = [8, 16, 32, 64] # n is padded up to the smallest bucket >= n
    chunk_size = 16           # default scenarios per compiled call (--chunk-size wins)
    lanes = 4                 # vmap width inside the compiled program (chunk: a multiple)

    [base]                    # fixed values
    k_p = 10.0

    [config]                  # static settings of the kind (loop lengths, dt, ...)
    t_max = 400.0

    [grid]                    # cartesian product of these lists
    n = [5, 16]

    [zip]                     # lists of one length, zipped (then crossed with the grid)
    R_agg = [4.0, 5.0]
    R_min = [4.0, 5.0]

    [random]                  # Latin hypercube: `samples` points, uniform in [lo, hi]
    samples = 8               # (or {lo=, hi=, log=true}: log-uniform)
    k_p = [5.0, 20.0]

    [dpmin]                   # mode = "dpmin" only
    lo = 50.0
    hi = 800.0
    candidates = 8
    tol = 5.0

Scenario ids are positions in one canonical expansion (grid in key order with the last key
fastest, then zip, then random samples, then seeds, the seed fastest), so the same spec always
gives the same ids. Every mistake is one ``SpecError`` (a ParameterError: the CLI exits 2)
naming the file, the section and the key.
"""
from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import os
try:  # Python >= 3.11
    import tomllib
except ImportError:  # pragma: no cover - Python 3.10: the tomli backport
    import tomli as tomllib
from typing import Callable, Any, Mapping

import numpy as np
import pandas as pd

from jaxflock.errors import ParameterError
from jaxflock import validate
from jaxflock.validate import check_number, flatten_dotted as _dotted
from jaxflock.sweep.registry import DEFAULT_KIND, KINDS
from jaxflock.sweep.kinds import check_rows

__all__ = ["SweepSpec", "SpecError", "load_spec", "parse_spec", "scenario_table", "count_scenarios",
           "DEFAULT_BUCKETS", "DpminSettings", "tomllib"]

DEFAULT_BUCKETS = (8, 16, 32, 64)
_SECTIONS = ("sweep", "base", "config", "grid", "zip", "random", "dpmin")
_SWEEP_KEYS = ("name", "kind", "mode", "seed", "repeats", "seeds", "buckets", "chunk_size",
               "lanes")
_MODES = ("simulate", "dpmin")


class SpecError(ParameterError):
    """A mistake in a sweep spec (one line, naming the file, section and key)."""


@dataclasses.dataclass(frozen=True)
class DpminSettings:
    """D_p,min search settings (Section VI): a bracket of candidate start distances (m),
    evaluated together, then refined until the bracket is narrower than ``tol`` (m)."""

    lo: float = 50.0
    hi: float = 800.0
    candidates: int = 8
    tol: float = 5.0

    def __post_init__(self):
        for name in ("lo", "hi", "tol"):  # a bool is no number (true would read as 1 m)
            try:
                check_number(name, getattr(self, name))
            except ParameterError as exc:
                raise SpecError(f"[dpmin] {exc.args[0]}") from None
        if not 0 < self.lo < self.hi:
            raise SpecError(f"[dpmin] need 0 < lo < hi, got lo={self.lo}, hi={self.hi}")
        if not (isinstance(self.candidates, int) and not isinstance(self.candidates, bool)
                and self.candidates >= 2):
            raise SpecError(f"[dpmin] candidates must be an integer >= 2, got {self.candidates!r}")
        if not self.tol > 0:
            raise SpecError(f"[dpmin] tol must be > 0, got {self.tol}")


@dataclasses.dataclass(frozen=True)
class SweepSpec:
    """A validated sweep spec (see the module docstring for the TOML layout)."""

    name: str
    kind: str
    mode: str
    seed: int
    seeds: tuple[int, ...]
    buckets: tuple[int, ...]
    chunk_size: int
    lanes: int
    base: Mapping[str, Any]
    config: Mapping[str, Any]
    grid: Mapping[str, tuple]
    zip: Mapping[str, tuple]
    random: Mapping[str, Any]  # {"samples": int, key: (lo, hi, log)}
    dpmin: DpminSettings
    source: str = "<spec>"

    @property
    def varied(self) -> tuple[str, ...]:
        """Keys the spec varies (grid, zip, random), in table order."""
        return tuple(self.grid) + tuple(self.zip) + tuple(k for k in self.random if k != "samples")

    def canonical(self) -> dict:
        """A JSON-able dict of everything that defines the results (not chunking or devices)."""
        d = dataclasses.asdict(self)
        d.pop("source")
        d.pop("chunk_size")
        d.pop("name")
        return json.loads(json.dumps(d, sort_keys=True, default=list))

    def hash(self) -> str:
        """sha256 of the canonical form: resuming into a DIR made from another spec is refused."""
        blob = json.dumps(self.canonical(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()


def _err(src: str, where: str, msg: str) -> SpecError:
    return SpecError(f"{src}: {where}: {msg}")


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(float(v))


def load_spec(path: str | os.PathLike, kinds: Mapping[str, Any] | None = None,
              edit: Callable[[dict], dict] | None = None) -> SweepSpec:
    """Read and validate a TOML spec; ``edit`` may change the raw table first (the CLI's
    ``--set`` overrides). Raises FileNotFoundError or SpecError."""
    from jaxflock.validate import read_text

    path = os.fspath(path)
    text = read_text(path, "sweep spec")
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from None
    if edit is not None:
        data = edit(data)
    return parse_spec(data, source=path, kinds=kinds)


def parse_spec(data: Mapping[str, Any], source: str = "<spec>",
               kinds: Mapping[str, Any] | None = None) -> SweepSpec:
    """Validate a spec given as a dict (the parsed TOML): its sections, its [sweep] settings,
    the parameters of [base] and the axes of [grid], [zip] and [random] (against the kind),
    [config], [dpmin], and every distinct row of the scenario table it makes."""
    if kinds is None:
        kinds = KINDS
    src = source
    data, sw, kind_name, kind, mode = _sections(data, src, kinds)
    # count the scenarios from the raw axes first: a billion repeats must not even become a
    # tuple of seeds before it is refused (on a spec that validates, the raw count is
    # count_scenarios(spec), so this one check covers the validated table too)
    _check_table_size(src, _raw_count(data), kind, sw, data)
    seed, seeds, buckets, lanes, chunk_size = _sweep_settings(sw, src)
    chk = _KeyChecker(src, kind, kind_name)
    base = dict(data.get("base", {}))
    for key, value in base.items():
        chk.key("base", key)
        chk.value("base", key, value)
    try:
        config = kind.check_config(dict(data.get("config", {})))
    except (ParameterError, ValueError, TypeError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        raise _err(src, "[config]", msg) from None
    grid = _list_axes(data, "grid", chk)
    zipped = _list_axes(data, "zip", chk)
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        desc = ", ".join(f"{k}: {len(v)}" for k, v in zipped.items())
        raise _err(src, "[zip]", f"axes must have one length, got {desc}")
    random = _random_axes(dict(data.get("random", {})), chk)
    for key in base:
        if key in chk.seen:
            raise _err(src, f"[base] {key}", f"is also varied in [{chk.seen[key]}]")
    dpmin = _dpmin_settings(dict(data.get("dpmin", {})), mode, chk.seen, src)
    spec = SweepSpec(name=str(sw.get("name", os.path.splitext(os.path.basename(src))[0])),
                     kind=kind_name, mode=mode, seed=seed, seeds=seeds, buckets=buckets,
                     chunk_size=chunk_size, lanes=lanes, base=base, config=config, grid=grid,
                     zip=zipped, random=random, dpmin=dpmin, source=src)
    return _check_table(spec, kind, config)


def _sections(data: Mapping[str, Any], src: str, kinds):
    """The spec's sections checked (known, tables), dotted keys flattened, the kind resolved
    (and its ``expand_spec`` applied) -> (data, [sweep], kind name, kind, mode)."""
    for section in data:
        if section not in _SECTIONS:
            raise _err(src, f"[{section}]", f"unknown section (known: {', '.join(_SECTIONS)})")
        if not isinstance(data[section], dict):
            raise _err(src, f"[{section}]", "must be a table")
    # TOML's dotted keys (response.a_max = [...]) arrive as nested tables: back to "response.a_max"
    data = {sec: (_dotted(tab) if sec in ("base", "config", "grid", "zip", "random") else tab)
            for sec, tab in data.items()}
    sw = dict(data.get("sweep", {}))
    for key in sw:
        if key not in _SWEEP_KEYS:
            raise _err(src, f"[sweep] {key}", f"unknown key (known: {', '.join(_SWEEP_KEYS)})")
    kind_name = sw.get("kind", DEFAULT_KIND)
    if kind_name not in kinds:
        raise _err(src, "[sweep] kind", f"unknown kind {kind_name!r} (known: {', '.join(kinds)})")
    kind = kinds[kind_name]
    data = kind.expand_spec(data, src) if hasattr(kind, "expand_spec") else data  # policy=DIR
    mode = sw.get("mode", "simulate")
    if mode not in _MODES:
        raise _err(src, "[sweep] mode", f"must be one of {', '.join(_MODES)}, got {mode!r}")
    if mode == "dpmin" and not getattr(kind, "supports_dpmin", False):
        raise _err(src, "[sweep] mode", f"kind {kind_name!r} has no start distance to search")
    return data, sw, kind_name, kind, mode


def _sweep_settings(sw: Mapping[str, Any], src: str):
    """[sweep]'s seed, seeds (a count or a list; or repeats), buckets, lanes and chunk size,
    checked -> (seed, seeds, buckets, lanes, chunk_size)."""
    seed = sw.get("seed", 0)
    if not (isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed < 2**31):
        raise _err(src, "[sweep] seed", f"must be an integer in [0, 2^31), got {seed!r}")
    if "seeds" in sw and "repeats" in sw:
        raise _err(src, "[sweep] seeds", "give either seeds or repeats, not both")
    if "seeds" in sw:
        seeds = sw["seeds"]  # a count (as --seeds 8) or a list
        seeds = list(range(seeds)) if type(seeds) is int else seeds
        if not isinstance(seeds, list) or not seeds:
            raise _err(src, "[sweep] seeds", "must be a count >= 1 or a non-empty list")
        if not all(isinstance(s, int) and not isinstance(s, bool) and 0 <= s < 2**31
                   for s in seeds):
            raise _err(src, "[sweep] seeds", f"must be integers in [0, 2^31), got {seeds!r}")
        if len(set(seeds)) != len(seeds):
            raise _err(src, "[sweep] seeds", "has duplicates")
        seeds = tuple(seeds)
    else:
        repeats = sw.get("repeats", 1)
        if not (isinstance(repeats, int) and not isinstance(repeats, bool) and repeats >= 1):
            raise _err(src, "[sweep] repeats", f"must be an integer >= 1, got {repeats!r}")
        seeds = tuple(range(repeats))
    buckets = sw.get("buckets", list(DEFAULT_BUCKETS))
    if (not isinstance(buckets, list) or not buckets
            or not all(isinstance(b, int) and not isinstance(b, bool) and b >= 1
                       for b in buckets)):
        raise _err(src, "[sweep] buckets", f"must be a non-empty list of integers >= 1, "
                   f"got {buckets!r}")
    buckets = tuple(sorted(set(buckets)))
    lanes = sw.get("lanes", 4)
    if not (isinstance(lanes, int) and not isinstance(lanes, bool) and 1 <= lanes <= 1024):
        raise _err(src, "[sweep] lanes", f"must be an integer in [1, 1024], got {lanes!r}")
    chunk_size = sw.get("chunk_size", 16)
    if not (isinstance(chunk_size, int) and not isinstance(chunk_size, bool) and chunk_size >= 1):
        raise _err(src, "[sweep] chunk_size", f"must be an integer >= 1, got {chunk_size!r}")
    return seed, seeds, buckets, lanes, chunk_size


class _KeyChecker:
    """A spec's parameter keys and values against its kind; ``seen`` records which section
    varies each key (a key may be varied once)."""

    reserved = {"seed", "scenario_id"}

    def __init__(self, src: str, kind, kind_name: str):
        self.src, self.kind, self.kind_name = src, kind, kind_name
        self.known = kind.parameters()
        self.seen: dict[str, str] = {}

    def key(self, section: str, key: str):
        if key in self.reserved:
            raise _err(self.src, f"[{section}] {key}", "is reserved (use [sweep] seeds/repeats)")
        if key not in self.known:
            raise _err(self.src, f"[{section}] {key}", f"unknown parameter for kind "
                       f"{self.kind_name!r} (known: {', '.join(sorted(self.known))})")

    def value(self, section: str, key: str, value):
        try:
            self.kind.check_value(key, value)
        except (ParameterError, ValueError, TypeError) as exc:
            msg = exc.args[0] if exc.args else str(exc)
            raise _err(self.src, f"[{section}] {key}", f"invalid value {value!r}: {msg}") from None

    def claim(self, section: str, key: str):
        if key in self.seen:
            raise _err(self.src, f"[{section}] {key}", f"already varied in [{self.seen[key]}]")
        self.seen[key] = section


def _list_axes(data: Mapping[str, Any], section: str, chk: _KeyChecker) -> dict[str, tuple]:
    """The axes of [grid] or [zip]: each a non-empty list of valid values."""
    out: dict[str, tuple] = {}
    for key, values in data.get(section, {}).items():
        chk.key(section, key)
        chk.claim(section, key)
        if not isinstance(values, list):
            raise _err(chk.src, f"[{section}] {key}", "must be a list of values")
        if not values:
            raise _err(chk.src, f"[{section}] {key}", "is an empty axis")
        for v in values:
            chk.value(section, key, v)
        out[key] = tuple(values)
    return out


def _random_axes(rnd_in: dict, chk: _KeyChecker) -> dict[str, Any]:
    """[random]: ``samples`` and, per key, [lo, hi] or {lo, hi, log} (uniform or log-uniform)."""
    src = chk.src
    random: dict[str, Any] = {}
    if not rnd_in:
        return random
    samples = rnd_in.pop("samples", None)
    if not (isinstance(samples, int) and not isinstance(samples, bool) and samples >= 1):
        raise _err(src, "[random] samples", f"must be an integer >= 1, got {samples!r}")
    if not rnd_in:
        raise _err(src, "[random]", "has samples but no parameter to draw")
    random["samples"] = samples
    for key, rng in rnd_in.items():
        chk.key("random", key)
        chk.claim("random", key)
        log = False
        if isinstance(rng, dict):
            extra = set(rng) - {"lo", "hi", "log"}
            if extra:
                raise _err(src, f"[random] {key}", f"unknown field(s) {sorted(extra)} "
                           "(known: lo, hi, log)")
            log = rng.get("log", False)
            if not isinstance(log, bool):
                raise _err(src, f"[random] {key}", "log must be true or false")
            rng = [rng.get("lo"), rng.get("hi")]
        if not (isinstance(rng, list) and len(rng) == 2 and all(_is_number(v) for v in rng)):
            raise _err(src, f"[random] {key}", f"must be [lo, hi] (numbers), got {rng!r}")
        lo, hi = float(rng[0]), float(rng[1])
        if not lo < hi:
            raise _err(src, f"[random] {key}", f"is an empty range: need lo < hi, got "
                       f"[{lo}, {hi}]")
        if log and lo <= 0:
            raise _err(src, f"[random] {key}", "log-uniform needs lo > 0")
        chk.value("random", key, lo)
        chk.value("random", key, hi)
        random[key] = (lo, hi, log)
    return random


def _dpmin_settings(dp_in: dict, mode: str, seen: dict, src: str) -> "DpminSettings":
    """[dpmin] (only in mode "dpmin", where start_distance must not be varied)."""
    if dp_in and mode != "dpmin":
        raise _err(src, "[dpmin]", "given but [sweep] mode is not \"dpmin\"")
    for key in dp_in:
        if key not in ("lo", "hi", "candidates", "tol"):
            raise _err(src, f"[dpmin] {key}", "unknown key (known: lo, hi, candidates, tol)")
    if mode == "dpmin" and "start_distance" in seen:
        raise _err(src, f"[{seen['start_distance']}] start_distance",
                   "is what mode \"dpmin\" searches; do not vary it")
    try:
        return DpminSettings(**dp_in)
    except TypeError as exc:
        raise _err(src, "[dpmin]", str(exc)) from None
    except SpecError as exc:
        raise SpecError(f"{src}: {exc.args[0]}") from None


def _check_table(spec: SweepSpec, kind, config: dict) -> SweepSpec:
    """The largest flock fits the largest bucket and every distinct row builds valid
    parameters; the kind's config completed (``finalize_config``); the run's size and step
    checked. Returns the final spec."""
    src = spec.source
    table = scenario_table(spec, kind)
    n_big = int(table["n"].max())
    if n_big > spec.buckets[-1]:
        raise _err(src, "[sweep] buckets", f"largest bucket {spec.buckets[-1]} < largest n "
                   f"{n_big}")
    varied = [k for k in spec.varied]
    check = table.drop_duplicates(subset=varied) if varied else table.iloc[:1]
    for row in check.drop(columns=["scenario_id", "bucket"]).to_dict("records"):
        try:
            kind.check_row(row)
        except (ParameterError, ValueError, TypeError) as exc:
            msg = exc.args[0] if exc.args else str(exc)
            vals = ", ".join(f"{k}={row[k]!r}" for k in spec.varied if k in row)
            raise _err(src, "scenario" + (f" ({vals})" if vals else ""), msg) from None
    if hasattr(kind, "finalize_config"):
        spec = dataclasses.replace(spec, config=kind.finalize_config(dict(config), table, spec))
    _check_run_size(spec, kind, n_big, check)
    return spec


def count_scenarios(spec: SweepSpec) -> int:
    """Rows of the scenario table, counted from the axes (the table is not built)."""
    n = 1
    for values in spec.grid.values():
        n *= len(values)
    if spec.zip:
        n *= len(next(iter(spec.zip.values())))
    if spec.random:
        n *= int(spec.random["samples"])
    return n * len(spec.seeds)


def _raw_count(data: Mapping[str, Any]) -> int:
    """The scenario count of an unvalidated spec dict (axes that are not lists count 1)."""
    def length(v):
        return len(v) if isinstance(v, (list, tuple)) else 1

    sw = data.get("sweep", {}) if isinstance(data.get("sweep"), dict) else {}
    n = 1
    for section in ("grid",):
        axes = data.get(section, {})
        if isinstance(axes, dict):
            for v in axes.values():
                n *= length(v)
    zipped = data.get("zip", {})
    if isinstance(zipped, dict) and zipped:
        n *= max(length(v) for v in zipped.values())
    rnd = data.get("random", {})
    if isinstance(rnd, dict) and _is_number(rnd.get("samples")):
        n *= max(int(rnd["samples"]), 1)
    if "seeds" in sw:
        n *= max(int(sw["seeds"]), 1) if _is_number(sw["seeds"]) else length(sw["seeds"])
    elif _is_number(sw.get("repeats")):
        n *= max(int(sw["repeats"]), 1)
    return n


def _check_table_size(src: str, rows: int, kind, sw: Mapping[str, Any],
                      data: Mapping[str, Any]) -> None:
    """Refuse a sweep whose scenario table (and one chunk's inputs) would not fit in memory."""
    def num(v, default):
        return int(v) if _is_number(v) and v >= 1 else default

    buckets = sw.get("buckets", list(DEFAULT_BUCKETS))
    big = max([int(b) for b in buckets if _is_number(b)] or [max(DEFAULT_BUCKETS)]) \
        if isinstance(buckets, list) else max(DEFAULT_BUCKETS)
    chunk = num(sw.get("chunk_size"), 16)
    dp = data.get("dpmin", {}) if isinstance(data.get("dpmin"), dict) else {}
    candidates = num(dp.get("candidates"), 8) if sw.get("mode") == "dpmin" else 1
    try:
        validate.check_run(f"{src}: sweep of {rows:.3g} scenarios",
                           bytes_=validate.estimate_run_bytes(
                               big, lanes=num(sw.get("lanes"), 4), scenarios=chunk * candidates,
                               table_rows=rows, table_columns=len(kind.defaults()) + 4))
    except ParameterError as exc:
        raise SpecError(exc.args[0]) from None


def _check_run_size(spec: SweepSpec, kind, n_big: int, rows) -> None:
    """Steps per scenario (the config for the largest flock), then each row's step (check_rows)."""
    try:
        steps = kind.make_config(dict(spec.config), n_big).steps
        validate.check_run(f"{spec.source}: [config]", steps=steps)
        check_rows(spec, kind, n_big, rows)
    except (ParameterError, ValueError, TypeError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        raise SpecError(msg if msg.startswith(spec.source) else f"{spec.source}: [config]: {msg}") \
            from None


def _lhs(samples: int, dims: int, seed: int) -> np.ndarray:
    """Latin hypercube in [0, 1)^dims: one point per stratum on every axis (NumPy, seeded)."""
    rng = np.random.default_rng(seed)
    u = (rng.random((samples, dims)) + np.arange(samples)[:, None]) / samples
    for d in range(dims):
        u[:, d] = u[rng.permutation(samples), d]
    return u


def scenario_table(spec: SweepSpec, kind=None) -> pd.DataFrame:
    """Expand a spec to one row per scenario.

    Columns: ``scenario_id`` (0..N-1, canonical order), ``seed``, every parameter the kind takes
    (base values, kind defaults, axis values) and ``bucket`` (the padded flock size).
    """
    if kind is None:
        kind = KINDS[spec.kind]
    grid_keys = list(spec.grid)
    grid_pts = list(itertools.product(*(spec.grid[k] for k in grid_keys))) or [()]
    zip_keys = list(spec.zip)
    zip_pts = list(zip(*(spec.zip[k] for k in zip_keys))) if zip_keys else [()]
    rnd_keys = [k for k in spec.random if k != "samples"]
    if rnd_keys:
        u = _lhs(spec.random["samples"], len(rnd_keys), spec.seed)
        rnd_pts = []
        for row in u:
            vals = []
            for k, ui in zip(rnd_keys, row):
                lo, hi, log = spec.random[k]
                val = math.exp(math.log(lo) + ui * (math.log(hi) - math.log(lo))) if log \
                    else lo + ui * (hi - lo)
                vals.append(kind.coerce(k, val))
            rnd_pts.append(tuple(vals))
    else:
        rnd_pts = [()]
    defaults = dict(kind.defaults())
    defaults.update(spec.base)
    records = []
    for g in grid_pts:
        for z in zip_pts:
            for r in rnd_pts:
                for s in spec.seeds:
                    row = dict(defaults)
                    row.update(zip(grid_keys, g))
                    row.update(zip(zip_keys, z))
                    row.update(zip(rnd_keys, r))
                    row["seed"] = int(s)
                    records.append(row)
    if hasattr(kind, "resolve_row"):  # each row resolved once (a herding row: its preset)
        records = [kind.resolve_row(row) for row in records]
    df = pd.DataFrame.from_records(records)
    df.insert(0, "scenario_id", np.arange(len(df), dtype=np.int64))
    buckets = np.asarray(spec.buckets)
    n = df["n"].to_numpy().astype(int)
    idx = np.searchsorted(buckets, n, side="left")
    df["bucket"] = np.where(idx < len(buckets), buckets[np.minimum(idx, len(buckets) - 1)], -1)
    return df
