"""The one container mechanism of jaxflock: frozen dataclasses registered as pytrees.

Fields are traced (pytree leaves) unless declared with ``static_field()``, in which case they
are part of the treedef (hashable, compile-time constants). Update with ``.replace(...)``.
Modelled on jax-md's ``jax_md/dataclasses.py``.
"""
from __future__ import annotations

import dataclasses
from typing import Any

import jax

__all__ = ["dataclass", "static_field", "field"]


def static_field(**kwargs: Any) -> Any:
    """A dataclass field that is static (part of the treedef, not a leaf)."""
    metadata = dict(kwargs.pop("metadata", {}) or {})
    metadata["static"] = True
    return dataclasses.field(metadata=metadata, **kwargs)


field = dataclasses.field


def dataclass(cls: type | None = None, /, **kwargs: Any):
    """Frozen dataclass registered with ``jax.tree_util.register_dataclass``."""

    def wrap(c: type) -> type:
        dc = dataclasses.dataclass(frozen=True, **kwargs)(c)
        fields = dataclasses.fields(dc)
        meta = [f.name for f in fields if f.metadata.get("static", False)]
        data = [f.name for f in fields if not f.metadata.get("static", False)]
        jax.tree_util.register_dataclass(dc, data_fields=data, meta_fields=meta)
        if not hasattr(dc, "replace"):
            dc.replace = lambda self, **changes: dataclasses.replace(self, **changes)
        return dc

    return wrap if cls is None else wrap(cls)
