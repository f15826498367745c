set -x
export PYTHONPATH=/tmp/b_base
PY=/work/wt/b/.venv/bin/python
B=/work/wt/b/before
cd /tmp/b_base
$PY -m jaxflock dpmin --preset paper-fig17 --json > $B/dpmin_fig17.json 2> $B/dpmin_fig17.err
$PY -m jaxflock report --quick --no-progress --out /tmp/b_before_report --json > $B/report_quick.json 2> $B/report_quick.err
cp /tmp/b_before_report/report.json $B/report_quick_full.json
$PY -m jaxflock sweep sweeps/dpmin_quick.toml --out /tmp/b_before_out/dpmin_quick --json > $B/sweep_dpmin_quick.json 2> $B/sweep.err
$PY -m jaxflock.sweep.plots /tmp/b_before_out/dpmin_quick > $B/plots_dpmin_quick.json
$PY analysis/dpmin_law.py /tmp/b_before_out/dpmin_quick/results.parquet --model both --json > $B/dpmin_quick_law.json
echo ALLDONE
