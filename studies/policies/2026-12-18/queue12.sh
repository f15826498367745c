#!/bin/bash
. /work/runs/q/lib.sh
for P in hold drive; do for K in 2 3; do
run n_${P}_k${K}_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_${P}_k${K}_5m --no-progress --set config.policy=$P --set config.n_pursuers=$K
done; done
run n_hold_k3_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_hold_k3_8m --no-progress --set config.policy=hold --set config.n_pursuers=3
run n_drive_k3_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_drive_k3_8m --no-progress --set config.policy=drive --set config.n_pursuers=3
