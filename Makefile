# Every target does its own set-up: a fresh clone needs only `make reproduce` or `make test`.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: setup reproduce test bench clean-cache

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

reproduce: $(STAMP)
	$(PY) -m baselines.reproduce_paper

# the kernels first, once each, two processes side by side (tests/compile_kernels.py says why)
test: $(STAMP)
	$(PY) tests/compile_kernels.py
	$(PY) -m pytest -q -n 2 --dist loadfile

bench: $(STAMP)
	$(PY) -m baselines.bench_model
	$(PY) -m baselines.bench_env

# numba's cache does not notice edits in a called kernel of another module.
clean-cache:
	find cpmmc_gym -name '*.nbi' -delete -o -name '*.nbc' -delete
