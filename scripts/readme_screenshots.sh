#!/usr/bin/env bash
# Regenerate the README's screenshots from a real capture: the 11 shared sceaux castle photos
# processed at the defaults through the web app (tests/app/test_first_capture_journey.py), which
# saves docs/images/first-capture-training.png (the job page mid-training) and
# docs/images/first-capture-viewer.png (the finished viewer). About 15 minutes on 2 cores; needs
# ../shared/datasets (or $HNERF_SHARED) and Chromium (make browser-deps).
#   bash scripts/readme_screenshots.sh            # on a machine of its own
#   HNERF_JOURNEY_SLACK=3 bash scripts/readme_screenshots.sh   # beside other work
set -euo pipefail
cd "$(dirname "$0")/.."
make install >/dev/null
HNERF_APP_SCREENSHOTS="$PWD/docs/images" .venv/bin/python -m pytest -q -s -m slow \
  tests/app/test_first_capture_journey.py
ls -l docs/images/first-capture-*.png
