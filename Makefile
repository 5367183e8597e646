# One-command set-up and entry points. Everything lives in .venv (created on first use).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: setup demo test test-fast bench lint clean

# Re-install when the package metadata changes.
$(VENV)/.installed: pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[test]"
	touch $@

setup: $(VENV)/.installed

## The main job on the embedded defaults: record demos, train with lerobot-train, evaluate.
demo: setup
	$(BIN)/pfm-quickstart

## Every test, the slow end-to-end ones included (what CI runs).
test: setup
	$(BIN)/python -m pytest

## The fast tests only (seconds).
test-fast: setup
	$(BIN)/python -m pytest -m "not slow"

bench: setup
	$(BIN)/python benchmarks/bench_policy.py

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf outputs .pytest_cache .ruff_cache
