# Two commands do everything on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: install run test test-slow bench clean

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,cluster]"
	touch $(STAMP)

install: $(STAMP)

# The flagship demo: writes its figures and summaries under $(OUT)/.
run: $(STAMP)
	$(VENV)/bin/jaxflock flock --preset dense16 --t 120 --out $(OUT)/flock

# Default suite (slow studies excluded). pytest's exit code 5 (no tests ran) is a failure.
test: $(STAMP)
	$(PY) -m pytest -q; rc=$$?; if [ $$rc -eq 5 ]; then echo "error: no tests were collected" >&2; exit 1; fi; exit $$rc

test-slow: $(STAMP)
	$(PY) -m pytest -q -m slow

bench: $(STAMP)
	$(PY) benchmarks/bench_dynamics.py

clean:
	rm -rf $(OUT) .pytest_cache
