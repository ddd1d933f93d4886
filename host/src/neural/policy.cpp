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
  // docs/results/policy_study.md (nn, recursive inference): below about 300K points the hybrid
  // with a neural top (checked, the default) builds slower than the greedy builder on all points
  // (inference and check dominate) and its final cost is not reliably lower; from 300K on the
  // model's top alone builds faster, the checked one from 1M.
  // rt: 50K triangles, where the shared scenes start; not measured below that.
  const size_t small = nn ? 300000 : 50000;
  if (primitives < small) {
    c.neural = false;
    c.depth = std::min(model_depth, cap);
    c.reason = std::to_string(primitives) + " primitives < " + std::to_string(small) +
               ": a neural top does not pay for so few (the greedy builder on every primitive instead" +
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
