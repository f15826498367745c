"""The on-disk cache of the command line: compiled XLA programs and relaxed initial flocks.

A herding run spends most of its first seconds compiling; the second identical run reads the
compiled program back (JAX's persistent compilation cache) and the relaxed start flock (an
``.npz`` keyed on everything it depends on, ``jaxflock.flocks.relaxed``) instead.

Where it lives (first that applies):

- ``--no-cache`` on the command line, or ``JAXFLOCK_NO_CACHE=1``: no cache at all;
- ``JAXFLOCK_CACHE_DIR=DIR``: DIR (``JAXFLOCK_CACHE_DIR=`` , empty, also turns it off);
- otherwise the user cache folder, ``platformdirs.user_cache_dir("jaxflock")``
  (``~/.cache/jaxflock`` on Linux, ``~/Library/Caches/jaxflock`` on macOS).

Inside: ``programs/`` (the compiled herding program of ``jaxflock simulate``, serialised: a warm
run loads it instead of tracing, lowering and looking the program up again; keyed on the
package's source, the static configuration, the argument shapes and dtypes, JAX and the device),
``jit/`` (XLA executables: one file per compiled program and static configuration,
about 1 MB for a herding program and a few kB for each small one) and ``flocks/`` (a few kB per
relaxed flock). Nothing is evicted: the folder grows by one set of files per new configuration
(tens of MB after many different sweeps) and deleting it is always safe. A
``JAX_COMPILATION_CACHE_DIR`` set in the environment keeps JAX's own choice for ``jit/``.
"""
from __future__ import annotations

import contextlib
import functools
import hashlib
import os
import sys
import tempfile
import zipfile
from typing import Any, Iterator

__all__ = ["ENV_DIR", "ENV_OFF", "cache_dir", "configure", "configured", "active_dir",
           "source_digest", "array_key", "load_arrays", "save_arrays", "package_digest",
           "program_key", "compiled_call", "EXPORT_STATS"]

ENV_DIR = "JAXFLOCK_CACHE_DIR"
ENV_OFF = "JAXFLOCK_NO_CACHE"
#: programs compiling faster than this are not worth a file (JAX's default is 1 s, which
#: leaves the few hundred milliseconds of a warm run's small programs uncached)
MIN_COMPILE_SECS = 0.05

_ACTIVE: dict[str, str | None] = {"dir": None}


def _off(value: str | None) -> bool:
    return value is not None and value.strip().lower() not in ("", "0", "false", "no")


def cache_dir(no_cache: bool = False) -> str | None:
    """The cache folder the rules of the module docstring give, or None when it is off."""
    if no_cache or _off(os.environ.get(ENV_OFF)):
        return None
    if ENV_DIR in os.environ:
        return os.path.expanduser(os.environ[ENV_DIR]) or None
    import platformdirs

    return platformdirs.user_cache_dir("jaxflock", appauthor=False)


def configure(no_cache: bool = False) -> str | None:
    """Point JAX's persistent compilation cache at ``cache_dir()/jit`` (or turn it off) and
    remember the folder for the flock cache; returns the folder (None: off).

    The command line calls it before each command, before JAX is imported: the settings go into
    the environment JAX reads at import (so a sweep's worker processes share them). In a process
    that has imported JAX already (a Python caller of ``jaxflock.cli.main``) JAX's settings are
    the caller's own and stay as they are; only the flock cache follows ``no_cache``.
    """
    path = cache_dir(no_cache)
    if path is not None:
        try:
            os.makedirs(os.path.join(path, "jit"), exist_ok=True)
        except OSError as exc:  # a read-only home, a file in the way: run without it
            sys.stderr.write(f"jaxflock: cannot use the cache folder {path} "
                             f"({exc.strerror or type(exc).__name__}); running without a cache\n")
            path = None
    _ACTIVE["dir"] = path
    if "jax" in sys.modules:
        return path
    if path is None:
        os.environ["JAX_ENABLE_COMPILATION_CACHE"] = "false"
        return None
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(path, "jit"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_SECS))
    return path


@contextlib.contextmanager
def configured(no_cache: bool = False) -> Iterator[str | None]:
    """``configure`` for the length of a ``with`` block (one command); afterwards the flock
    cache is back to its state before (off, for library use)."""
    old = _ACTIVE["dir"]
    try:
        yield configure(no_cache)
    finally:
        _ACTIVE["dir"] = old


def active_dir() -> str | None:
    """The folder ``configure`` chose (None: off, or not configured: library use)."""
    return _ACTIVE["dir"]


@functools.lru_cache(maxsize=64)
def source_digest(*modules: str) -> str:
    """SHA-256 of the source files of these ``jaxflock`` modules (``"flocks"``,
    ``"herding/world"``): a cached result computed by other code is never read back."""
    h = hashlib.sha256()
    root = os.path.dirname(os.path.abspath(__file__))
    for name in modules:
        with open(os.path.join(root, name + ".py"), "rb") as fh:
            h.update(name.encode() + b"\0" + fh.read())
    return h.hexdigest()


