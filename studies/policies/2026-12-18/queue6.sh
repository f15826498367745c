#!/bin/bash
. /work/runs/q/lib.sh
while pgrep -f queue1.sh > /dev/null; do sleep 10; done
run n16_mlp_5m $J sweep sweeps/policies/n16_5m.toml --out /work/runs/q/n16_mlp_5m --no-progress --set config.policy=policies/mlp-fig17 --set sweep.kind=herding-strict
run n16_p16_5m $J sweep sweeps/policies/n16_5m.toml --out /work/runs/q/n16_p16_5m --no-progress --set config.policy=policies/param-fig16 --set sweep.kind=herding-strict
run n16_p16_8m $J sweep sweeps/policies/n16_8m.toml --out /work/runs/q/n16_p16_8m --no-progress --set config.policy=policies/param-fig16 --set sweep.kind=herding-strict
