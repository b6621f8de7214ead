# The README's two commands: `make demo` and `make test`. Both create .venv when it is
# missing and (re)install the project when pyproject.toml changed, then run.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
RUN_DIR ?= runs/demo
# Extra pytest options for `make test` (.ci/run: the reproducible hypothesis profile).
PYTEST_ARGS ?=

.PHONY: demo test lint bench soak figures clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[plot,dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m sim_bridge.lab.demo --out $(RUN_DIR)

test: $(STAMP)
	$(BIN)/ruff check companion sim_bridge tests
	$(BIN)/mypy
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

lint: $(STAMP)
	$(BIN)/ruff check companion sim_bridge tests
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python -m sim_bridge.lab.bench --out runs/bench

# an hour of vehicle time at 20x through bridge and companion: memory and log size (~4 min)
soak: $(STAMP)
	$(BIN)/python -m sim_bridge.lab.bench_soak --out runs/soak

figures: $(STAMP)
	$(BIN)/selos-bridge figures --out runs/figures

clean:
	rm -rf $(VENV) runs build *.egg-info
