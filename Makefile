# heritage-nerf: every target installs what it needs first.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
export PIP_DISABLE_PIP_VERSION_CHECK := 1
# OpenMP threads must sleep, not spin, while waiting (see src/heritage_nerf/__init__.py)
export OMP_WAIT_POLICY ?= PASSIVE

.PHONY: install browser-deps gltf-validator server-deps serve demo demo-train test test-all bench lint clean

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q -e '.[dev]'
	$(BIN)/python -m heritage_nerf.eval.lpips_weights fetch
	$(BIN)/python -m heritage_nerf.functional.native build
	touch $(STAMP)

# The real-browser tests drive Debian's Chromium (apt) with playwright (in .[dev]). Without root or
# sudo the install is skipped with a warning (those tests then skip, saying why); in CI (CI=true)
# a failed install is an error.
browser-deps: install
	@bash scripts/ci_browser_deps.sh || { if [ "$${CI:-}" = "true" ]; then exit 1; fi; \
	  echo "warning: Chromium not installed: the browser tests will skip (see scripts/ci_browser_deps.sh)" >&2; }

# The Khronos glTF validator (npm, pinned in tools/gltf-validator) for the glb export test;
# without Node it warns and the test skips.
gltf-validator:
	@bash scripts/gltf_validator_deps.sh

# The server tests start Debian's redis-server (apt); without root or sudo the install is skipped with
# a warning (the Redis tests then skip, saying why); in CI (CI=true) a failed install is an error.
server-deps:
	@bash scripts/ci_server_deps.sh || { if [ "$${CI:-}" = "true" ]; then exit 1; fi; \
	  echo "warning: redis-server, nginx or caddy not installed: their tests will skip (see scripts/ci_server_deps.sh)" >&2; }

DEMO_MINUTES ?= 3
DEMO_PORT ?= 8000
# Train on the bundled lego sample for a few minutes on CPU, evaluate it, bake the asset and
# serve the viewer on it (Ctrl-C stops the server). runs/demo and runs/demo-asset are the demo's
# own scratch directories: a new demo replaces them.
demo: demo-train
	$(BIN)/hnerf view runs/demo-asset --port $(DEMO_PORT)

# The platform (web API + a job worker) on ./heritage-data; Ctrl-C stops it (docs/server.md).
serve: install
	$(BIN)/hnerf serve --port $(DEMO_PORT)

# Everything of the demo but the server.
demo-train: install
	rm -rf runs/demo runs/demo-asset
	$(BIN)/hnerf train --data samples/lego_100 --out runs/demo --preset fast --minutes $(DEMO_MINUTES)
	$(BIN)/hnerf eval --run runs/demo
	$(BIN)/hnerf bake --run runs/demo --out runs/demo-asset
	@echo "baked asset: runs/demo-asset"

# Every test except those marked slow (the default for CI).
test: install browser-deps gltf-validator server-deps
	$(BIN)/python -m pytest -q -m "not slow" --durations=25 tests

test-all: install browser-deps gltf-validator server-deps
	$(BIN)/python -m pytest -q tests

bench: install
	$(BIN)/python benchmarks/run.py

# ruff, then the dependency audit (pip-audit, npm audit): skipped with a message where the advisory
# data cannot be reached (offline), so lint still passes there (scripts/audit_deps.py).
lint: install
	$(BIN)/python -m ruff check src tests
	$(BIN)/python scripts/audit_deps.py

clean:
	rm -rf $(VENV) build runs .pytest_cache
