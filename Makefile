# upfc-hil: every target bootstraps .venv from pyproject.toml when it is missing or stale.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Compiled numba kernels are cached inside the checkout (git-ignored) and survive between runs.
export NUMBA_CACHE_DIR := $(CURDIR)/.numba_cache

.PHONY: venv test lint demo bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	$(BIN)/rerun analytics disable >/dev/null 2>&1 || true
	touch $(STAMP)

venv: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check .

test: lint
	$(BIN)/python -m pytest

demo: $(STAMP)
	$(BIN)/upfc-hil run --scenario I-A --duration 20 --out runs/demo

bench: $(STAMP)
	$(BIN)/upfc-hil bench --hil 60 --out runs/bench/bench.json

clean:
	rm -rf $(VENV) .numba_cache runs .pytest_cache
