#!/usr/bin/env python
"""Study: The D_p,min(n) law of Section VIII / Remark 1, fitted to a dpmin sweep's results.

    python analysis/dpmin_law.py out/dpmin_quick/results.parquet --model both --json \
        [--bootstrap 1000] [--plot law.png] [--out DIR]

A thin caller: the methods live in ``jaxflock.analysis.law`` and the command line is
``jaxflock analyse law`` (the same options, --json, one error line and exit code 2 on bad
input). Measured results and the commands that gave them: docs/results.md.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "law", *sys.argv[1:]]))
