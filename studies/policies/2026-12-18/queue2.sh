#!/bin/bash
. /work/runs/q/lib.sh
while pgrep -f "policy eval /work/runs/p8/t3mean" > /dev/null; do sleep 10; done
run train_mlp $J policy train policies/mlp-fig17/spec.toml --out /work/runs/q/mlp --json
run val_mlp .venv/bin/python /work/runs/p8/val.py paper-fig17 16 250 95,110,125,150,180 mlp zero=zero final=/work/runs/q/mlp/policy.json
run eval16_fig16_seed1005 $J policy eval policies/param-fig16 --preset paper-fig16 --n 16 --seeds 1 --seed0 1005 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
run evalmlp_fig17 $J policy eval policies/mlp-fig17 --preset paper-fig17 --n 16 --seeds 8 --seed0 1000 --lo 20 --hi 440 --candidates 8 --tol 5 --json
run beh_fig17 $J analyse behaviour mwaypoint policies/param-fig17 policies/param-fig16 policies/mlp-fig17 --preset paper-fig17 --start 190 --seeds 4 --seed0 1000 --out docs/records/policies/behaviour/fig17_190m --json
run evalmlp_fig16 $J policy eval policies/mlp-fig17 --preset paper-fig16 --n 16 --seeds 8 --seed0 1000 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
run beh_fig16 $J analyse behaviour mwaypoint policies/param-fig17 policies/param-fig16 policies/mlp-fig17 --preset paper-fig16 --start 800 --seeds 2 --seed0 1000 --out docs/records/policies/behaviour/fig16_800m --json
run eval_t3_seed1005 $J policy eval /work/runs/p8/t3mean --preset paper-fig16 --n 16 --seeds 1 --seed0 1005 --lo 40 --hi 1440 --candidates 8 --tol 5 --json
