#!/bin/bash
cd /work/wt/st
while pgrep -f queue_a.sh > /dev/null; do sleep 10; done
J=.venv/bin/jaxflock
run() { name=$1; spec=$2; shift 2; s=$(date +%s); echo "$(date -u +%H:%M:%S) start $name" >> /work/runs/st/queue.log
  nice -n 5 $J sweep sweeps/policies/$spec.toml --out /work/runs/st/$name --no-progress "$@" > /work/runs/st/$name.log 2>&1
  echo "$(date -u +%H:%M:%S) done $name rc=$? $(( $(date +%s)-s )) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/st/queue.log; }
run svs_mwaypoint success_vs_start --set config.policy=mwaypoint
run svs_hold success_vs_start --set config.policy=hold
run svs_param success_vs_start --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k1_5m n_5m
run n_param_k1_5m n_5m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k2_5m n_5m --set config.n_pursuers=2
for B in 5 8; do
  for P in hold drive; do for K in 2 3; do
    run ${P}_k${K}_${B}m n16_${B}m --set config.policy=$P --set config.n_pursuers=$K
  done; done
done
run n_mw_k1_8m n_8m
run n_param_k1_8m n_8m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k2_8m n_8m --set config.n_pursuers=2
for B in 5 8; do run n_mw_k3_${B}m n_${B}m --set config.n_pursuers=3; done
