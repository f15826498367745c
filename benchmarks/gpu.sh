#!/usr/bin/env bash
# The prepared GPU run (issue 16): one script, at most ~8 minutes, everything under one folder.
#
#   benchmarks/gpu.sh [OUT]            # OUT defaults to gpu-run-<UTC time>
#   benchmarks/gpu.sh --quick [OUT]    # a tiny version of every step (checks the script on a CPU)
#
# Steps (each under its own time limit; a step that fails or times out is recorded and the
# next one runs):
#   1. the device: jax.devices(), device_kind, nvidia-smi (when present)      -> device.txt
#   2. the dynamics benchmark (benchmarks/bench_dynamics.py --quick)          -> dynamics.{log,md}
#   3. the herding benchmark at B = 1024 and B = 8192 (bench_herding.py)      -> herding-B*.log
#   4. the full D_p,min(n) study, sweeps/dpmin_vs_n.toml (240 searches, n = 2..64), timed,
#      with GPU-sized chunks (CHUNK scenarios per task, LANES-wide vmap)     -> dpmin_vs_n/, dpmin.log
#   then summary.md: device, each step's exit status and wall time, the study's law
#   (analysis/dpmin_law.py). Target (issue 16): step 4 under 60 s on an H100-class card.
#
# Needs a CUDA build of JAX in the venv (make install gives the CPU one), e.g.
#   .venv/bin/pip install "jax[cuda12]==$(.venv/bin/python -c 'import jax; print(jax.__version__)')"
# (the CUDA extra that matches the installed JAX version and the machine's driver).
# Environment: PYTHON (default .venv/bin/python), CHUNK (default 256), LANES (default 64).
# One process uses the one GPU, so XLA's default preallocation is kept; set
# XLA_PYTHON_CLIENT_PREALLOCATE=false yourself if another process shares the card.
set -uo pipefail
cd "$(dirname "$0")/.."

QUICK=0
if [ "${1:-}" = "--quick" ]; then QUICK=1; shift; fi
OUT=${1:-gpu-run-$(date -u +%Y%m%dT%H%M%SZ)}
PY=${PYTHON:-.venv/bin/python}
CHUNK=${CHUNK:-256}
LANES=${LANES:-64}
mkdir -p "$OUT"
export JAX_COMPILATION_CACHE_DIR=${JAX_COMPILATION_CACHE_DIR:-$OUT/jit-cache}
SUMMARY="$OUT/summary.md"
T_START=$(date +%s)
: > "$OUT/steps.tsv"

