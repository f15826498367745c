set -x
export PYTHONPATH=/tmp/b_after_src
PY=/work/wt/b/.venv/bin/python
A=/work/wt/b/after
cd /tmp/b_after_src
$PY -c "import jaxflock; print(jaxflock.__file__)"
$PY -m jaxflock dpmin --preset paper-fig17 --json > $A/dpmin_fig17.json 2> $A/dpmin_fig17.err
$PY -m jaxflock report --quick --no-progress --out /tmp/b_after_report --json > $A/report_quick.json 2> $A/report_quick.err
cp /tmp/b_after_report/report.json $A/report_quick_full.json
$PY -m jaxflock sweep sweeps/dpmin_quick.toml --out /tmp/b_after_out/dpmin_quick --json > $A/sweep_dpmin_quick.json 2> $A/sweep.err
$PY -m jaxflock analyse law /tmp/b_after_out/dpmin_quick/results.parquet --out /tmp/b_after_out/dpmin_quick --json > $A/analyse_law_out.json 2> $A/analyse.err
cp /tmp/b_after_out/dpmin_quick/dpmin_by_n.csv $A/
$PY analysis/dpmin_law.py /tmp/b_after_out/dpmin_quick/results.parquet --model both --json > $A/dpmin_quick_law.json
echo ALLDONE
