"""What every command shares: the usage error, the common options, ``--set`` parsing and the
printing of a result. The dispatcher (``jaxflock.cli``) imports the commands; the commands import
this module, never the dispatcher."""
from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Sequence

from jaxflock.encode import dumps, jsonable

__all__ = ["Parser", "HelpFormatter", "UsageError", "emit", "human_lines", "jsonable", "parse_sets",
           "common_parent", "global_options", "apply_precision", "wants_x64", "PRECISIONS",
           "seeds_arg", "seed_list"]

#: the arithmetic a command may run in (``--precision``)
PRECISIONS = ("float32", "float64")


class UsageError(Exception):
    """Bad input on the command line: printed as one line, exit code 2."""


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows each option's default, except where there is nothing to show (a flag, no default)."""

    def _get_help_string(self, action):
        help_ = action.help or ""
        d = action.default
        if d is None or d is False or d is argparse.SUPPRESS or d == [] or "%(default)" in help_:
            return help_
        return super()._get_help_string(action)


class Parser(argparse.ArgumentParser):
    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str):  # one line, exit 2 (argparse's own convention too)
        self.exit(2, f"{self.prog}: error: {message}{did_you_mean(message)}\n")


def did_you_mean(message: str) -> str:
    """``"; did you mean 'simulate'?"`` for argparse's "invalid choice: 'simulat' (choose from
    ...)" where a choice is close (difflib), else ``""``."""
    import difflib
    import re

    m = re.search(r"invalid choice: '([^']*)' \(choose from (.*)\)", message)
    if not m:
        return ""
    choices = re.findall(r"'([^']*)'", m.group(2)) or [c.strip() for c in m.group(2).split(",")]
    close = difflib.get_close_matches(m.group(1), choices, n=1, cutoff=0.6)
    return f"; did you mean {close[0]!r}?" if close else ""


def global_options(parser: argparse.ArgumentParser, default: Any) -> None:
    """--debug, --no-limits and --no-cache, accepted before or after the command name."""
    parser.add_argument("--debug", action="store_true", default=default,
                        help="on an unexpected error, print the traceback")
    parser.add_argument("--no-limits", dest="no_limits", action="store_true", default=default,
                        help="lift the size limits (10^8 steps per scenario, 80%% of the "
                             "available memory; docs/parameters.md)")
    parser.add_argument("--no-cache", dest="no_cache", action="store_true", default=default,
                        help="neither read nor write the cache of compiled programs and relaxed "
                             "flocks (default: the user cache folder, or $JAXFLOCK_CACHE_DIR; "
                             "docs/cache.md)")


def common_parent() -> argparse.ArgumentParser:
    """Options every command has: --json, repeatable --set KEY=VALUE, --debug, --no-limits."""
    parent = argparse.ArgumentParser(add_help=False)
    global_options(parent, argparse.SUPPRESS)
    parent.add_argument("--json", action="store_true",
                        help="print exactly one JSON object on stdout (logs go to stderr)")
    parent.add_argument("--set", dest="sets", action="append", default=[], metavar="KEY=VALUE",
                        help="override a parameter, e.g. --set k_p=20 (repeatable)")
    parent.add_argument("--precision", choices=PRECISIONS, default=None,
                        help="arithmetic of the computation (default: float32, or float64 where "
                             "JAX_ENABLE_X64=1; fit, stability, theory and analyse ratios compute "
                             "in float64 unless given float32)")
    return parent


def apply_precision(args: argparse.Namespace):
    """Set JAX's x64 flag from ``--precision`` (before any JAX computation); returns the
    previous value to restore, or None where the option was not given (nothing changed)."""
    precision = getattr(args, "precision", None)
    if precision is None:
        return None
    import jax

    before = bool(jax.config.read("jax_enable_x64"))
    jax.config.update("jax_enable_x64", precision == "float64")
    return before


def wants_x64(args: argparse.Namespace, default: bool = True) -> bool:
    """Whether a command whose own default is float64 (fit, stability, theory, analyse ratios)
    runs in float64: yes unless ``--precision float32`` was given."""
    precision = getattr(args, "precision", None)
    return default if precision is None else precision == "float64"


def _parse_value(text: str) -> Any:
    t = text.strip()
    low = t.lower()
    if low in ("true", "false"):
        return low == "true"
    try:
        return int(t)
    except ValueError:
        pass
    try:
        value = float(t)
    except ValueError:
        pass
    else:
        if not math.isfinite(value):
            raise UsageError(f"--set value {text!r} is not finite")
        return value
    if t.startswith("[") or t.startswith("("):
        try:
            items = [float(s) for s in t.strip("[]()").split(",") if s.strip()]
        except ValueError as exc:
            raise UsageError(f"cannot parse list value {text!r}") from exc
        if not all(math.isfinite(i) for i in items):
            raise UsageError(f"--set value {text!r} is not finite")
        return items
    return t


