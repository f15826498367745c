#!/bin/bash
. /work/runs/q/lib.sh
run n_hold_k1_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_hold_k1_5m --no-progress --set config.policy=hold
run n_drive_k1_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_drive_k1_5m --no-progress --set config.policy=drive
run n_hold_k1_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_hold_k1_8m --no-progress --set config.policy=hold
run n_drive_k1_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_drive_k1_8m --no-progress --set config.policy=drive
