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
# Where `make train-default` builds the quick dataset and trains the shipped completion model.
DEFAULT_DATA ?= runs/quick_dataset
DEFAULT_RUN ?= runs/completion_default
DEFAULT_MODEL ?= data/models/completion_tiny.pt
# Where `make train-default-stereo` builds the stereo sets and trains the shipped stereo model.
STEREO_DATA ?= runs/quick_stereo
STEREO_GENERIC ?= runs/quick_stereo_generic
STEREO_RUNS ?= runs/stereo
STEREO_MODEL ?= data/models/stereo_tiny.pt
STEREO_REAL ?= runs/stereo_real
# `make reproduce-paper`: cpu (default: configs/quick.yaml, NBV at 1280 × 720; on 2 cores ≈ 1 h 50 min with
# MODELS=shipped, of which 72 min are the learned-stereo episodes, and ≈ 1.5 h more to build the datasets and
# train), ci (configs/ci.yaml, minutes) or
# paper (configs/paper.yaml, for a GPU or a cluster); everything goes under REPRODUCE_OUT.
# MODELS=shipped: skip the datasets and the training and use the shipped models (data/models/) and their tables.
SCALE ?= cpu
MODELS ?= train
REPRODUCE_OUT ?= runs/reproduce-$(SCALE)

.PHONY: setup demo test test-all bench lint clean train-default train-default-stereo reproduce-paper eval-planning \
	gain-audit organ-oracle eval-stereo-real

setup: $(STAMP)

$(STAMP): pyproject.toml
	@# Debian packages: libusb-1.0-0 is required (Open3D fails to import without it); libosmesa6 lets the
	@# optional pyrender backend and its tests run headless (they are skipped without it).
	@need=""; want=""; \
	ldconfig -p 2>/dev/null | grep -q libusb-1.0 || need="libusb-1.0-0"; \
	ldconfig -p 2>/dev/null | grep -q libOSMesa || want="libosmesa6"; \
	if [ -n "$$need$$want" ]; then \
		echo "installing Debian packages: $$need $$want"; \
		$(SUDO) apt-get update -qq || true; \
		if [ -n "$$need" ]; then $(SUDO) apt-get install -y -qq $$need || exit 1; fi; \
		if [ -n "$$want" ]; then $(SUDO) apt-get install -y -qq $$want || echo "warning: $$want not installed"; fi; \
	fi
	@test -x $(BIN)/python || $(PY) -m venv $(VENV)
	@$(BIN)/python -c "import torch" 2>/dev/null || $(BIN)/pip install -q "$(TORCH_SPEC)"
	$(BIN)/pip install -q -e ".[dev,pyrender,dask]"
	@touch $(STAMP)

# The main job: even-space (8 and 20 images), the volumetric planner, WholeNBV and SimNBV with 8 images on the 12
# test plants of the built-in test scene (GT depth, shipped completion model, 1280 × 720), then the report (with
# the shipped models' Table I and Table II). SemP-NBV (the slowest planner) is in make reproduce-paper. The
# visibility pass (81 extra renders per plant, for visible-GT coverage and the greedy bounds) is left to
# make eval-planning and make reproduce-paper.
demo: setup
	$(BIN)/sempnbv run-nbv --config configs/quick.yaml --scene test --planner even:11,even:4,volumetric,whole,sim \
		--set nbv.visibility=false --out $(DEMO_OUT)/nbv
	$(BIN)/sempnbv report $(DEMO_OUT)/nbv data/models/completion_tiny_eval data/models/stereo_tiny_eval \
		data/models/stereo_tiny_eval_real --out $(DEMO_OUT)/report
	@echo "demo report: $(DEMO_OUT)/report/report.html (Markdown twin report.md; fused clouds under $(DEMO_OUT)/nbv/clouds)"

test: setup
	$(BIN)/python -m pytest -q

# Everything, including the full-size end-to-end tests that CI runs only in small configs.
test-all: setup
	$(BIN)/python -m pytest -q -m ""

bench: setup
	$(BIN)/python bench/bench_plants.py --out bench/results/plants.json
	$(BIN)/python bench/bench_render.py
	$(BIN)/python bench/bench_datasets.py
	$(BIN)/python bench/bench_completion.py
	$(BIN)/python bench/bench_robot.py
	$(BIN)/python bench/bench_plan_view.py
	$(BIN)/python bench/bench_hpr.py
	$(BIN)/python bench/bench_nbv.py
	$(BIN)/python bench/bench_stereo.py
	$(BIN)/python bench/bench_stereo_nbv.py

# The shipped completion model: quick dataset (≈ 20 min on 2 cores), tiny AdaPoinTr (≈ 30 min), export, Table I.
# Every step resumes where a killed run stopped.
train-default: setup
	$(BIN)/sempnbv gen-dataset --config configs/quick.yaml --only completion --out $(DEFAULT_DATA)
	$(BIN)/sempnbv train-completion --config configs/quick.yaml --data $(DEFAULT_DATA)/completion.h5 \
		--out $(DEFAULT_RUN) $$([ -f $(DEFAULT_RUN)/last.pt ] && echo --resume)
	$(BIN)/sempnbv export-completion $(DEFAULT_RUN)/best.pt $(DEFAULT_MODEL)
	$(BIN)/sempnbv eval-completion --config configs/quick.yaml --data $(DEFAULT_DATA)/completion.h5 \
		--ckpt $(DEFAULT_MODEL) --out $(dir $(DEFAULT_MODEL))completion_tiny_eval

