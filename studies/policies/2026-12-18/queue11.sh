#!/bin/bash
. /work/runs/q/lib.sh
run n_mw_k3_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_mw_k3_5m --no-progress --set config.n_pursuers=3
run n_mw_k2_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_mw_k2_8m --no-progress --set config.n_pursuers=2
run n_mw_k3_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_mw_k3_8m --no-progress --set config.n_pursuers=3
run n_hold_k2_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_hold_k2_8m --no-progress --set config.policy=hold --set config.n_pursuers=2
run n_drive_k2_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_drive_k2_8m --no-progress --set config.policy=drive --set config.n_pursuers=2
