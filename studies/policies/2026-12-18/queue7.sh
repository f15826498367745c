#!/bin/bash
. /work/runs/q/lib.sh
while pgrep -f queue4.sh > /dev/null; do sleep 10; done
run evalmlp_fig16b $J policy eval policies/mlp-fig17 --preset paper-fig16 --n 16 --seeds 8 --seed0 1000 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
run old_8seeds env PYTHONPATH=/work/wt/old /work/main/.venv/bin/python -P -m jaxflock policy eval /work/wt/old/policies/param-fig17 --preset paper-fig16 --n 16 --seeds 8 --seed0 1000 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
