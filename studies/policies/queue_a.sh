#!/bin/bash
# priority a: n = 16, both bounds, seeds 1000-1007
cd /work/wt/st
J=.venv/bin/jaxflock
run() { name=$1; spec=$2; shift 2; s=$(date +%s); echo "$(date -u +%H:%M:%S) start $name" >> /work/runs/st/queue.log
  nice -n 5 $J sweep sweeps/policies/$spec.toml --out /work/runs/st/$name --no-progress "$@" > /work/runs/st/$name.log 2>&1
  echo "$(date -u +%H:%M:%S) done $name rc=$? $(( $(date +%s)-s )) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/st/queue.log; }
for B in 5 8; do
  run mw_k1_${B}m n16_${B}m
  run param_k1_${B}m n16_${B}m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
done
for B in 5 8; do
  run mw_k2_${B}m n16_${B}m --set config.n_pursuers=2
  run mw_k3_${B}m n16_${B}m --set config.n_pursuers=3
done
for B in 5 8; do
  run hold_k1_${B}m n16_${B}m --set config.policy=hold
  run drive_k1_${B}m n16_${B}m --set config.policy=drive
done
