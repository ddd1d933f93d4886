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
/// thresholds: 300K points from docs/results/policy_study.md (below it the neural hybrid builds
/// slower than the greedy builder and is not reliably cheaper), 50K triangles after the paper's
/// note that small populations do not pay (§6.1), not measured below the shared scenes' sizes.
NeuralChoice choose_neural(Task task, size_t primitives, int model_depth, int depth_override);

/// The neural nn builder checks its top tree against the greedy top on the same samples by the
/// cost of both on this many of the points (populated and expanded; BuildRequest::verify) and
/// keeps the cheaper: the model's top tree is used only where it pays. 32768 points predict the
/// final-cost order of the two tops on the shared scenes and cost about 5-10 % of a 1M-point build
/// (docs/results/neural_nn.md, the "checked" columns). 0 (--verify 0) turns the check off.
constexpr size_t kVerifyPointsNn = 32768;

}  // namespace nkd
