#!/bin/bash
# after queue_c: the 8 m n-study items in reverse order of queue_b2 (a folder another run holds
# is refused at once by the sweep's lock; a finished one resumes as a no-op)
cd /work/wt/st; . /work/runs/st/lib.sh
while pgrep -f queue_c.sh > /dev/null; do sleep 10; done
run n_mw_k2_8m n_8m --set config.n_pursuers=2
run n_param_k1_8m n_8m --set config.policy=policies/param-fig17 --set sweep.kind=herding-strict
run n_mw_k1_8m n_8m
run n_mw_k3_8m n_8m --set config.n_pursuers=3
run n_mw_k3_5m n_5m --set config.n_pursuers=3
