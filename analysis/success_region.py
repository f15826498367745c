#!/usr/bin/env python
"""Study: The herding success region over two swept parameters (default k_p x R_agg).

    python analysis/success_region.py out/kp_ragg/results.parquet [--x k_p] [--y R_agg] [--plot F.png] [--json]

A thin caller: the methods live in ``jaxflock.analysis.region`` and the command line is
``jaxflock analyse region`` (the same options, --json, one error line and exit code 2 on bad
input). Measured results and the commands that gave them: docs/results.md.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "region", *sys.argv[1:]]))
