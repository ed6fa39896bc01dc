# Two entry points for a fresh clone (see README):  make run  |  make test
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: setup run demo test test-fast bench publish clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --upgrade pip
	$(BIN)/python -m pip install -e ".[test,pipeline,slurm,export]"
	$(BIN)/python -c "import torch; assert not torch.version.cuda, 'expected the CPU build of torch'; print('torch', torch.__version__)"
	touch $(STAMP)

run: setup
	PATH="$(abspath $(BIN)):$$PATH" DVC_NO_ANALYTICS=1 $(BIN)/dvc repro

demo: setup
	$(BIN)/python -m armrepro.demo

test: setup
	$(BIN)/python -m pytest -q

test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

bench: setup
	$(BIN)/python benchmarks/bench_arm.py
	$(BIN)/python benchmarks/bench_train.py

publish: setup
	$(BIN)/python -m armrepro.publish --profile paper --backend batched --readme README.md

clean:
	rm -rf $(VENV) build src/*.egg-info .pytest_cache
