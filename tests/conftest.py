"""Strict numerics for the whole suite: float64 available, implicit rank promotion an error.

Tests that check float32 behaviour pass float32 arrays explicitly.
"""
import os

os.environ.setdefault("XLA_FLAGS", "--xla_force_host_platform_device_count=2")

import jax  # noqa: E402

jax.config.update("jax_enable_x64", True)
jax.config.update("jax_numpy_rank_promotion", "raise")