def seeds_arg(text: str):
    """``--seeds``, the same as a sweep spec's ``seeds``: ``8`` is a count (8 seeds from the
    first), ``3,7,11`` a list of seeds. Returns the count (int) or the list."""
    t = str(text).strip()
    try:
        if "," in t:
            seeds = [int(s) for s in t.strip("[]").split(",") if s.strip()]
            if not seeds:
                raise ValueError
        else:
            count = int(t)
            if count < 1:
                raise argparse.ArgumentTypeError(
                    f"a count of seeds must be >= 1, got {t} (one seed S: --seeds S,)")
            return count
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a count (8) or a list (3,7,11), got {t!r}") from None
    if any(not 0 <= s < 2 ** 31 for s in seeds):
        raise argparse.ArgumentTypeError(f"seeds must be in [0, 2^31), got {t}")
    if len(set(seeds)) != len(seeds):
        raise argparse.ArgumentTypeError(f"seeds must not repeat, got {t}")
    return seeds


def seed_list(seeds, first: int = 0) -> list[int]:
    """``seeds_arg``'s value as a list: a count N is ``first .. first + N - 1``."""
    if isinstance(seeds, (list, tuple)):
        return [int(s) for s in seeds]
    return list(range(int(first), int(first) + int(seeds)))


def parse_sets(sets: Sequence[str]) -> dict[str, Any]:
    """``["k_p=20", "v_d=[1,0,0]"]`` -> ``{"k_p": 20, "v_d": [1.0, 0.0, 0.0]}``."""
    out: dict[str, Any] = {}
    for item in sets:
        key, sep, value = item.partition("=")
        key = key.strip()
        if not sep or not key:
            raise UsageError(f"--set expects KEY=VALUE, got {item!r}")
        out[key] = _parse_value(value)
    return out


def _number(v: float) -> str:
    if abs(v) >= 1e308:
        return "inf" if v > 0 else "-inf"
    return f"{v:.4g}"


def fmt_value(v: Any) -> str:
    """One value for people: floats to 4 significant digits, lists as ``a, b, c`` (numbers)
    or ``[lo, hi]`` (an interval: a key ending in ``ci``)."""
    if isinstance(v, bool) or v is None:
        return str(v).lower() if isinstance(v, bool) else "n/a"
    if isinstance(v, float):
        return _number(v)
    if isinstance(v, (list, tuple)):
        return ", ".join("n/a" if x is None else fmt_value(x) for x in v)
    return str(v)


def human_lines(result: dict[str, Any], indent: str = "") -> list[str]:
    """``key  value`` lines of a (``jsonable``) result: None (not applicable, or NaN) hidden,
    floats to 4 significant digits, an interval (key ending in ``ci``) as ``[lo, hi]``, a list
    of files (or of many strings) one per line, a table (dict) indented beneath its key."""
    shown = {k: v for k, v in result.items() if v is not None and v != {} and v != []}
    width = max((len(k) for k in shown), default=0)
    lines = []
    for k, v in shown.items():
        if isinstance(v, dict):
            lines.append(f"{indent}{k}")
            lines += human_lines(v, indent + "  ")
        elif isinstance(v, list) and v and all(isinstance(x, str) for x in v) and (
                len(v) > 3 or sum(len(x) for x in v) > 60 or any("/" in x for x in v)):
            lines.append(f"{indent}{k:<{width}}  {v[0]}")
            lines += [f"{indent}{'':<{width}}  {x}" for x in v[1:]]
        elif isinstance(v, list) and v and all(isinstance(x, dict) for x in v):
            lines.append(f"{indent}{k}")
            for x in v:
                lines.append(f"{indent}  -")
                lines += human_lines(x, indent + "    ")
        elif isinstance(v, list) and (k.endswith("ci") or k.endswith("_ci")) and len(v) == 2:
            lines.append(f"{indent}{k:<{width}}  [{fmt_value(v)}]")
        else:
            lines.append(f"{indent}{k:<{width}}  {fmt_value(v)}")
    return lines


def emit(result: dict[str, Any], args: argparse.Namespace) -> None:
    """Print a command's result: one JSON object with --json (full precision), else readable
    ``key  value`` lines (``human_lines``)."""
    result = jsonable(result)
    if getattr(args, "json", False):
        sys.stdout.write(dumps(result, sort_keys=False) + "\n")
    else:
        for line in human_lines(result):
            sys.stdout.write(line + "\n")
    sys.stdout.flush()
