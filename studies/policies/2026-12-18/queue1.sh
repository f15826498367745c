#!/bin/bash
. /work/runs/q/lib.sh
while pgrep -f "policy train policies/param-fig16" > /dev/null; do sleep 10; done
cd /work/main
.venv/bin/python - <<'PY' >> /work/runs/q/queue.log 2>&1
import json, numpy as np
a = json.load(open("/work/runs/p8/ship16/policy.json"))["theta"]
b = [float(t) for t in np.load("/work/runs/p8/train3/ckpt.npz")["mean"]]
print("ship16 theta == train3 final mean:", a == b, a)
PY
mkdir -p policies/param-fig16
cp /work/runs/p8/ship16/{policy.json,spec.json,log.csv,fitness.png} policies/param-fig16/
run eval16_fig17 $J policy eval policies/param-fig16 --preset paper-fig17 --n 16 --seeds 8 --seed0 1000 --lo 20 --hi 440 --candidates 8 --tol 5 --json
run n_mlp_k1_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_mlp_k1_5m --no-progress --set config.policy=policies/mlp-fig17 --set sweep.kind=herding-strict
run n_p16_k1_5m $J sweep sweeps/policies/n_5m.toml --out /work/runs/q/n_p16_k1_5m --no-progress --set config.policy=policies/param-fig16 --set sweep.kind=herding-strict
run n_p16_k1_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_p16_k1_8m --no-progress --set config.policy=policies/param-fig16 --set sweep.kind=herding-strict
