"""Strict numerics for the whole suite: float64 available, implicit rank promotion an error.

Tests that check float32 behaviour pass float32 arrays explicitly. A compilation cache private
to this test run (a fresh temporary folder, inherited by the CLI subprocesses the tests start)
lets those subprocesses reuse each other's compiled programs; nothing outlives the run.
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
os.environ.setdefault("JAX_PERSISTENT_CACHE_MIN_COMPILE_TIME_SECS", "0.3")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
