#!/usr/bin/env bash
# Browser test dependencies: Debian's Chromium (apt) and the Python playwright package (.venv).
# Idempotent: installs only what is missing. Never runs `playwright install` (it downloads its
# own browser builds, which CI cannot fetch); the tests drive /usr/bin/chromium instead.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV_PY="${VENV_PY:-.venv/bin/python}"

if ! command -v /usr/bin/chromium >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q chromium
fi

if [ ! -x "$VENV_PY" ]; then
  echo "ci_browser_deps.sh: $VENV_PY not found (run 'make install' first)" >&2
  exit 1
fi
if ! "$VENV_PY" -c "import playwright.sync_api" >/dev/null 2>&1; then
  "$VENV_PY" -m pip install -q "playwright>=1.45"  # normally already there from .[dev]
fi

/usr/bin/chromium --version || true
"$VENV_PY" -c "import importlib.metadata as m; print('playwright', m.version('playwright'))"