step() {  # step NAME LIMIT_S LOGFILE CMD...: run with a time limit, record rc and seconds
    local name=$1 limit=$2 log=$3; shift 3
    local t0=$(date +%s.%N) cmd="$*"
    cmd=${cmd//$'\n'/ }; cmd=${cmd//$'\t'/ }
    echo "== $name (limit ${limit} s): $cmd" | tee -a "$OUT/run.log"
    timeout --kill-after=10 "$limit" "$@" > "$log" 2>&1
    local rc=$?
    local dt=$(awk -v a="$t0" -v b="$(date +%s.%N)" 'BEGIN { printf "%.1f", b - a }')
    [ $rc -eq 124 ] && echo "   $name: TIMED OUT after ${limit} s" | tee -a "$OUT/run.log"
    echo "   $name: rc $rc, ${dt} s (log: $log)" | tee -a "$OUT/run.log"
    printf '%s\t%s\t%s\t%s\n' "$name" "$rc" "$dt" "$cmd" >> "$OUT/steps.tsv"
    tail -n 3 "$log" | sed 's/^/   | /'
}

# 1. device
step device 30 "$OUT/device.txt" "$PY" -c "import jax; d = jax.devices()[0]; \
print('jax', jax.__version__, 'backend', jax.default_backend()); print('devices', jax.devices()); \
print('device_kind', getattr(d, 'device_kind', '?'))"
if command -v nvidia-smi > /dev/null; then
    nvidia-smi --query-gpu=name,memory.total,driver_version --format=csv >> "$OUT/device.txt" 2>&1
fi
DEVICE=$(grep '^device_kind' "$OUT/device.txt" | cut -d' ' -f2-)
BACKEND=$(grep '^jax' "$OUT/device.txt" | awk '{print $4}')
echo "device: ${DEVICE:-unknown} (backend ${BACKEND:-unknown})"
[ "$BACKEND" = "gpu" ] || [ "$BACKEND" = "cuda" ] || [ $QUICK -eq 1 ] || \
    echo "warning: JAX's backend is '${BACKEND:-unknown}', not a GPU: the numbers are not GPU numbers" | tee -a "$OUT/run.log"

# 2. dynamics, 3. herding, 4. the study
if [ $QUICK -eq 1 ]; then
    step dynamics 300 "$OUT/dynamics.log" "$PY" benchmarks/bench_dynamics.py --quick --md "$OUT/dynamics.md"
    step herding-B64 300 "$OUT/herding-B64.log" "$PY" benchmarks/bench_herding.py --batch 64 --steps 200 --repeats 1
    SPEC="$OUT/dpmin_tiny.toml"
    sed -e 's/^repeats = .*/repeats = 1/' -e 's/^buckets = .*/buckets = [8]/' \
        -e 's/^n = .*/n = [3, 5, 8]/' -e 's/^candidates = .*/candidates = 4/' \
        -e 's/^tol = .*/tol = 100.0/' -e 's/^name = .*/name = "dpmin_tiny"/' \
        sweeps/dpmin_vs_n.toml > "$SPEC"
    STUDY_LIMIT=420
    CHUNK=4; LANES=4
else
    # limits: 30 + 75 + 45 + 45 + 240 + 30 = 465 s, under 8 minutes in all
    step dynamics 75 "$OUT/dynamics.log" "$PY" benchmarks/bench_dynamics.py --quick --md "$OUT/dynamics.md"
    step herding-B1024 45 "$OUT/herding-B1024.log" "$PY" benchmarks/bench_herding.py --batch 1024
    step herding-B8192 45 "$OUT/herding-B8192.log" "$PY" benchmarks/bench_herding.py --batch 8192
    SPEC=sweeps/dpmin_vs_n.toml
    STUDY_LIMIT=240
fi
step dpmin_vs_n "$STUDY_LIMIT" "$OUT/dpmin.log" "$PY" -m jaxflock sweep "$SPEC" --out "$OUT/dpmin_vs_n" \
    --chunk-size "$CHUNK" --set "sweep.lanes=$LANES" --no-progress --json
if [ -f "$OUT/dpmin_vs_n/results.parquet" ]; then
    step law 30 "$OUT/law.txt" "$PY" analysis/dpmin_law.py "$OUT/dpmin_vs_n/results.parquet" --model both --bootstrap 200
fi

{
    echo "# GPU run $(date -u +%Y-%m-%dT%H:%MZ)"
    echo
    echo "device: ${DEVICE:-unknown} (JAX backend ${BACKEND:-unknown}); git $(git rev-parse --short HEAD 2>/dev/null || echo '?')"
    [ $QUICK -eq 1 ] && echo "(--quick: tiny steps, not the study)"
    echo
    echo "| step | rc | wall s | command |"
    echo "|---|---|---|---|"
    while IFS=$'\t' read -r name rc dt cmd; do echo "| $name | $rc | $dt | \`$cmd\` |"; done < "$OUT/steps.tsv"
    echo
    echo "herding / bare throughput:"
    grep -h "throughput ratio" "$OUT"/herding-B*.log 2>/dev/null | sed 's/^/    /'
    echo "D_p,min study: $(tail -n 1 "$OUT/dpmin.log" 2>/dev/null)"
    echo "total: $(( $(date +%s) - T_START )) s"
} > "$SUMMARY"
cat "$SUMMARY"
FAILED=$(awk -F'\t' '$2 != 0' "$OUT/steps.tsv" | wc -l)
[ "$FAILED" -eq 0 ] || { echo "gpu.sh: $FAILED step(s) failed (see $OUT/run.log)" >&2; exit 1; }
