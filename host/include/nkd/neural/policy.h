// SPDX-License-Identifier: MIT
// "Model no more than a scene needs": whether a neural top tree pays for a scene, and how deep.
#pragma once
#include <string>

#include "nkd/kdtree/pipeline.h"

namespace nkd {

struct NeuralChoice {
  bool neural = true;   ///< false: the greedy top builder is used instead
  int depth = 0;        ///< top-tree depth to infer
  std::string reason;   ///< one line, printed by nkd build
};

/// Policy from the primitive count and task. `depth_override` >= 0 forces the depth (and a
/// neural top). Depth caps from docs/results/depth_study.md (2048 samples represent VVH trees to
/// depth 5 and SAH trees over triangles to depth 4 on the shared scenes); the small-scene
/// thresholds (100K points, 50K triangles) follow the paper's note that small populations do not
/// pay (§6.1) and are not yet measured here.
NeuralChoice choose_neural(Task task, size_t primitives, int model_depth, int depth_override);

}  // namespace nkd
