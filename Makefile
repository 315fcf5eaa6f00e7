# aamrepro: one entry point for install, reproduction, tests, lint and benchmarks.
# Every target that runs Python goes through the project venv (.venv), installed from the
# exact lock in constraints.txt.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# Re-install when the package metadata or the lock changes.
STAMP  := $(VENV)/.aamrepro-installed

.DEFAULT_GOAL := help
.PHONY: help venv lab demo reproduce reproduce-fast atlas atlas-fast learner learner-fast test lint bench clean

help:
	@echo "make venv            create .venv and install aamrepro[pipeline,test,marl,bluesky] from constraints.txt"
	@echo "make demo            fly one grid scenario with the committed policies, write runs/demo/demo.gif"
	@echo "make lab             add the pinned JupyterLab (the lab extra) to .venv"
	@echo "make reproduce       full pipeline (dvc repro): train, evaluate, figures, report"
	@echo "make reproduce-fast  the fast profile of the pipeline (scripts/fast_profile.sh)"
	@echo "make atlas           the sensitivity atlas (params-atlas.yaml) at paper scale, in runs/atlas"
	@echo "make atlas-fast      the atlas at the fast profile's size, in runs/atlas-fast"
	@echo "make learner         the learner studies (params-learner.yaml, model §19) at paper scale, in runs/learner"
	@echo "make learner-fast    the learner studies at the fast profile's size, in runs/learner-fast"
	@echo "                     (atlas, learner: STUDIES=\"resolvable\" runs only that study beside primary)"
	@echo "make test            the test suite (pytest, including the notebook check)"
	@echo "make lint            ruff check aamrepro tests benchmarks notebooks scripts examples"
	@echo "make bench           run every benchmarks/bench_*.py"
	@echo "make clean           remove caches and build artefacts (keeps .venv and runs/)"

venv: $(STAMP)

# Where torch's wheel comes from (README, "Install on your own machine"). Empty (the default):
# wherever pip finds torch==2.13.0 (here the machine's local CPU wheel; on an ordinary Linux
# x86_64 machine PyPI, which has the CUDA build). To take the CPU build from the PyTorch
# project's CPU wheel index instead:  make venv TORCH_INDEX=https://download.pytorch.org/whl/cpu
# torch alone then comes from that index (--no-deps); its dependencies come from the lock.
TORCH_INDEX ?=
TORCH_FROM  := $(if $(strip $(TORCH_INDEX)),--index-url $(strip $(TORCH_INDEX)) --no-deps,)

# torch first, alone, so that the locked build (torch==2.13.0) is what gets resolved.
$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -c constraints.txt $(TORCH_FROM) torch==2.13.0
	$(BIN)/pip install -c constraints.txt -e '.[pipeline,test,marl,bluesky]'
	touch $@

# JupyterLab, pinned (pyproject.toml's `lab` extra; its dependencies locked in constraints.txt).
lab: venv
	$(BIN)/pip install -c constraints.txt -e '.[lab]'

# The committed policies of `primary` (docs/demo.md) flying one scenario of the test grid:
# prints its LOS and collision counts and writes an animated GIF. No training, under 2 minutes.
DEMO_ARGS ?=
demo: venv
	$(BIN)/python examples/demo.py --out runs/demo/demo.gif $(DEMO_ARGS)

reproduce: venv
	$(BIN)/dvc repro

# The pipeline at small size (params-fast.yaml laid over params.yaml) in a scratch copy;
# outputs land in runs/fast/ (see scripts/fast_profile.sh).
reproduce-fast: venv
	bash scripts/fast_profile.sh

# The sensitivity atlas (model §18): params-atlas.yaml's studies beside primary and literal, in a
# scratch copy; the finished runs of data/runs (if `make reproduce` ran) are reused by key.
# STUDIES="resolvable" (atlas, learner and their -fast forms) keeps only the named studies of
# the block, and primary (scripts/layer_params.py): one study at paper scale at a time.
STUDIES ?=
atlas: venv
	FAST_PARAMS="params-atlas.yaml" FAST_RUNS="$(wildcard data/runs)" FAST_STUDIES="$(STUDIES)" \
		bash scripts/fast_profile.sh runs/atlas

atlas-fast: venv
	FAST_PARAMS="params-fast.yaml params-atlas.yaml" FAST_STUDIES="$(STUDIES)" bash scripts/fast_profile.sh runs/atlas-fast

# The learner block (model §19): params-learner.yaml's studies beside primary and literal, in a
# scratch copy, reusing the finished runs of data/runs by key (as `atlas`).
learner: venv
	FAST_PARAMS="params-learner.yaml" FAST_RUNS="$(wildcard data/runs)" FAST_STUDIES="$(STUDIES)" \
		bash scripts/fast_profile.sh runs/learner

learner-fast: venv
	FAST_PARAMS="params-fast.yaml params-learner.yaml" FAST_STUDIES="$(STUDIES)" bash scripts/fast_profile.sh runs/learner-fast

test: venv
	$(BIN)/python -m pytest -q

lint: venv
	$(BIN)/ruff check $(wildcard aamrepro tests benchmarks notebooks scripts examples)

bench: venv
	@set -e; found=0; \
	for f in benchmarks/bench_*.py; do \
		[ -e "$$f" ] || continue; \
		found=1; echo "== $$f"; $(BIN)/python "$$f"; \
	done; \
	[ $$found -eq 1 ] || echo "no benchmarks/bench_*.py found"

clean:
	rm -rf build dist .pytest_cache .ruff_cache .hypothesis .nbtest *.egg-info
	find . -path ./$(VENV) -prune -o -type d -name __pycache__ -prune -exec rm -rf {} +
