"""Strict numerics for the whole suite: float64 available, implicit rank promotion an error.

Tests that check float32 behaviour pass float32 arrays explicitly. A cache private to this test
run (a fresh temporary folder, inherited by the CLI subprocesses the tests start: compiled
programs and relaxed flocks) lets those subprocesses reuse each other's work; nothing outlives
the run and nothing is written to the user's cache folder.
"""
import atexit
import os
import shutil
import tempfile

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")
if "JAX_COMPILATION_CACHE_DIR" not in os.environ:
    _cache = tempfile.mkdtemp(prefix="jaxflock-test-jit-")
    os.environ["JAX_COMPILATION_CACHE_DIR"] = _cache
    atexit.register(shutil.rmtree, _cache, ignore_errors=True)
if "JAXFLOCK_CACHE_DIR" not in os.environ and "JAXFLOCK_NO_CACHE" not in os.environ:
    _data = tempfile.mkdtemp(prefix="jaxflock-test-cache-")
    os.environ["JAXFLOCK_CACHE_DIR"] = _data
    atexit.register(shutil.rmtree, _data, ignore_errors=True)
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
