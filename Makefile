# One-command set-up and entry points. Everything lives in .venv (created on first use).
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin

.PHONY: setup demo test test-fast bench lint clean

# Headless MuJoCo rendering needs Mesa's EGL, and open3d (the tests' reference for point-cloud
# processing) needs libusb: Debian packages, installed when missing.
EGL_PACKAGES := libegl1 libegl-mesa0 libgl1-mesa-dri
USB_PACKAGES := libusb-1.0-0

# Re-install when the package metadata changes.
$(VENV)/.installed: pyproject.toml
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
	$(BIN)/python benchmarks/bench_pointcloud.py
	$(BIN)/python benchmarks/bench_dataset.py

lint: setup
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

clean:
	rm -rf outputs .pytest_cache .ruff_cache
