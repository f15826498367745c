"""Comparing a summary with one recorded by an earlier build (the "main recorded" fixtures).

The recordings were made bit for bit, and on the machine that made them the code still
reproduces them bit for bit. On another machine it need not: XLA compiles for the host CPU, and
the same commit with the same jax (0.10.2) gave last-ulp different float64 summaries on the
machine of 2026-12-18 (e.g. final_lateral_m 18.033157211055805 against the recorded
18.0331572110558; docs/sweeps.md, "Across machines"). So a recorded float matches when it is equal
or within ``RTOL`` (relative, and ``ATOL`` absolute near zero): far below any change a
refactor that alters the arithmetic's meaning would make, far above a last-ulp rounding.
NaN matches NaN; a sign of zero is not compared.
"""
import math

RTOL = 1e-9
ATOL = 1e-9


def same(got, want) -> bool:
    """``got`` matches the recorded ``want`` (numbers as above; anything else: ==)."""
    if not all(isinstance(v, (int, float)) for v in (got, want)) or isinstance(got, bool):
        return got == want
    got, want = float(got), float(want)
    if math.isnan(got) or math.isnan(want):
        return math.isnan(got) and math.isnan(want)
    return got == want or abs(got - want) <= ATOL + RTOL * abs(want)
