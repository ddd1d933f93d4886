// SPDX-License-Identifier: MIT
// The optimal reference ("oracle"): the exact minimum of Eq. 4 over a candidate set, by full
// recursion with memoisation and branch-and-bound. The ceiling against which the greedy and neural
// top trees are measured. Candidates per node: `bins` uniform planes per axis over the node box,
// plus the greedy (locally optimal) split of each axis, so the greedy top tree is always in the
// search space and oracle cost <= greedy cost; with `exhaustive`, every point coordinate on both
// sides (for tiny inputs: M <= 64, depth <= 3). Every node may also stay a leaf (Eq. 4's min).
#pragma once
#include <cstdint>
#include <vector>

#include "nkd/kdtree/cost.h"

namespace nkd {

struct OracleOptions {
  int depth = 4;                ///< maximum depth of the top tree (1..6)
  int bins = 16;                ///< uniform candidates per axis (16..32 in the issue's range)
  bool exhaustive = false;      ///< every point coordinate instead of bins (tiny inputs only)
  bool complete = false;        ///< no leaves above `depth` where a split exists (complete tops)
  size_t memo_limit = 1 << 22;  ///< entries before the memo stops growing
};

struct OracleResult {
  KdTree tree;
  double cost = 0;  ///< optimal C(root) on the input points
  double ms = 0;    ///< wall time
  uint64_t nodes_evaluated = 0;
  uint64_t memo_hits = 0;
};

/// Optimal top tree of at most opt.depth levels over `points` inside `box`.
OracleResult build_oracle(const std::vector<Vec3>& points, const Bounds& box, const CostModel& cm,
                          const OracleOptions& opt);

}  // namespace nkd
