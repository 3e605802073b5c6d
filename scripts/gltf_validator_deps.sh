#!/usr/bin/env bash
# The Khronos glTF validator (npm gltf-validator, pinned in tools/gltf-validator/package-lock.json)
# for the glb export tests. Idempotent: `npm ci` only when it is not installed yet. Without Node
# it warns and succeeds (the validator test then skips, saying why); a failed install is an error.
set -euo pipefail
cd "$(dirname "$0")/../tools/gltf-validator"
if ! command -v node >/dev/null 2>&1 || ! command -v npm >/dev/null 2>&1; then
  echo "gltf_validator_deps.sh: node/npm not found: the glTF validator test will skip" >&2
  exit 0
fi
if [ ! -f node_modules/gltf-validator/package.json ]; then
  npm ci --no-audit --no-fund --loglevel=error
fi
node -e "console.log('gltf-validator', require('gltf-validator/package.json').version)"
