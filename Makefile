# Two entry points for a fresh clone (see README):  make run  |  make test
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

# A CUDA build of torch already in the venv stops setup (results and code fingerprints are the CPU
# build's); ALLOW_CUDA_TORCH=1 keeps it anyway.
ALLOW_CUDA_TORCH ?=
TORCH_CPU := torch==2.13.0 --index-url https://download.pytorch.org/whl/cpu

.PHONY: help setup check-torch run status dry demo test test-fast bench publish clean

help:  ## list these targets
	@echo "make TARGET  (a fresh clone: make run, then make test)"
	@awk 'BEGIN {FS = ":.*## "} /^[a-z-]+:.*## / {printf "  make %-10s %s\n", $$1, $$2}' $(MAKEFILE_LIST)

setup: $(STAMP)  ## the venv in .venv: the project, its tests, DVC, export (50-80 s with pip's cache warm)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[test,pipeline,slurm,export]"
	@$(MAKE) --no-print-directory check-torch
	touch $(STAMP)

check-torch:  ## say whether the venv's torch is the CPU build the project expects (and what to do if not)
	@$(BIN)/python -c "import sys, torch; cuda = torch.version.cuda; print('torch', torch.__version__); \
	sys.exit(0 if not cuda or '$(ALLOW_CUDA_TORCH)' else \
	f'make setup: {sys.prefix} has the CUDA {cuda} build of torch {torch.__version__}; the project expects the '\
	f'CPU build (its results and run fingerprints are the CPU build\'s). Replace it:\n'\
	f'  $(BIN)/python -m pip install --force-reinstall --no-deps $(TORCH_CPU)\n'\
	f'then run make setup again (or keep it: make setup ALLOW_CUDA_TORCH=1)')"

run: setup  ## the quick study through DVC: train, evaluate, report (outputs/quick/batched/report.md)
	PATH="$(abspath $(BIN)):$$PATH" DVC_NO_ANALYTICS=1 $(BIN)/dvc repro

# A fresh clone has no dvc.lock (the first dvc repro writes it): plain `dvc status` then calls every
# dependency "modified", and `dvc repro --dry` stops at the first stage whose input an earlier stage
# makes (DVC 3.67 hashes a missing dependency in its run-cache probe, treeverse/dvc#9818). Both
# targets say it as it is there: nothing has run, so every stage will (docs/pipeline.md).
DVC := DVC_NO_ANALYTICS=1 PATH="$(abspath $(BIN)):$$PATH" $(BIN)/python -m dvc
N_STAGES = $(shell grep -cE '^  [a-z-]+:$$' dvc.yaml)

status:  ## what dvc repro would redo (dvc status; a fresh clone: one line, every stage)
	@if [ -f dvc.lock ]; then $(DVC) status; else echo "no dvc.lock: nothing has run here, so dvc repro runs all $(N_STAGES) stages of dvc.yaml (make dry lists their commands)"; fi

dry:  ## the commands dvc repro would run, without running them (a fresh clone: all of them)
	@if [ -f dvc.lock ]; then $(DVC) repro --dry; else $(DVC) repro --dry --force; fi

demo: setup  ## the arm and the reach task without training (a fixed controller, demo.mcap)
	$(BIN)/python -m armrepro.demo

test: setup  ## the whole test suite (CI runs this)
	$(BIN)/python -m pytest -q

test-fast: setup  ## the tests without the slow marker
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup  ## the arm and training benchmarks
	$(BIN)/python benchmarks/bench_arm.py
	$(BIN)/python benchmarks/bench_train.py

publish: setup  ## publish the paper-profile results into README.md
	$(BIN)/python -m armrepro.publish --profile paper --backend batched --readme README.md

clean:  ## remove the venv and build files
	rm -rf $(VENV) build src/*.egg-info .pytest_cache
