#!/usr/bin/env bash
# Platform server test dependencies from Debian (apt): redis-server, which the Redis scale-out
# tests start on 127.0.0.1 on a free port; nginx-light and caddy, the reverse proxies that
# tests/app/test_public_proxy.py runs in front of hnerf serve (docs/deploy.md's configurations).
# Idempotent: installs only what is missing.
set -euo pipefail

missing=()
command -v redis-server >/dev/null 2>&1 || missing+=(redis-server)
command -v nginx >/dev/null 2>&1 || [ -x /usr/sbin/nginx ] || missing+=(nginx-light)
command -v caddy >/dev/null 2>&1 || missing+=(caddy)
if [ "${#missing[@]}" -gt 0 ]; then
  SUDO=""
  if [ "$(id -u)" -ne 0 ]; then SUDO="sudo"; fi
  export DEBIAN_FRONTEND=noninteractive
  $SUDO apt-get update -q
  # the packages' own services are not wanted (the tests start their own on free ports)
  $SUDO apt-get install -y -q "${missing[@]}"
  for s in nginx caddy; do $SUDO systemctl disable --now "$s" >/dev/null 2>&1 || true; done
fi
redis-server --version
{ command -v nginx >/dev/null 2>&1 && nginx -v; } || /usr/sbin/nginx -v
caddy version
