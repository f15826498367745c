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

import contextlib
import itertools
import os
import shutil
import tempfile
from typing import Any, Callable, Iterator

from jaxflock.encode import dumps

__all__ = ["fsync_dir", "temp_name", "atomic_write", "atomic_write_bytes", "atomic_write_text",
           "write_json", "staged_folder", "atomic_text_file", "write_csv", "save_figure"]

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


@contextlib.contextmanager
def staged_folder(out, last: tuple[str, ...] = ("summary.json",)) -> Iterator[str]:
    """A run's files committed together: yields a temporary folder to write them into; when
    the block ends without error they move to ``out`` -- by one rename of the whole folder when
    ``out`` does not exist yet, else file by file with ``os.replace``, the ``last`` names (the
    summary that lists the others) after all the others. On an error (or a kill) the temporary
    folder is removed and ``out`` keeps what it held."""
    out = os.fspath(out)
    fresh = not os.path.exists(out)
    parent = os.path.dirname(os.path.abspath(out)) if fresh else out
    if fresh:
        os.makedirs(parent, exist_ok=True)
    stage = tempfile.mkdtemp(prefix=f".tmp-{os.path.basename(os.path.abspath(out))}-",
                             dir=parent)
    try:
        yield stage
        names = sorted(os.listdir(stage), key=lambda n: (n in last, last.index(n)
                                                         if n in last else 0, n))
        for name in names:
            with open(os.path.join(stage, name), "rb") as fh:
                os.fsync(fh.fileno())
        if fresh:
            try:
                os.rename(stage, out)
                fsync_dir(parent)
                return
            except OSError:  # created meanwhile by someone else: move file by file
                pass
        os.makedirs(out, exist_ok=True)
        for name in names:
            os.replace(os.path.join(stage, name), os.path.join(out, name))
        fsync_dir(out)
    finally:
        if os.path.isdir(stage):
            shutil.rmtree(stage, ignore_errors=True)


@contextlib.contextmanager
def atomic_text_file(path, fsync: bool = True) -> Iterator[Any]:
    """``with atomic_text_file(p) as fh: fh.write(...)``: the text is collected in memory and
    written to ``p`` atomically when the block ends without error (nothing written otherwise)."""
    import io

    buf = io.StringIO()
    yield buf
    atomic_write_text(path, buf.getvalue(), fsync=fsync)


def write_csv(path, df, fsync: bool = True, **kwargs: Any) -> str:
    """``df.to_csv(path, index=False, **kwargs)`` atomically; returns ``path``."""
    kwargs.setdefault("index", False)
    atomic_write(path, lambda tmp: df.to_csv(tmp, **kwargs), fsync=fsync)
    return os.fspath(path)


def save_figure(fig, path, fsync: bool = True, **kwargs: Any) -> str:
    """``fig.savefig(path, **kwargs)`` atomically (the format from the name's extension)."""
    ext = os.path.splitext(os.fspath(path))[1].lstrip(".") or "png"
    kwargs.setdefault("format", ext)
    atomic_write(path, lambda tmp: fig.savefig(tmp, **kwargs), fsync=fsync)
    return os.fspath(path)
