"""The ``jaxflock`` command line (CONTRACT.md).

Each subcommand lives in its own module under ``jaxflock/commands/`` and exposes
``register(subparsers, parents)``; this module discovers them, parses, dispatches, and turns
bad input into one clear line on stderr with exit code 2 (no traceback).
"""
from __future__ import annotations

import argparse
import importlib
import json
import math
import pkgutil
import sys
from typing import Any, Callable, Sequence

import jaxflock
import jaxflock.commands
from jaxflock.encode import jsonable
from jaxflock.params import ParameterError

__all__ = ["main", "UsageError", "emit", "jsonable", "parse_sets", "common_parent"]


class UsageError(Exception):
    """Bad input on the command line: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own convention too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def common_parent() -> argparse.ArgumentParser:
    """Options every command has: --json and repeatable --set KEY=VALUE."""
    parent = argparse.ArgumentParser(add_help=False)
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
        sys.stdout.write(json.dumps(result, sort_keys=False) + "\n")
    else:
        width = max((len(k) for k in result), default=0)
        for k, v in result.items():
            sys.stdout.write(f"{k:<{width}}  {v}\n")
    sys.stdout.flush()


def _command_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(jaxflock.commands.__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxflock", description=(
        "JAX batch simulator of robotic herding of bird flocks "
        "(Paranjape, Chung, Kim & Shim, IEEE T-RO 2018)."))
    parser.add_argument("--version", action="version", version=f"jaxflock {jaxflock.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parents = [common_parent()]
    for name in _command_modules():
        module = importlib.import_module(f"jaxflock.commands.{name}")
        module.register(sub, parents)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    func: Callable[[argparse.Namespace], int | None] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    try:
        rc = func(args)
    except (UsageError, ParameterError, FileNotFoundError, KeyError) as exc:
        msg = exc.args[0] if exc.args else str(exc)
        if isinstance(exc, FileNotFoundError) and getattr(exc, "filename", None):
            msg = f"file not found: {exc.filename}"
        sys.stderr.write(f"jaxflock {args.command}: error: {msg}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
