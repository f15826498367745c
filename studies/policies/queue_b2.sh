#!/bin/bash
# b (n in {2,4,8,32,64}) after the running n_mw_k1_5m (started by queue_b.sh, which was stopped to move c to its own stream)
cd /work/wt/st; . /work/runs/st/lib.sh
while pgrep -f "out /work/runs/st/n_mw_k1_5m " > /dev/null; do sleep 10; done
echo "$(date -u +%H:%M:%S) done n_mw_k1_5m (seen by queue_b2)" >> /work/runs/st/queue.log
run n_param_k1_5m n_5m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k2_5m n_5m --set config.n_pursuers=2
run n_mw_k1_8m n_8m
run n_param_k1_8m n_8m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k2_8m n_8m --set config.n_pursuers=2
run n_mw_k3_5m n_5m --set config.n_pursuers=3
run n_mw_k3_8m n_8m --set config.n_pursuers=3
