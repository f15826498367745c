#!/usr/bin/env python
"""Study: Remark 1: D_p,min independent of n for small flocks, proportional for large ones.

    python analysis/remark1.py out/dpmin_quick/results.parquet [--split auto|paper|N] [--plot F.png] [--json]

A thin caller: the methods live in ``jaxflock.analysis.remark1`` and the command line is
``jaxflock analyse remark1`` (the same options, --json, one error line and exit code 2 on bad
input). Measured results and the commands that gave them: docs/results.md.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "remark1", *sys.argv[1:]]))
