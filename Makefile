# encircle: `make reproduce` (the paper's figures and report), `make test`, `make docs`.
# Each target does its own set-up: a virtual environment in .venv with the package, its
# dependencies, and the compiled engine kernels cached on disk.

PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
OUT    ?= out

.PHONY: setup reproduce test bench docs clean

setup: $(VENV)/.ready

$(VENV)/.ready: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -e ".[test,explore]"
	@# the package's bytecode, as a regular (non-editable) install writes it: where
	@# PYTHONDONTWRITEBYTECODE is set, every process would otherwise compile the sources
	@# again (0.17 s of each command's start here)
	$(PY) -m compileall -q src
	$(PY) -m encircle.warmup
	touch $@

reproduce: setup
	$(VENV)/bin/encircle reproduce --out $(OUT)

test: setup
	$(VENV)/bin/pytest

# the documentation site -> $(OUT)/docs/index.html; warnings are errors. Always a fresh
# build (-E): the parameter and metric tables come from the code, which Sphinx does not
# watch, so an incremental build kept them stale after a code change
docs: setup
	$(PY) -m pip install -q -e ".[docs]"
	$(PY) -m sphinx -E -W --keep-going -q -b html docs $(OUT)/docs

bench: setup
	$(PY) -m compileall -q src
	$(PY) benchmarks/bench_compile.py
	$(PY) benchmarks/bench_engine.py
	$(PY) benchmarks/bench_sweep.py
	$(PY) benchmarks/bench_scale.py
	$(PY) benchmarks/bench_tune.py
	$(PY) benchmarks/bench_explore.py

# also drops the compiled kernel caches (never needed for correctness: they are keyed by a
# fingerprint of every numeric source, see engine/cache.py)
clean:
	rm -rf $(OUT) .pytest_cache .hypothesis $(VENV)/.ready docs/api
	find src -name __pycache__ -type d -prune -exec rm -rf {} +
