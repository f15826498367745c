"""The error a user's bad input raises (imports nothing, so the command line can catch it before
JAX is loaded)."""

__all__ = ["ParameterError"]


class ParameterError(ValueError):
    """An invalid or inconsistent user-supplied parameter (the CLI exits 2 on it)."""
