# pfem-dolfinx: `make demo` and `make test` do their own set-up (a .venv with Python >= 3.12).
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
MPIEXEC := $(VENV)/bin/mpiexec
PYTHON ?= $(shell .ci/find-python)
# One JIT cache per checkout: parallel jobs sharing ~/.cache/fenics could race.
export XDG_CACHE_HOME ?= $(CURDIR)/.venv/cache
export OMP_NUM_THREADS ?= 1
PYTEST_FLAGS := -p no:cacheprovider -q

.PHONY: venv demo test test-serial test-mpi bench bench-quick clean

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	@test -n "$(PYTHON)" || { .ci/find-python; exit 1; }
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e .[test]
	@touch $@

demo: venv
	$(MPIEXEC) -n 2 $(PY) demos/forging.py --out results/forging

test: test-serial test-mpi

test-serial: venv
	timeout 900 $(PY) -m pytest $(PYTEST_FLAGS) tests

# Every rank runs pytest; ranks other than 0 print to /dev/null (the exit code still counts).
test-mpi: venv
	timeout 900 $(MPIEXEC) -n 2 bash -c '\
	  if [ "$${PMI_RANK:-0}" = 0 ]; then exec $(PY) -m pytest $(PYTEST_FLAGS) --with-mpi tests; \
	  else exec $(PY) -m pytest $(PYTEST_FLAGS) --with-mpi tests >/dev/null 2>&1; fi'

bench: venv
	$(PY) benchmarks/run_all.py

bench-quick: venv
	$(PY) benchmarks/run_all.py --quick

clean:
	rm -rf $(VENV) results build *.egg-info
