#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Sets everything up (scripts/setup.sh) and runs the main job on the bundled default scene:
# the scene summary, then the top tree + populate + greedy expansion for nearest-neighbour (VVH)
# and ray tracing (SAH), each beside the greedy builder on all primitives. Pass --json for JSON.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh build
scene=data/koala_scan.glb
build/bin/nkd info "$scene" "$@"
for task in nn rt; do
  for builder in greedy full; do
    build/bin/nkd build "$scene" --task "$task" --builder "$builder" "$@"
  done
done
