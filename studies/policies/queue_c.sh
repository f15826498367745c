#!/bin/bash
# c: k = 2, 3 for hold and drive at n = 16, both bounds (a second stream beside queue_b2)
cd /work/wt/st; . /work/runs/st/lib.sh
for B in 5 8; do for P in hold drive; do for K in 2 3; do
  run ${P}_k${K}_${B}m n16_${B}m --set config.policy=$P --set config.n_pursuers=$K
done; done; done