# The shipped stereo model and Table II: plant stereo pairs (≈ 1 min) and the generic procedural set (≈ 3 min),
# then tiny IGEV: 600 steps on the generic set → 1,800 fine-tuning steps on plants (the shipped model, ≈ 55 min on
# one core) beside 1,200 steps on plants alone (the other core), export, Table II. Every step resumes.
train-default-stereo: setup
	$(BIN)/sempnbv gen-dataset --config configs/quick.yaml --only stereo --out $(STEREO_DATA)
	$(BIN)/sempnbv gen-dataset --config configs/quick.yaml --kind stereo-generic --out $(STEREO_GENERIC)
	$(BIN)/sempnbv train-stereo --config configs/quick.yaml --data $(STEREO_DATA)/stereo.h5 --steps 1200 \
		--out $(STEREO_RUNS)/plants $$([ -f $(STEREO_RUNS)/plants/last.pt ] && echo --resume) & plants=$$!; \
	$(BIN)/sempnbv train-stereo --config configs/quick.yaml --data $(STEREO_GENERIC)/stereo_generic.h5 \
		--steps 600 --out $(STEREO_RUNS)/generic $$([ -f $(STEREO_RUNS)/generic/last.pt ] && echo --resume) && \
	$(BIN)/sempnbv train-stereo --config configs/quick.yaml --data $(STEREO_DATA)/stereo.h5 --steps 1800 \
		--lr 2e-4 --init-from $(STEREO_RUNS)/generic/best.pt --out $(STEREO_RUNS)/finetune \
		$$([ -f $(STEREO_RUNS)/finetune/last.pt ] && echo --resume); status=$$?; wait $$plants && exit $$status
	$(BIN)/sempnbv export-stereo $(STEREO_RUNS)/finetune/best.pt $(STEREO_MODEL)
	$(BIN)/sempnbv eval-stereo --config configs/quick.yaml --data $(STEREO_DATA)/stereo.h5 \
		--ckpt "tiny · generic only=$(STEREO_RUNS)/generic/best.pt" --ckpt "tiny · plants=$(STEREO_RUNS)/plants/best.pt" \
		--ckpt "tiny · generic → plants=$(STEREO_MODEL)" --out $(dir $(STEREO_MODEL))stereo_tiny_eval
	$(MAKE) eval-stereo-real

# Table II on real photographs (Middlebury 2014 Motorcycle, from the scikit-image wheel): SGBM and the shipped
# network, seconds on one core.
eval-stereo-real: setup
	$(BIN)/sempnbv gen-dataset --kind stereo-real --out $(STEREO_REAL)
	$(BIN)/sempnbv eval-stereo --config configs/quick.yaml --data $(STEREO_REAL)/stereo_real.h5 \
		--ckpt "tiny · generic → plants=$(STEREO_MODEL)" --out $(dir $(STEREO_MODEL))stereo_tiny_eval_real

# The paper's evidence end to end (tools/reproduce_paper.sh): datasets → completion and stereo training → Table I and
# II → NBV episodes of every planner and ablation, GT and stereo depth → `sempnbv report`. Rerun to resume.
reproduce-paper: setup
	SCALE=$(SCALE) MODELS=$(MODELS) OUT=$(REPRODUCE_OUT) BIN=$(BIN) bash tools/reproduce_paper.sh

# The planning evaluation (tools/eval_planning.sh): 12 test plants × 3 seeds at 1280 × 720 and the 4 plants of
# kinds the library does not contain, every planner and ablation, then `sempnbv compare`. Rerun to resume.
# RESULTS=docs/results/planning writes the committed results page.
eval-planning: setup
	SCALE=$(SCALE) OUT=$(if $(OUT),$(OUT),runs/eval-planning-$(SCALE)) BIN=$(BIN) $(if $(RESULTS),RESULTS=$(RESULTS)) \
		bash tools/eval_planning.sh

# SimNBV's estimated gain against the true gain of every candidate (tune plants, ≈ 10 min on 2 cores):
# docs/results/planning/gain_audit/report.md.
gain-audit: setup
	$(BIN)/python tools/gain_audit.py

# What knowing the stems buys: the ground-truth oracle that weighs new stem voxels (oracle:stem) against
# oracle:rich, test plants × 3 seeds, 8 views (≈ 20 min on 2 cores): docs/results/planning/organ_oracle/report.md.
ORGAN_ORACLE_OUT ?= runs/organ-oracle/test
organ-oracle: setup
	$(BIN)/sempnbv run-nbv --config configs/quick.yaml --scene test --seeds 3 --views 8 \
		--planner oracle:rich,oracle:stem --out $(ORGAN_ORACLE_OUT)
	$(BIN)/sempnbv compare $(ORGAN_ORACLE_OUT) --out docs/results/planning/organ_oracle

lint: setup
	$(BIN)/ruff check sempnbv_cli tests bench tools

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache *.egg-info
