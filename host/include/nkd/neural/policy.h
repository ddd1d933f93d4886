// SPDX-License-Identifier: MIT
// "Model no more than a scene needs": whether a neural top tree pays for a scene, and how deep.
#pragma once
#include <limits>
#include <string>

#include "nkd/kdtree/pipeline.h"

namespace nkd {

struct NeuralChoice {
  /// false: the greedy builder on every primitive ("full") is used instead. A greedy top over
  /// the samples was the fallback before; it cost more than the full build on clustered and
  /// power-law sets below the threshold (docs/results/failure_study.md).
  bool neural = true;
  int depth = 0;       ///< top-tree depth to infer
  std::string reason;  ///< one line, printed by nkd build
};

/// Policy from the primitive count and task. `depth_override` >= 0 forces the depth (and a
/// neural top). Depth caps from docs/results/depth_study.md (2048 samples represent VVH trees to
/// depth 5 and SAH trees over triangles to depth 4 on the shared scenes); the small-scene
/// thresholds: 300K points from docs/results/policy_study.md (below it the neural top's fixed
/// cost exceeds the greedy build on all points it replaces), 50K triangles after the paper's
/// note that small populations do not pay (§6.1), not measured below the shared scenes' sizes.
NeuralChoice choose_neural(Task task, size_t primitives, int model_depth, int depth_override);

/// The neural nn builder checks its top tree on this many of the points (BuildRequest::check,
/// check.h): each split is kept only where it costs less, populated and expanded, than the greedy
/// builder's subtree from its node. Priced as the full set's (CheckPricing::kExpansion), 8192
/// points end within the noise of 16384-32768 on 28 hard cases at 1M-2M points, at a quarter of
/// their time (docs/results/check_density.md; check_study.md for the sample pricing). 0
/// (--check 0) turns the check off.
constexpr size_t kCheckPointsNn = 8192;

/// A check on every point (`--check all`, Python check="all"): the best pruning of the top, exact;
/// on 48 draws of 6 synthetic sets it always beat the greedy builder on all points (0.934-0.994x)
/// where the 8192-point check ended above it on 9 (above 1.02x on 3), at about 5x the default build's time
/// (docs/results/draw_study.md). Any count at or above the point count means the same.
constexpr long long kCheckEveryPoint = std::numeric_limits<long long>::max();

}  // namespace nkd
