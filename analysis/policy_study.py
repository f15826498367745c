#!/usr/bin/env python
"""Study: D_p,min per pursuer policy and pursuer count k.

    python analysis/policy_study.py DIR [DIR ...] --out OUT [--bootstrap 2000] [--json]

DIR: dpmin sweep folders of sweeps/policies/ (one per policy and k), or one policy_study.csv
written by --out. A thin caller: the methods live in ``jaxflock.analysis.policies`` and the
command line is ``jaxflock analyse policies``. Measured results: docs/results.md 7b-8.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "policies", *sys.argv[1:]]))
