#!/usr/bin/env bash
# SPDX-License-Identifier: MIT
# Sets everything up (scripts/setup.sh) and runs the main job on the bundled default scene: the
# scene summary, then per task the neural top (when models/ has a model for it), the greedy top on
# the same samples and the greedy builder on all primitives; then a path-traced image through the
# hybrid BVH (neural SAH top, Embree leaves) and through Embree's build of the whole scene, with
# ray times per bounce. Extra arguments (e.g. --json) are passed to every nkd call.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh build
scene=data/koala_scan.glb
build/bin/nkd info "$scene" "$@"
for task in nn rt; do
  model=models/nn_vvh_d5.nkdm
  [ "$task" = rt ] && model=models/rt_sah_d4.nkdm
  if [ -f "$model" ]; then
    build/bin/nkd build "$scene" --task "$task" --builder neural --model "$model" "$@"
  else
    echo "demo: no $model; skipping the neural top for $task" >&2
  fi
  for builder in greedy full; do
    build/bin/nkd build "$scene" --task "$task" --builder "$builder" "$@"
  done
done
for builder in neural full; do
  build/bin/nkd render "$scene" --builder "$builder" --out "build/render_koala_$builder.png" "$@"
done
