"""Batched scenario sweeps: TOML specs, the chunked jit(vmap) engine, resumable Parquet results,
the D_p,min search (Section VI) and Dask scale-out. See docs/sweeps.md."""
from jaxflock.sweep.spec import SweepSpec, SpecError, load_spec, parse_spec, scenario_table
from jaxflock.sweep.engine import KINDS, run_sweep, evaluate, TRACE_COUNT
from jaxflock.sweep.dpmin import dpmin_search, theorem2

__all__ = ["SweepSpec", "SpecError", "load_spec", "parse_spec", "scenario_table", "KINDS",
           "run_sweep", "evaluate", "TRACE_COUNT", "dpmin_search", "theorem2"]
