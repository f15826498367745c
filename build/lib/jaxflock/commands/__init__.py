"""Subcommands of the ``jaxflock`` CLI: one module each, with ``register(subparsers, parents)``."""
