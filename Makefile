# heritage-nerf: every target installs what it needs first.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK := 1
# OpenMP threads must sleep, not spin, while waiting (see src/heritage_nerf/__init__.py)
export OMP_WAIT_POLICY ?= PASSIVE

.PHONY: install demo test test-all bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/python -m heritage_nerf.eval.lpips_weights fetch
	$(BIN)/python -m heritage_nerf.functional.native build
	touch $(STAMP)

DEMO_MINUTES ?= 3
# Train on the bundled lego sample for a few minutes on CPU, then evaluate it.
# runs/demo is the demo's own scratch run: a new demo replaces it.
demo: install
	rm -rf runs/demo
	$(BIN)/hnerf train --data samples/lego_100 --out runs/demo --preset fast --minutes $(DEMO_MINUTES)
	$(BIN)/hnerf eval --run runs/demo

# Every test except those marked slow (the default for CI).
test: install
	$(BIN)/python -m pytest -q -m "not slow" tests

test-all: install
	$(BIN)/python -m pytest -q tests

bench: install
	$(BIN)/python benchmarks/run.py

lint: install
	$(BIN)/python -m ruff check src tests

clean:
	rm -rf $(VENV) build runs .pytest_cache
