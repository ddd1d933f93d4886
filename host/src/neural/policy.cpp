// SPDX-License-Identifier: MIT
#include "nkd/neural/policy.h"

#include <algorithm>

namespace nkd {

NeuralChoice choose_neural(Task task, size_t primitives, int model_depth, int depth_override) {
  NeuralChoice c;
  const bool nn = task == Task::kNn;
  const int cap = nn ? 5 : 6;  // Fig. 3: deeper trees are not represented by 2048 samples
  if (depth_override >= 0) {
    c.depth = std::min(depth_override, model_depth);
    c.reason = "--depth " + std::to_string(depth_override) + (depth_override > model_depth ? " (capped at the model's depth " + std::to_string(model_depth) + ")" : "");
    return c;
  }
  const size_t small = nn ? 100000 : 50000;
  if (primitives < small) {
    c.neural = false;
    c.depth = std::min(model_depth, cap);
    c.reason = std::to_string(primitives) + " primitives < " + std::to_string(small) +
               ": a neural top does not pay for so few (greedy top instead)";
    return c;
  }
  c.depth = std::min(model_depth, cap);
  c.reason = "depth " + std::to_string(c.depth) + " for " + std::to_string(primitives) + " primitives (" +
             (nn ? "VVH" : "SAH") + ": 2048 samples represent trees to depth " + std::to_string(cap) + ")";
  return c;
}

}  // namespace nkd
