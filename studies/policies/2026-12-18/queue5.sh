#!/bin/bash
. /work/runs/q/lib.sh
run n_mw_k1_8m $J sweep sweeps/policies/n_8m.toml --out /work/runs/q/n_mw_k1_8m --no-progress
