# aamrepro: one entry point for install, reproduction, tests, lint and benchmarks.
# Every target that runs Python goes through the project venv (.venv), installed from the
# exact lock in constraints.txt.

PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
# Re-install when the package metadata or the lock changes.
STAMP  := $(VENV)/.aamrepro-installed

.DEFAULT_GOAL := help
.PHONY: help venv lab demo reproduce reproduce-fast atlas atlas-fast learner learner-fast answer test lint bench clean

help:
	@echo "make venv            create .venv and install aamrepro[pipeline,test,marl,bluesky] from constraints.txt"
	@echo "make demo            fly one grid scenario with the committed policies, write runs/demo/demo.gif"
	@echo "make lab             add the pinned JupyterLab (the lab extra) to .venv"
	@echo "make reproduce       the paper's replication (dvc repro corridor policies@primary report), then dvc status must be clean"
	@echo "make learner         the learner report (model §19): one sweep of its studies' runs, dvc repro, dvc status"
	@echo "make atlas           the sensitivity atlas (model §18): one sweep, dvc repro atlas_report, dvc status"
	@echo "make answer          the answer of issue 31 (more seeds, world inflight, leave one out): sweep, dvc repro, dvc status"
	@echo "make reproduce-fast  the replication at the fast profile's size in a scratch copy (scripts/fast_profile.sh), runs/fast"
	@echo "make learner-fast    the learner report at the fast profile's size, runs/learner-fast"
	@echo "make atlas-fast      the atlas at the fast profile's size, runs/atlas-fast"
	@echo "                     (-fast forms: STUDIES=\"resolvable\" keeps only that study beside primary)"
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

# Every report is a pipeline output (issue 31): params.yaml's `reports:` block names each
# report's studies, dvc.yaml has one stage per report, and one dvc.lock locks all of them.
# A report's target trains every run of its studies in one Ray sweep (resumable: a stop
# resumes from the checkpoints; runs are keyed by config and seed in data/runs/, shared
# between studies and reports), then `dvc repro` of its targets (scripts/report_targets.py:
# its stage, the policies@ of its published studies, its extra targets), whose train@<study>
# stages find the runs finished and write the manifests; dvc.lock's entries are put in
# dvc.yaml's order (DVC appends them in the order the stages ran, which varies: the lock
# must not change with it; scripts/prune_dvc_lock.py --sort, which also drops the entries of
# removed stages); then `dvc status --with-deps` on the same targets must be clean, else the
# target fails.
# $(1): a report of params.yaml's reports: block.
define report_repro
	targets="$$($(BIN)/python scripts/report_targets.py $(1))" && \
	echo "dvc repro $$targets" && $(BIN)/dvc repro $$targets && \
	$(BIN)/python scripts/prune_dvc_lock.py --sort && \
	$(BIN)/dvc status --with-deps $$targets && \
	{ $(BIN)/dvc status -q --with-deps $$targets || \
	  { echo "make: dvc status --with-deps $$targets is not clean" >&2; exit 1; }; }
endef

# The paper's replication: corridor, policies@primary, report (docs/replication_report.md),
# then the README's answer block from the report's JSON (scripts/readme_answer.py; `make
# learner` writes its table the same way, --block learner).
reproduce: venv
	$(call report_repro,replication)
	$(BIN)/python scripts/readme_answer.py

learner: venv
	$(BIN)/python -m aamrepro sweep --params params.yaml --report learner
	$(call report_repro,learner)
	$(BIN)/python scripts/readme_answer.py --block learner

atlas: venv
	$(BIN)/python -m aamrepro sweep --params params.yaml --report atlas
	$(call report_repro,atlas)

answer: venv
	$(BIN)/python -m aamrepro sweep --params params.yaml --report answer
	$(call report_repro,answer)

# The same at small size (params-fast.yaml laid over params.yaml) in a scratch copy, so the
# fast numbers never reach the committed dvc.lock; outputs land in runs/<name>-fast/ (see
# scripts/fast_profile.sh). STUDIES="resolvable" keeps only the named studies (and primary)
# of the merged params and of its reports (scripts/layer_params.py).
STUDIES ?=
reproduce-fast: venv
	FAST_STUDIES="$(STUDIES)" bash scripts/fast_profile.sh

learner-fast: venv
	FAST_REPORTS=learner FAST_STUDIES="$(STUDIES)" bash scripts/fast_profile.sh runs/learner-fast

atlas-fast: venv
	FAST_REPORTS=atlas FAST_STUDIES="$(STUDIES)" bash scripts/fast_profile.sh runs/atlas-fast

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
