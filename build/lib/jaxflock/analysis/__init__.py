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
from jaxflock.analysis.common import AnalysisError
from jaxflock.analysis import common, law, ratios, region, remark1, theorem2

__all__ = ["AnalysisError", "common", "law", "ratios", "region", "remark1", "theorem2"]
