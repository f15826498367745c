"""Batched scenario sweeps: TOML specs (``spec``), the kinds (``registry``, ``kinds``,
``herding_kind``), the compiled chunks (``batch``), task scheduling and resume (``engine``,
``store``), the D_p,min search of Section VI (``dpmin``) and Dask scale-out (``cluster``).
See docs/sweeps.md."""
from jaxflock.sweep.registry import KINDS, DEFAULT_KIND, get_kind
from jaxflock.sweep.spec import SweepSpec, SpecError, load_spec, parse_spec, scenario_table
from jaxflock.sweep.batch import TRACE_COUNT, evaluate
from jaxflock.sweep.dpmin import dpmin_search, theorem2
from jaxflock.sweep.engine import run_sweep

__all__ = ["SweepSpec", "SpecError", "load_spec", "parse_spec", "scenario_table", "KINDS",
           "DEFAULT_KIND", "get_kind", "run_sweep", "evaluate", "TRACE_COUNT", "dpmin_search",
           "theorem2"]
