# sempnbv — `make demo` and `make test` set everything up on a fresh Debian machine with Python 3.11.
SHELL := /bin/bash
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
# The CPU build of PyTorch; an unpinned torch pulls several GB of CUDA wheels.
TORCH_SPEC ?= torch==2.13.0
SUDO := $(shell [ "$$(id -u)" -eq 0 ] || echo sudo)
STAMP := $(VENV)/.installed
DEMO_OUT ?= runs/demo

.PHONY: setup demo test test-all bench lint clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	@# Open3D needs libusb at import time (ImportError: libusb-1.0.so.0 otherwise).
	@if ! ldconfig -p 2>/dev/null | grep -q libusb-1.0; then \
		echo "installing Debian package libusb-1.0-0 (required by Open3D)"; \
		$(SUDO) apt-get update -qq && $(SUDO) apt-get install -y -qq libusb-1.0-0; \
	fi
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/pip install -q "$(TORCH_SPEC)"
	$(BIN)/pip install -q -e ".[dev]"
	@touch $(STAMP)

demo: setup
	$(BIN)/sempnbv plants sheet --split test --out $(DEMO_OUT)/plants_test_sheet.png
	$(BIN)/sempnbv scenes show test --out $(DEMO_OUT)/test_scene.png
	@echo "demo outputs: $(DEMO_OUT)/plants_test_sheet.png (contact sheet), $(DEMO_OUT)/test_scene.png (scene preview)"

test: setup
	$(BIN)/python -m pytest -q

# Everything, including the full-size end-to-end tests that CI runs only in small configs.
test-all: setup
	$(BIN)/python -m pytest -q -m ""

bench: setup
	$(BIN)/python bench/bench_plants.py --out bench/results/plants.json

lint: setup
	$(BIN)/ruff check sempnbv_cli tests bench tools

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
