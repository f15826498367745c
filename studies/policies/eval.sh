#!/bin/bash
cd /work/wt/st
for P in 17 16; do
  if [ $P = 17 ]; then A="--lo 20 --hi 440"; else A="--lo 40 --hi 1440"; fi
  s=$(date +%s)
  nice -n 5 .venv/bin/jaxflock policy eval policies/param-fig17 --preset paper-fig$P --n 16 --seeds 8 --seed0 1000 $A --candidates 8 --tol 5 --json > /work/runs/st/eval_fig$P.json 2> /work/runs/st/eval_fig$P.err
  echo "$(date -u +%H:%M:%S) eval fig$P rc=$? $(( $(date +%s)-s )) s load $(cut -d' ' -f1 /proc/loadavg)" >> /work/runs/st/queue.log
done
