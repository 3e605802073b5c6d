#!/usr/bin/env bash
# Platform server test dependency: Debian's redis-server (apt), which the Redis scale-out tests
# start on 127.0.0.1 on a free port. Idempotent: installs only when missing.
set -euo pipefail

if ! command -v redis-server >/dev/null 2>&1; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  $SUDO apt-get install -y -q redis-server
fi
redis-server --version
