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
# 2 cores; rerunning resumes it) with its plot and table. Everything lands under $(OUT)/.
run: $(STAMP)
	$(VENV)/bin/jaxflock simulate --preset paper-fig17 --out $(OUT)/fig17
	$(VENV)/bin/jaxflock sweep sweeps/dpmin_quick.toml --out $(OUT)/dpmin_quick
	$(VENV)/bin/jaxflock analyse law $(OUT)/dpmin_quick/results.parquet --out $(OUT)/dpmin_quick
	@echo "figures: $(OUT)/fig17/ and $(OUT)/dpmin_quick/"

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
