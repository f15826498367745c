# Two commands do everything on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: install run report test test-slow test-cluster bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,cluster]"
	touch $(STAMP)

install: $(STAMP)

# The flagship demo: the Fig. 17 herding run, then a quick D_p,min(n) study (a few minutes on
# 2 cores; rerunning resumes it) with its plot and table. Everything lands under $(OUT)/; each
# command's full result is in $(OUT)/*.json. It ends with three lines: what it did, the
# headline numbers, where the figures are.
RUN_SUMMARY = import json, sys; o = sys.argv[1]; f = json.load(open(o + "/fig17.json")); \
  law = json.load(open(o + "/law.json")); n, d = law["sizes"], law["median_dpmin_m"]; \
  birds, start, hd, seeds = f["n"], f["start_distance_m"], f["herding_distance_m"], law["rows"] // len(n); \
  x64 = json.load(open(o + "/dpmin_quick/manifest.json"))["x64"]; prec = "float64" if x64 else "float32"; \
  print(f"make run: herded the Fig. 17 flock ({birds} birds from {start:.0f} m, {prec}) and " \
        f"searched D_p,min for {len(n)} flock sizes x {seeds} seeds"); \
  print(f"Fig. 17 herding distance {hd:.1f} m (paper: about 270 m); median D_p,min {d[0]:.0f} m " \
        f"at n = {n[0]:.0f} to {d[-1]:.0f} m at n = {n[-1]:.0f} (paper: max(150 m, 17 n))"); \
  print(f"figures: {o}/fig17/fig.png, {o}/dpmin_quick/dpmin_law.png (table: {o}/dpmin_quick/dpmin_by_n.md)")

run: $(STAMP)
	@mkdir -p $(OUT)
	$(VENV)/bin/jaxflock simulate --preset paper-fig17 --out $(OUT)/fig17 --json > $(OUT)/fig17.json
	$(VENV)/bin/jaxflock sweep sweeps/dpmin_quick.toml --out $(OUT)/dpmin_quick --json > $(OUT)/dpmin_quick.json
	$(VENV)/bin/jaxflock analyse law $(OUT)/dpmin_quick/results.parquet --out $(OUT)/dpmin_quick --json > $(OUT)/law.json
	@$(PY) -c '$(RUN_SUMMARY)' $(OUT)

# A full paper-reproduction page (<= 15 min on 2 cores): $(OUT)/report/index.*
report: $(STAMP)
	$(VENV)/bin/jaxflock report --out $(OUT)/report

# Default suite (slow studies excluded), on two worker processes (pytest-xdist; tests of one
# file share a worker, so module fixtures are built once). JOBS=1 runs it in one process.
# pytest's exit code 5 (no tests ran) is a failure.
JOBS ?= 2
test: $(STAMP)
	$(PY) -m pytest -q -n $(JOBS) --dist loadfile; rc=$$?; if [ $$rc -eq 5 ]; then echo "error: no tests were collected" >&2; exit 1; fi; exit $$rc

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow -n $(JOBS) --dist loadfile

# A real single-node Slurm cluster (munged, slurmctld, slurmd started and stopped by the test;
# slurm-wlm and munge installed with apt-get when missing, as root): sweeps through
# --scheduler slurm:2, a worker cancelled mid-sweep (tests/test_cluster_slurm.py). Where Slurm
# cannot be installed the tests are skipped with the reason on one line (exit 0).
test-cluster: $(STAMP)
	$(PY) -m pytest -q -m cluster tests/test_cluster_slurm.py; rc=$$?; if [ $$rc -eq 5 ]; then echo "error: no cluster tests were collected" >&2; exit 1; fi; exit $$rc

bench: $(STAMP)
	$(PY) benchmarks/bench_dynamics.py --md benchmarks/out/dynamics.md
	$(PY) benchmarks/bench_herding.py
	$(PY) benchmarks/bench_sweep.py
	$(PY) benchmarks/bench_identify.py

clean:
	rm -rf $(OUT) .pytest_cache
