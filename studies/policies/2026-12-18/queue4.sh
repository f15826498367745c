#!/bin/bash
. /work/runs/q/lib.sh
while pgrep -f queue3.sh > /dev/null; do sleep 10; done
run old_seed1005 env PYTHONPATH=/work/wt/old /work/main/.venv/bin/python -P -m jaxflock policy eval /work/wt/old/policies/param-fig17 --preset paper-fig16 --n 16 --seeds 1 --seed0 1005 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
run main17_seed1005 $J policy eval policies/param-fig17 --preset paper-fig16 --n 16 --seeds 1 --seed0 1005 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
