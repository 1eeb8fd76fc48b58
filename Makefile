# Set-up and entry points. `make run` and `make test` are the README's two commands.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup run test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# The CPU build of torch is pinned and installed first: an open-ended torch
	# requirement would pull a multi-GB CUDA build.
	$(BIN)/python -m pip install -q torch==2.13.0
	# Extras: notebooks (executed by the tests) and ray (`explog sweep --executor ray` and its test).
	$(BIN)/python -m pip install -q -e '.[dev,notebooks,ray]'
	touch $(STAMP)

setup: $(STAMP)

run: $(STAMP)
	$(BIN)/explog run --env datasets/environments/env1.json --method PI_m --seed 0 --out runs/env1_PI_m_s0 --overwrite

lint: $(STAMP)
	$(BIN)/ruff check explorer recorder analysis explog tests notebooks
	$(BIN)/ruff format --check explorer recorder analysis explog tests notebooks
	$(BIN)/mypy explorer recorder analysis explog

test: $(STAMP) lint
	$(BIN)/python -m pytest tests

bench: $(STAMP)
	$(BIN)/explog bench

clean:
	rm -rf $(VENV) runs .pytest_cache .mypy_cache .ruff_cache
