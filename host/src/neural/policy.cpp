// SPDX-License-Identifier: MIT
#include "nkd/neural/policy.h"

#include <algorithm>

namespace nkd {

NeuralChoice choose_neural(Task task, size_t primitives, int model_depth, int depth_override) {
  NeuralChoice c;
  const bool nn = task == Task::kNn;
  // docs/results/depth_study.md (Fig. 3 on the shared scenes): greedy tops from 2048 samples
  // represent the all-points VVH tree to depth 5 and the SAH tree over triangles to depth 4,
  // shallower than the paper's depth 6; the study has the figures.
  const int cap = nn ? 5 : 4;
  if (depth_override >= 0) {
    c.depth = std::min(depth_override, model_depth);
    c.reason =
        "--depth " + std::to_string(depth_override) +
        (depth_override > model_depth ? " (capped at the model's depth " + std::to_string(model_depth) + ")" : "");
    return c;
  }
  // docs/results/policy_study.md (nn, recursive inference, rerun 2026-12-21 with the fast
  // expansion): the checked hybrid's final cost is 0.82-0.99x the greedy builder's from 10K to 1M
  // points, but its top costs a fixed 15-20 ms (inference, check, populate). Below 300K points
  // that is 1.4-15x the greedy build on all points; from 300K on, 1.15-1.8x. The threshold keeps
  // the model where its fixed cost is below the build it replaces.
  // rt: 50K triangles, where the shared scenes start; not measured below that.
  const size_t small = nn ? 300000 : 50000;
  if (primitives < small) {
    c.neural = false;
    c.depth = std::min(model_depth, cap);
    c.reason = std::to_string(primitives) + " primitives < " + std::to_string(small) +
               ": a neural top's fixed cost (inference and check, about 15 ms) is more than the greedy build of so few "
               "(the greedy builder on every primitive instead" +
               (nn ? "; docs/results/policy_study.md, failure_study.md)" : ")");
    return c;
  }
  c.depth = std::min(model_depth, cap);
  c.reason = "depth " + std::to_string(c.depth) + " for " + std::to_string(primitives) + " primitives (" +
             (nn ? "VVH" : "SAH") + ": 2048 samples represent trees to depth " + std::to_string(cap) + " within " +
             (nn ? "0.1" : "5") + " %, docs/results/depth_study.md)";
  return c;
}

}  // namespace nkd
