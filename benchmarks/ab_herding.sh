#!/bin/bash
# Same-run A/B of bench_herding.py on two source trees (e.g. main's and a branch's), alternating
# subprocesses so that a shared machine's load falls on both alike:
#   benchmarks/ab_herding.sh /work/main /work/wt/me 2 --batch 256 --steps 400 --repeats 5
# args: TREE_A TREE_B ROUNDS [bench_herding.py args]. The bench script itself is this tree's;
# PYTHONPATH selects the jaxflock package that it imports (printed before each run).
set -u
A=$1; B=$2; R=$3; shift 3
PY=${PY:-python}
BENCH=$(cd "$(dirname "$0")" && pwd)/bench_herding.py
for i in $(seq "$R"); do
  for T in "$A" "$B"; do
    echo "=== $T round $i $(date -u +%T) load: $(cut -d' ' -f1-3 /proc/loadavg)"
    (cd /tmp && PYTHONPATH=$T "$PY" -c "import jaxflock; print(jaxflock.__file__)" &&
     PYTHONPATH=$T "$PY" "$BENCH" "$@")
  done
done
