#!/usr/bin/env python
"""Study: Theorem 2 (eq. 20) against the simulated D_p,min of a dpmin sweep.

    python analysis/theorem2_check.py out/theorem2/results.parquet --out DIR [--bootstrap 2000] [--json]

A thin caller: the methods live in ``jaxflock.analysis.theorem2`` and the command line is
``jaxflock analyse theorem2`` (the same options, --json, one error line and exit code 2 on bad
input). Measured results and the commands that gave them: docs/results.md.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "theorem2", *sys.argv[1:]]))
