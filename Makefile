# One-command set-up and entry points. Everything lives in a venv in the repository, created on
# first use: .venv for the primary LeRobot line, .venvs/lerobot-<line> for the others.
#
#   make demo / make test                 LeRobot 0.7.x (the newest; needs Python >= 3.12)
#   make test-line LEROBOT=0.6            the fast tests and a record -> train -> eval round trip
#   make test-line LEROBOT=0.4            ... on LeRobot 0.6.x or 0.4.4 (Python 3.10/3.11)
#   make demo LEROBOT=0.4                 any target runs on any line
LEROBOT ?= 0.7

# Python >= 3.12 for LeRobot 0.6/0.7, from PATH or pyenv; 3.11/3.10 for 0.4.4.
PYENV_VERSIONS := $${PYENV_ROOT:-$$HOME/.pyenv}/versions
find_python = $(shell for p in $(1); do $$p -c 'import sys; sys.exit(not ($(2)))' 2>/dev/null \
	&& { command -v $$p 2>/dev/null || echo $$p; } && break; done)
ifeq ($(LEROBOT),0.7)
VENV ?= .venv
LEROBOT_REQUIREMENT := lerobot[dataset,training,diffusion]==0.7.*
# The primary line also gets Meta-World (--env.type=metaworld_pointcloud) and the rerun viewer
# (pfm-view); their tests skip elsewhere.
EXTRAS := test,metaworld,viz
PYTHON ?= $(call find_python,python3.12 python3.13 $(PYENV_VERSIONS)/3.12*/bin/python3.12 $(PYENV_VERSIONS)/3.13*/bin/python3.13,sys.version_info >= (3, 12))
else ifeq ($(LEROBOT),0.6)
VENV ?= .venvs/lerobot-0.6
LEROBOT_REQUIREMENT := lerobot[dataset,training,diffusion]==0.6.*
PYTHON ?= $(call find_python,python3.12 python3.13 $(PYENV_VERSIONS)/3.12*/bin/python3.12 $(PYENV_VERSIONS)/3.13*/bin/python3.13,sys.version_info >= (3, 12))
else ifeq ($(LEROBOT),0.4)
VENV ?= .venvs/lerobot-0.4
LEROBOT_REQUIREMENT := lerobot==0.4.4
PYTHON ?= $(call find_python,python3.11 python3.10 $(PYENV_VERSIONS)/3.11*/bin/python3.11 python3,(3, 10) <= sys.version_info < (3, 12))
else
$(error LEROBOT must be 0.7, 0.6 or 0.4, got $(LEROBOT))
endif
EXTRAS ?= test
BIN := $(VENV)/bin

.PHONY: setup demo test test-fast test-line bench lint clean

# Headless MuJoCo rendering needs Mesa's EGL, and open3d (the tests' reference for point-cloud
# processing) needs libusb: Debian packages, installed when missing.
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
USB_PACKAGES := libusb-1.0-0

# The plugin and, beside it, the benchmark harness (pfm-benchmark: its own distribution in
# benchmarking/, which the plugin's wheel does not hold), both editable; re-installed when either's
# metadata changes.
$(VENV)/.installed: pyproject.toml benchmarking/pyproject.toml
	@test -n "$(PYTHON)" || { echo "LeRobot $(LEROBOT) needs Python $(if $(filter 0.4,$(LEROBOT)),3.10 or 3.11,>= 3.12) (on PATH or from pyenv) and none was found: set PYTHON=<interpreter>."; exit 1; }
	@ldconfig -p | grep -q libEGL_mesa || { \
		echo "installing Mesa EGL for headless rendering: $(EGL_PACKAGES)"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(EGL_PACKAGES) \
		|| { echo "could not install $(EGL_PACKAGES); install them (or set MUJOCO_GL=osmesa)"; exit 1; }; }
	@ldconfig -p | grep -q libusb-1.0 || { \
		echo "installing $(USB_PACKAGES) for open3d"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $(USB_PACKAGES) \
		|| { echo "could not install $(USB_PACKAGES); install it (open3d needs it)"; exit 1; }; }
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[$(EXTRAS)]" -e ./benchmarking "$(LEROBOT_REQUIREMENT)"
	$(BIN)/python -m pip check
	touch $@

setup: $(VENV)/.installed

## The main job on the embedded defaults: record demos, train with lerobot-train, evaluate.
demo: setup
	$(BIN)/pfm-quickstart

## Every test, the slow end-to-end ones included (what CI runs).
test: setup
	$(BIN)/python -m pytest

## The fast tests only (about a minute).
test-fast: setup
	$(BIN)/python -m pytest -m "not slow"

## What CI checks on the other LeRobot lines: the fast tests, then pfm-record -> lerobot-train ->
## lerobot-eval (videos, eval_info.json), lerobot-train's periodic evaluation, and the config errors
## that lerobot-train and lerobot-eval print.
test-line: setup
	$(BIN)/python -c "import lerobot; print('lerobot', lerobot.__version__)"
	$(BIN)/python -m pytest -m "not slow"
	$(BIN)/python -m pytest tests/envs/test_lerobot_eval.py tests/cli/test_cli_errors.py

bench: setup
	$(BIN)/python benchmarks/bench_policy.py
	$(BIN)/python benchmarks/bench_pointcloud.py
	$(BIN)/python benchmarks/bench_dataset.py

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf outputs .pytest_cache .ruff_cache
