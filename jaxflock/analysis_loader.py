"""Load the scripts of the source tree's ``analysis/`` folder as modules (it is not a package).

One loader for ``jaxflock report`` and for the analysis scripts' imports of each other: a module
is executed once and cached in ``sys.modules`` as ``jaxflock_analysis_<name>``.
"""
from __future__ import annotations

import importlib.util
import os
import sys

__all__ = ["ANALYSIS_DIR", "load_analysis"]

#: analysis/ of the source checkout this package was installed from (editable install).
ANALYSIS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "analysis")


def load_analysis(name: str, folder: str | None = None):
    """The module ``<folder>/<name>.py`` (default ``ANALYSIS_DIR``); FileNotFoundError if absent."""
    key = f"jaxflock_analysis_{name}"
    if key in sys.modules:
        return sys.modules[key]
    path = os.path.join(folder or ANALYSIS_DIR, f"{name}.py")
    if not os.path.isfile(path):
        raise FileNotFoundError(2, "No such file", path)
    spec = importlib.util.spec_from_file_location(key, path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[key] = mod
    try:
        spec.loader.exec_module(mod)
    except BaseException:
        sys.modules.pop(key, None)
        raise
    return mod
