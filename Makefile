# mjx-reach: every target sets up .venv itself when it is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

ALGO ?= ppo
ENV ?= WidowxReach-Fixed-v0
SEEDS ?= 1
STEPS ?=
NUM_ENVS ?=
OBS ?=
RUN ?=
HPARAMS ?=
BACKEND ?= mjx
RUNS ?=
ARGS ?=

export JAX_COMPILATION_CACHE_DIR ?= $(CURDIR)/.jax_cache
export XLA_PYTHON_CLIENT_PREALLOCATE ?= false

.PHONY: setup train eval report test test-fast lint format bench

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU build of torch first, so no dependency ever pulls a CUDA build.
	$(PY) -m pip install -q "torch==2.13.0"
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

train: $(STAMP)
	$(VENV)/bin/mjx-reach train --algo $(ALGO) --env $(ENV) --seeds $(SEEDS) \
	  $(if $(STEPS),--steps $(STEPS)) $(if $(NUM_ENVS),--num-envs $(NUM_ENVS)) \
	  $(if $(OBS),--obs $(OBS)) $(if $(RUN),--run $(RUN)) $(if $(HPARAMS),--hparams $(HPARAMS)) $(ARGS)

eval: $(STAMP)
	$(VENV)/bin/mjx-reach eval --run $(RUN) --backend $(BACKEND) $(ARGS)

report: $(STAMP)
	$(VENV)/bin/mjx-reach report --runs "$(RUNS)" $(ARGS)

test: $(STAMP)
	$(PY) -m pytest -q

test-fast: $(STAMP)
	$(PY) -m pytest -q -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

bench: $(STAMP)
	$(PY) bench/env_throughput.py --cpu-only