def array_key(kind: str, *parts: Any, sources: tuple[str, ...] = ()) -> str | None:
    """A key for a result that is a deterministic function of ``parts`` (numbers, strings,
    arrays, pytrees of them) computed by the code of ``sources`` (module names as for
    ``source_digest``) with this JAX on this device; None when a part is traced (inside
    jit/vmap: nothing to cache) or the cache is off."""
    if active_dir() is None:
        return None
    import platform

    import jax
    import jaxlib
    import numpy as np

    leaves, treedef = jax.tree_util.tree_flatten(list(parts))
    if any(isinstance(a, jax.core.Tracer) for a in leaves):
        return None
    dev = jax.devices()[0]
    h = hashlib.sha256()
    h.update(repr((kind, str(treedef), bool(jax.config.jax_enable_x64), jax.__version__,
                   jaxlib.__version__, dev.platform, dev.device_kind, platform.machine(),
                   source_digest(*sources))).encode())
    for a in leaves:
        if isinstance(a, (str, bool, int, float, type(None))):
            h.update(repr((type(a).__name__, a)).encode())
            continue
        a = np.asarray(a)
        h.update(repr((a.dtype.str, a.shape)).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:32]


def load_arrays(kind: str, key: str) -> dict[str, Any] | None:
    """The arrays ``save_arrays(kind, key, ...)`` stored, or None (cache off, no entry, or an
    unreadable one: the caller recomputes and overwrites it)."""
    folder = active_dir()
    if folder is None:
        return None
    path = os.path.join(folder, kind, key + ".npz")
    try:
        import numpy as np

        with np.load(path, allow_pickle=False) as data:
            return {k: data[k] for k in data.files}
    except (OSError, ValueError, EOFError, KeyError, zipfile.BadZipFile):
        return None


def save_arrays(kind: str, key: str, **arrays: Any) -> None:
    """Store arrays under ``kind/key.npz`` in the cache folder (atomically; a cache that
    cannot be written is skipped, never an error)."""
    folder = active_dir()
    if folder is None:
        return
    import numpy as np

    _store(os.path.join(folder, kind, key + ".npz"),
           lambda fh: np.savez(fh, **{k: np.asarray(v) for k, v in arrays.items()}))


def _store(path: str, write) -> None:
    """``write(file)`` into ``path`` through a temporary file in its folder (atomic); a cache
    that cannot be written is skipped, never an error."""
    d = os.path.dirname(path)
    tmp = None
    try:
        os.makedirs(d, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=d, suffix=".tmp")
        with os.fdopen(fd, "wb") as fh:
            write(fh)
        os.replace(tmp, path)
        tmp = None
    except OSError:
        pass
    finally:
        if tmp is not None:
            with contextlib.suppress(OSError):
                os.remove(tmp)


#: what ``compiled_call`` did in this process: {"hit": n, "miss": n}
EXPORT_STATS: dict[str, int] = {"hit": 0, "miss": 0}


@functools.lru_cache(maxsize=4)
def package_digest(root: str | None = None) -> str:
    """SHA-256 of every source file (path and bytes) of the ``jaxflock`` package (or of the
    folder ``root``): a program traced from other code than this is never read back."""
    h = hashlib.sha256()
    root = root or os.path.dirname(os.path.abspath(__file__))
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = sorted(d for d in dirnames if d != "__pycache__")
        for name in sorted(filenames):
            if name.endswith(".py"):
                path = os.path.join(dirpath, name)
                with open(path, "rb") as fh:
                    h.update(os.path.relpath(path, root).encode() + b"\0" + fh.read())
    return h.hexdigest()


def program_key(name: str, static: str, args: Any) -> str:
    """The key of a traced program: its name, its static configuration (a string), the
    structure, shapes and dtypes (weak types too) of its arguments, x64, JAX and jaxlib, the
    device and the package's source (``package_digest``)."""
    import platform

    import jax
    import jaxlib

    leaves, treedef = jax.tree_util.tree_flatten(args)
    avals = [str(jax.api_util.shaped_abstractify(a)) for a in leaves]
    dev = jax.devices()[0]
    h = hashlib.sha256(repr((name, static, str(treedef), avals,
                             bool(jax.config.jax_enable_x64), jax.__version__,
                             jaxlib.__version__, dev.platform, dev.device_kind,
                             platform.machine(), package_digest())).encode())
    return h.hexdigest()[:32]


def compiled_call(name: str, fn, args: tuple, static: str):
    """``jax.jit(fn)(*args)``, with the compiled program kept in the cache folder
    (``programs/NAME-KEY.bin``, keyed by ``program_key``): a second run loads the executable
    and calls it, with no tracing, lowering or compile-cache lookup of ``fn``. ``static``:
    everything ``fn`` closes over that shapes the program (its static configuration). With the
    cache off, or for a program that cannot be serialised, ``jax.jit(fn)(*args)``. ``fn`` must
    not call back into Python (a host callback is not kept). The file is a pickle of JAX's
    serialised executable and the argument structures, read only from the user's own cache
    folder."""
    import pickle

    import jax

    folder = active_dir()
    if folder is None:
        return jax.jit(fn)(*args)
    from jax.experimental import serialize_executable as se

    path = os.path.join(folder, "programs", f"{name}-{program_key(name, static, args)}.bin")
    try:
        with open(path, "rb") as fh:
            exe = se.deserialize_and_load(*pickle.load(fh),
                                          execution_devices=jax.devices()[:1])
        EXPORT_STATS["hit"] += 1
        return exe(*args)
    except Exception:  # noqa: BLE001  (no file, a truncated or foreign one: compile again)
        pass
    EXPORT_STATS["miss"] += 1
    exe = jax.jit(fn).lower(*args).compile()
    try:
        data = pickle.dumps(se.serialize(exe))
    except Exception:  # noqa: BLE001  (a program XLA cannot serialise: run it as is)
        return exe(*args)
    _store(path, lambda fh: fh.write(data))
    return exe(*args)
