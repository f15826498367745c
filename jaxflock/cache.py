"""The on-disk cache of the command line: compiled XLA programs and relaxed initial flocks.

A herding run spends most of its first seconds compiling; the second identical run reads the
compiled program back (JAX's persistent compilation cache) and the relaxed start flock (an
``.npz`` keyed on everything it depends on, ``jaxflock.flocks.relaxed``) instead.

Where it lives (first that applies):

- ``--no-cache`` on the command line, or ``JAXFLOCK_NO_CACHE=1``: no cache at all;
- ``JAXFLOCK_CACHE_DIR=DIR``: DIR (``JAXFLOCK_CACHE_DIR=`` , empty, also turns it off);
- otherwise the user cache folder, ``platformdirs.user_cache_dir("jaxflock")``
  (``~/.cache/jaxflock`` on Linux, ``~/Library/Caches/jaxflock`` on macOS).

Inside: ``jit/`` (XLA executables: one file per compiled program and static configuration,
about 1 MB for a herding program and a few kB for each small one) and ``flocks/`` (a few kB per
relaxed flock). Nothing is evicted: the folder grows by one set of files per new configuration
(tens of MB after many different sweeps) and deleting it is always safe. A
``JAX_COMPILATION_CACHE_DIR`` set in the environment keeps JAX's own choice for ``jit/``.
"""
from __future__ import annotations

import os
import sys

__all__ = ["ENV_DIR", "ENV_OFF", "cache_dir", "configure", "active_dir"]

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
    _ACTIVE["dir"] = path
    if "jax" in sys.modules:
        return path
    if path is None:
        os.environ["JAX_ENABLE_COMPILATION_CACHE"] = "false"
        return None
    os.environ.setdefault("JAX_COMPILATION_CACHE_DIR", os.path.join(path, "jit"))
    os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", str(MIN_COMPILE_SECS))
    return path


def active_dir() -> str | None:
    """The folder ``configure`` chose (None: off, or not configured: library use)."""
    return _ACTIVE["dir"]
