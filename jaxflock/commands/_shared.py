"""What every command shares: the usage error, the common options, ``--set`` parsing and the
printing of a result. The dispatcher (``jaxflock.cli``) imports the commands; the commands import
this module, never the dispatcher."""
from __future__ import annotations

import argparse
import math
import sys
from typing import Any, Sequence

from jaxflock.encode import dumps, jsonable

__all__ = ["Parser", "UsageError", "emit", "jsonable", "parse_sets", "common_parent", "global_options"]


class UsageError(Exception):
    """Bad input on the command line: printed as one line, exit code 2."""


class Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own convention too)
        self.exit(2, f"{self.prog}: error: {message}\n")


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
    return parent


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


def emit(result: dict[str, Any], args: argparse.Namespace) -> None:
    """Print a command's result: one JSON object with --json, else ``key: value`` lines."""
    result = jsonable(result)
    if getattr(args, "json", False):
        sys.stdout.write(dumps(result, sort_keys=False) + "\n")
    else:
        width = max((len(k) for k in result), default=0)
        for k, v in result.items():
            sys.stdout.write(f"{k:<{width}}  {v}\n")
    sys.stdout.flush()
