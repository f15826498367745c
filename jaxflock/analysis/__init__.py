"""The analyses that turn sweep results into laws and checks (importable library code).

- ``law``: the D_p,min(n) law (hinge and the paper's max(c0, k n)) with bootstrap intervals;
  the per-size table.
- ``theorem2``: eq. (20) against the simulated D_p,min, the CG-lag factor L.
- ``remark1``: Remark 1 (elasticity of D_p,min in n below and above n*) and its mechanism.
- ``ratios``: the Figs. 16-18 herding-distance ratios on several neighbour graphs (a study that
  runs its own herding).
- ``region``: the success region of a simulate-mode sweep over two parameters.

Every bad input is one ``AnalysisError`` (a ``ParameterError``: the CLI exits 2 on it). The
command line is ``jaxflock analyse law|theorem2|remark1|ratios|region``; the scripts in the
repository's ``analysis/`` folder are thin studies over these modules.
"""
import importlib
from typing import Any

from jaxflock.analysis.common import AnalysisError

__all__ = ["AnalysisError", "common", "law", "ratios", "region", "remark1", "theorem2"]


def __getattr__(name: str) -> Any:
    # the submodules load on first use: ``ratios`` runs herding, so it would bring in JAX
    if name in __all__:
        return importlib.import_module(f"{__name__}.{name}")
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
