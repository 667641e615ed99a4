# mjx-reach: every target sets up .venv itself when it is missing.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

ALGO ?=
ENV ?=
SEEDS ?=
STEPS ?=
NUM_ENVS ?=
OBS ?=
RUN ?=
HPARAMS ?=
TRIALS ?= 100
WORKERS ?= 1
BATCH ?= 1
BACKEND ?= mjx
RUNS ?=
SEED ?= 0
EPISODES ?= 4
GRID ?= 16
ARGS ?=
# pytest processes for `make test`: each test file runs whole in one of them (module fixtures
# and jitted programs are built once); the suite is mostly single-threaded compiles and
# subprocesses, so 2 workers on 2 cores halve its wall time.
TEST_WORKERS ?= 2

# RUN / RUNS default to runs/latest, the run `make train` started last (a symlink), unless
# ARGS names a --policy file or a --replay log instead.
LAST := latest
RUN_ARG = $(if $(RUN),--run $(RUN),$(if $(findstring --policy,$(ARGS))$(findstring --replay,$(ARGS)),,--run $(LAST)))
# Ctrl-C: mjx-reach stops cleanly, says what it kept and exits 130; end make there without
# an "Error 130" line (the message above it already says what happened and what resumes it).
INTERRUPTED_OK := || [ $$? -eq 130 ]

export JAX_COMPILATION_CACHE_DIR ?= $(CURDIR)/.jax_cache
export XLA_PYTHON_CLIENT_PREALLOCATE ?= false

.PHONY: osmesa setup train tune eval report robustness benchmark-study readme-table render test test-fast lint format bench

$(STAMP): pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU build of torch first, so no dependency ever pulls a CUDA build.
	$(PY) -m pip install -q "torch==2.13.0"
	$(PY) -m pip install -q -e ".[dev]"
	touch $(STAMP)

setup: $(STAMP)

train: $(STAMP)
	$(VENV)/bin/mjx-reach train $(if $(ALGO),--algo $(ALGO)) $(if $(ENV),--env $(ENV)) $(if $(SEEDS),--seeds $(SEEDS)) \
	  $(if $(STEPS),--steps $(STEPS)) $(if $(NUM_ENVS),--num-envs $(NUM_ENVS)) \
	  $(if $(OBS),--obs $(OBS)) $(if $(RUN),--run $(RUN)) $(if $(HPARAMS),--hparams $(HPARAMS)) $(ARGS) \
	  $(INTERRUPTED_OK)

# Optuna study runs/tune/<algo>_<env>_<obs>.db (resumes; --storage URL in ARGS to share one);
# prints the path of the best-parameters YAML for `make train HPARAMS=...`.
tune: $(STAMP)
	$(VENV)/bin/mjx-reach tune $(if $(ALGO),--algo $(ALGO)) $(if $(ENV),--env $(ENV)) --trials $(TRIALS) --workers $(WORKERS) \
	  --batch $(BATCH) $(if $(STEPS),--steps $(STEPS)) $(if $(OBS),--obs $(OBS)) $(ARGS) $(INTERRUPTED_OK)

eval: $(STAMP)
	$(VENV)/bin/mjx-reach eval $(RUN_ARG) --backend $(BACKEND) $(ARGS) $(INTERRUPTED_OK)

report: $(STAMP)
	$(VENV)/bin/mjx-reach report --runs "$(or $(RUNS),$(LAST))" $(ARGS) $(INTERRUPTED_OK)

# Robustness table (runs/report/robustness.md): RUNS trained with and without randomisation on
# nominal MJX, randomised MJX, PyBullet and the servo emulator.
robustness: $(STAMP)
	$(VENV)/bin/mjx-reach robustness --runs "$(RUNS)" $(ARGS) $(INTERRUPTED_OK)

# The study's protocol, 18 cells x 10 seeds (train/study.py): raw outputs under docs/results/,
# the page docs/results.md; ARGS=--tiny is a smoke test under runs/study/ (docs/ needs --out).
# Beside it the mjx family (bundled settings, docs/results/mjx/): ARGS="--families mjx";
# the sb3 family (SB3 on the study cells, docs/results/sb3/): ARGS="--families sb3".
# ARGS="--jobs 2" runs two cells at once, one process each on its own share of the cores.
benchmark-study: $(STAMP)
	$(VENV)/bin/mjx-reach study $(ARGS) $(INTERRUPTED_OK)

# The README's agents table from docs/results/mjx/<cell>/eval.json (eval/readme_table.py).
readme-table: $(STAMP)
	$(PY) -m eval.readme_table

# Videos under runs/$(RUN)/render/ (mjx_reach.render); OSMesa renders MuJoCo on CPU, pass
# MUJOCO_GL=egl on a GPU. BACKEND here: mujoco | pybullet | mjx (rollouts on the JAX env).
render: BACKEND = mujoco
# MuJoCo's CPU offscreen renderer (OSMesa) for render and its tests: the one target that
# installs a system package (libosmesa6, with apt-get and sudo when not root). Nothing else
# runs it: without OSMesa, render says so and the rendering tests skip with the reason.
osmesa:
	@ldconfig -p | grep -q libOSMesa.so && echo "libOSMesa is installed" || { \
	  S=$$([ "$$(id -u)" = 0 ] || echo sudo); echo "installing libosmesa6 with $${S:+sudo }apt-get"; \
	  $$S apt-get install -y -q libosmesa6 || { $$S apt-get update -q && $$S apt-get install -y -q libosmesa6; }; }

render: $(STAMP)
	@[ "$${MUJOCO_GL:-osmesa}" != osmesa ] || ldconfig -p | grep -q libOSMesa.so || { \
	  echo "render: MuJoCo's CPU renderer needs libOSMesa: run 'make osmesa' (apt-get install libosmesa6) or set MUJOCO_GL=egl on a GPU" >&2; exit 1; }
	MUJOCO_GL=$${MUJOCO_GL:-osmesa} $(VENV)/bin/mjx-reach render $(RUN_ARG) --seed $(SEED) \
	  --episodes $(EPISODES) --backend $(BACKEND) --grid $(GRID) $(ARGS) $(INTERRUPTED_OK)

test: $(STAMP)
	$(PY) -m pytest -q -n $(TEST_WORKERS) --dist loadfile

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

# The robot-PC install alone (robot/pyproject.toml: hardware/ with NumPy + dynamixel-sdk), built
# from a clean clone of HEAD into a fresh venv: checks pip list and runs mjx-reach-robot there.
.PHONY: robot-check
robot-check:
	bash robot/check.sh
