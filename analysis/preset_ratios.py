#!/usr/bin/env python
"""Study: What sets the Figs. 16-18 herding-distance ratios: the presets herded on several neighbour graphs.

    python analysis/preset_ratios.py [--graphs undirected sknn:3] [--seeds 0 1 2] [--out F.json] [--plot F.png] [--json]

A thin caller: the methods live in ``jaxflock.analysis.ratios`` and the command line is
``jaxflock analyse ratios`` (the same options, --json, one error line and exit code 2 on bad
input). Measured results and the commands that gave them: docs/results.md.
"""
import sys

from jaxflock.cli import main

if __name__ == "__main__":
    sys.exit(main(["analyse", "ratios", *sys.argv[1:]]))
