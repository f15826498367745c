"""The ``jaxflock`` command line (CONTRACT.md).

Each subcommand lives in its own module under ``jaxflock/commands/`` and exposes
``register(subparsers, parents)``; this module discovers them, parses, dispatches, and turns
bad input into one clear line on stderr with exit code 2 (no traceback).
"""
from __future__ import annotations

import argparse
import importlib
import math
import pkgutil
import sys
from typing import Any, Callable, Sequence

import jaxflock
import jaxflock.commands
from jaxflock import validate
from jaxflock.encode import dumps, jsonable
from jaxflock.params import ParameterError

__all__ = ["main", "UsageError", "emit", "jsonable", "parse_sets", "common_parent"]


class UsageError(Exception):
    """Bad input on the command line: printed as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    def error(self, message: str):  # one line, exit 2 (argparse's own convention too)
        self.exit(2, f"{self.prog}: error: {message}\n")


def _global_options(parser: argparse.ArgumentParser, default: Any) -> None:
    """--debug and --no-limits, accepted before or after the command name."""
    parser.add_argument("--debug", action="store_true", default=default,
                        help="on an unexpected error, print the traceback")
    parser.add_argument("--no-limits", dest="no_limits", action="store_true", default=default,
                        help="lift the size limits (10^8 steps per scenario, 80%% of the "
                             "available memory; docs/parameters.md)")


def common_parent() -> argparse.ArgumentParser:
    """Options every command has: --json, repeatable --set KEY=VALUE, --debug, --no-limits."""
    parent = argparse.ArgumentParser(add_help=False)
    _global_options(parent, argparse.SUPPRESS)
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


def _command_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(jaxflock.commands.__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="jaxflock", description=(
        "JAX batch simulator of robotic herding of bird flocks "
        "(Paranjape, Chung, Kim & Shim, IEEE T-RO 2018)."))
    parser.add_argument("--version", action="version", version=f"jaxflock {jaxflock.__version__}")
    _global_options(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    parents = [common_parent()]
    for name in _command_modules():
        module = importlib.import_module(f"jaxflock.commands.{name}")
        module.register(sub, parents)
    return parser


#: OSError kinds that are the user's input (a path that is a file, a folder, unwritable ...).
_INPUT_OS_ERRORS = (FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError,
                    PermissionError)


def _known_errors() -> tuple[type[BaseException], ...]:
    return (UsageError, ParameterError) + _INPUT_OS_ERRORS


def error_line(exc: BaseException) -> str:
    """The one line a known error prints (without the ``jaxflock CMD: error:`` prefix)."""
    if isinstance(exc, _INPUT_OS_ERRORS) and getattr(exc, "filename", None):
        if isinstance(exc, FileNotFoundError):
            return f"file not found: {exc.filename}"
        return f"{exc.strerror or type(exc).__name__}: {exc.filename}"
    msg = exc.args[0] if exc.args else str(exc)
    return str(msg).replace("\n", " ")


def main(argv: Sequence[str] | None = None) -> int:
    """Parse, dispatch and turn every error into one line: bad input (UsageError,
    ParameterError and the input kinds of OSError) exits 2; anything unexpected exits 1 with
    its name and "rerun with --debug for the traceback"."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # a usage error (one line, 2), --help or --version (0)
        return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
    func: Callable[[argparse.Namespace], int | None] | None = getattr(args, "func", None)
    if func is None:
        parser.print_help(sys.stderr)
        return 2
    name = args.command + (f" {args.fit_command}" if getattr(args, "fit_command", None) else "")
    debug = bool(getattr(args, "debug", False))
    try:
        with validate.limits(enforce=not getattr(args, "no_limits", False)):
            rc = func(args)
    except _known_errors() as exc:
        sys.stderr.write(f"jaxflock {name}: error: {error_line(exc)}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("interrupted\n")
        return 130
    except Exception as exc:  # noqa: BLE001 - the one place that catches everything
        if debug:
            raise
        text = " ".join(str(exc).split())
        if len(text) > 300:
            text = text[:300] + "..."
        sys.stderr.write(f"jaxflock {name}: unexpected error: {type(exc).__name__}: {text} "
                         "(rerun with --debug for the traceback)\n")
        return 1
    return int(rc or 0)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
