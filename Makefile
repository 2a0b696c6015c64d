# One-command setup + run. `make demo` and `make test` work on a fresh clone.
VENV       ?= .venv
PYTHON     ?= python3
TORCH_SPEC ?= torch==2.13.0
# extra pip options for that one install, e.g. --index-url https://download.pytorch.org/whl/cpu
TORCH_PIP_ARGS ?=
NUSCENES_SPEC ?= nuscenes-devkit==1.2.0
PIP        := $(VENV)/bin/python -m pip
BIN        := $(VENV)/bin
DEMO_OUT   ?= data/demo

.PHONY: setup demo test lint bench-sim bench-models clean

$(VENV)/.installed: pyproject.toml Makefile
	$(PYTHON) -m venv $(VENV)
	$(PIP) install --quiet --upgrade pip
	$(PIP) install --quiet $(TORCH_PIP_ARGS) "$(TORCH_SPEC)"
	$(PIP) install --quiet -e ".[dev]"
	$(PIP) install --quiet --no-deps "$(NUSCENES_SPEC)"
	touch $@

setup: $(VENV)/.installed

# the dataset and the bench outputs side by side: `generate --overwrite` refuses a folder that
# holds anything but a dataset, so a bench folder inside it broke a second `make demo`
demo: setup
	$(BIN)/v2xsim generate --town grid --scenes 14 --frames 20 --out $(DEMO_OUT)/v2xsim --overwrite
	$(BIN)/v2xsim info $(DEMO_OUT)/v2xsim
	$(BIN)/v2xsim bench disconet --config demo --data $(DEMO_OUT)/v2xsim --out $(DEMO_OUT)/bench

test: setup
	$(BIN)/python -m pytest -q

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

bench-sim: setup
	$(BIN)/python benchmarks/bench_sim.py

bench-models: setup
	$(BIN)/python benchmarks/bench_models.py

clean:
	rm -rf $(VENV) data/demo .pytest_cache
