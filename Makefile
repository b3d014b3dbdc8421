# Quick start targets (see README). Each creates .venv if needed and installs the package into it.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: run test install install-test bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

install: $(BIN)/python
	$(BIN)/pip install -q -e .

install-test: $(BIN)/python
	$(BIN)/pip install -q -e ".[test]"

# The main job: solve the built-in microgravity cell (P1 Fig. 2 conditions).
run: install
	$(BIN)/gasgrain solve microgravity-cell --out gasgrain-out/solve

test: install-test
	$(BIN)/python -m pytest -q

bench: install
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf gasgrain-out .pytest_cache
