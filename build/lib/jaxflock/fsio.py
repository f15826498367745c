"""The one way jaxflock writes a file: atomically.

Every file is written under a temporary name in the same folder (``.tmp-NAME-PID-K``, unique per
process and per write, so concurrent writers never share one) and moved into place with
``os.replace`` (atomic on POSIX): a killed process leaves the old file or the new one, never part
of one. With ``fsync`` (the default) the data is fsynced before the rename and the folder after
it, which also guards against power loss. A failed write removes its temporary.

JSON goes through ``jaxflock.encode`` (``write_json``): NaN is written as null and +-inf as
+-1e308, the same as every command's ``--json`` prints them.
"""
from __future__ import annotations

import itertools
import os
from typing import Any, Callable

from jaxflock.encode import dumps

__all__ = ["fsync_dir", "temp_name", "atomic_write", "atomic_write_bytes", "atomic_write_text",
           "write_json"]

_counter = itertools.count()


def fsync_dir(path: str) -> None:
    """fsync a folder (makes a rename in it durable); a no-op where folders have no fd."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:  # pragma: no cover - platforms without directory fds
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def temp_name(path) -> str:
    """A fresh temporary name beside ``path``: ``DIR/.tmp-NAME-PID-K``."""
    path = os.fspath(path)
    return os.path.join(os.path.dirname(path),
                        f".tmp-{os.path.basename(path)}-{os.getpid()}-{next(_counter)}")


def atomic_write(path, write: Callable[[str], Any], fsync: bool = True) -> None:
    """Call ``write(tmp)`` to make the file under a temporary name, then move it onto ``path``.
    ``fsync``: fsync the file before the rename and its folder after it."""
    path = os.fspath(path)
    tmp = temp_name(path)
    try:
        write(tmp)
        if fsync:
            with open(tmp, "rb") as fh:
                os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise
    if fsync:
        fsync_dir(os.path.dirname(path) or ".")


def atomic_write_bytes(path, data: bytes, fsync: bool = True) -> None:
    """Write ``data`` to ``path`` atomically (see the module's docstring)."""
    def write(tmp: str) -> None:
        with open(tmp, "wb") as fh:
            fh.write(data)

    atomic_write(path, write, fsync=fsync)


def atomic_write_text(path, text: str, fsync: bool = True) -> None:
    """Write ``text`` (UTF-8) to ``path`` atomically."""
    atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def write_json(path, obj: Any, indent: int | None = 1, fsync: bool = True, **kwargs: Any) -> str:
    """Write ``obj`` as strict JSON (``encode.dumps``: NaN -> null, +-inf -> +-1e308) to
    ``path`` atomically, with a final newline; returns ``path``. ``kwargs`` go to json.dumps."""
    atomic_write_text(path, dumps(obj, indent=indent, **kwargs) + "\n", fsync=fsync)
    return path
