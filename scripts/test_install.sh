#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Installs the configured build into a fresh prefix and builds and runs the stand-alone consumer
# (examples/consumer: find_package(nkd), nkd::core and nkd::rt), as another project would.
# Usage: scripts/test_install.sh [build dir, default build]
set -euo pipefail
cd "$(dirname "$0")/.."
b=${1:-build}
prefix=$(mktemp -d)
consumer=$(mktemp -d)
trap 'rm -rf "$prefix" "$consumer"' EXIT
cmake --install "$b" --prefix "$prefix" >/dev/null
cmake -S examples/consumer -B "$consumer" -DCMAKE_PREFIX_PATH="$prefix" -DCMAKE_BUILD_TYPE=Release >/dev/null
cmake --build "$consumer" -j "$(nproc)" >/dev/null
NKD_MODEL_DIR="$prefix/share/nkd/models" "$consumer/nkd_consumer"  # the facade finds the installed models
# The installed command line finds its model under its own prefix (the kernels are embedded).
(cd "$consumer" && "$prefix/bin/nkd" build "$OLDPWD/data/koala_scan.glb" --task nn --builder neural --points 20000 --depth 4 \
   --json > nkd_build.json) && grep -q '"used": true' "$consumer/nkd_build.json" &&
  grep -q "\"model\": \"$prefix/share/nkd/models/" "$consumer/nkd_build.json"
echo "install: consumer built against $prefix and passed; the installed nkd used $(grep -o '"model": "[^"]*"' "$consumer/nkd_build.json")"
