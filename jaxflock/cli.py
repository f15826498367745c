"""The ``jaxflock`` command line.

Each subcommand lives in its own module under ``jaxflock/commands/`` and exposes
``register(subparsers, parents)``; this module discovers them, parses, dispatches, and turns
bad input into one clear line on stderr with exit code 2 (no traceback).
"""
from __future__ import annotations

import argparse
import importlib
import pkgutil
import sys
from typing import Callable, Sequence

import jaxflock
import jaxflock.commands
from jaxflock import cache, validate
from jaxflock.commands._shared import (Parser, UsageError, common_parent, emit,  # noqa: F401
                                       global_options, jsonable, parse_sets)
from jaxflock.errors import ParameterError

__all__ = ["main", "UsageError", "emit", "jsonable", "parse_sets", "common_parent"]


def _command_modules() -> list[str]:
    return sorted(m.name for m in pkgutil.iter_modules(jaxflock.commands.__path__) if not m.name.startswith("_"))


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="jaxflock", description=(
        "JAX batch simulator of robotic herding of bird flocks "
        "(Paranjape, Chung, Kim & Shim, IEEE T-RO 2018)."))
    parser.add_argument("--version", action="version", version=f"jaxflock {jaxflock.__version__}")
    global_options(parser, False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=Parser)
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
    cache.configure(no_cache=bool(getattr(args, "no_cache", False)))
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
