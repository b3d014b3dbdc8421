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

# The main job: the 2D Fig. 2 study of the built-in microgravity cell (P1).
run: install
	$(BIN)/gasgrain figure fig2 --out gasgrain-out/fig2

# the suite in one worker per core (pytest-xdist), each test file in one worker so that its
# module fixtures (compiled models) are built once
test: install-test
	$(BIN)/python -m pytest -q -n auto --dist loadfile

bench: install
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf gasgrain-out .pytest_cache
