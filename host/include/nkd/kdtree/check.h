// SPDX-License-Identifier: MIT
// Pruning a top tree on the cost it leads to: the top's objective (Eq. 4 with every leaf at ci n)
// does not rank top trees as their expanded trees do (docs/results/neural_nn.md), so each split
// of a top tree is judged by what follows it: the cost of the top's split there with its best
// children below, against the greedy builder's subtree from that node on (the node as a top leaf,
// expanded). Bottom-up, the cheaper is kept at every node; pruning the root gives the greedy
// builder's tree. Judged on a subset of the primitives, as BuildRequest::check is.
#pragma once
#include <vector>

#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/cost.h"

namespace nkd {

struct TopCheck {
  KdTree top;                ///< the kept splits, leaves populated with the points
  double cost = 0;           ///< normalised Eq. 4 of `top` expanded on the points (the minimum found)
  double cost_unpruned = 0;  ///< the same for the given top tree, unpruned
  double cost_greedy = 0;    ///< the same for the root pruned: the greedy builder on the points
  size_t pruned = 0;         ///< inner nodes of the given top that became leaves (outermost only)
  /// The primitives each checked one stood for in the pricing: `scale` where the check rescaled
  /// (CheckPricing::kExpansion), 1 where its trees were priced as they stand.
  double scale = 1;
};

/// `top` with every node marked in `leaf` (one flag per node) made a leaf, the nodes below it
/// dropped; pre-order kept, leaves empty (populate_points fills them).
KdTree prune_at(const KdTree& top, const std::vector<char>& leaf);

/// Prunes `top` (any tree of the point layout; its leaves are ignored) against greedy expansion
/// on `points`, expanded with `expand` as expand_leaves_points does: expanding the returned top
/// on the same points gives a tree of exactly `cost` (up to rounding). Ties keep the split.
/// `scale` > 1: `points` are a subsample, each standing for `scale` primitives of the set the top
/// will be built on. A subsample's greedy trees are then priced as the full set's would be
/// (docs/results/check_density.md): its nodes are split as nodes of scale times their count are
/// (GreedyOptions::count_scale), and under the VVH each of its leaves costs what the fitted
/// expansion term (leaf_term.h, LeafTerm::fitted_vvh) says a leaf of scale times its count
/// costs once expanded, not ci n: at full density that leaf is a subtree. `cost` is then that
/// estimate, normalised by ci scale n (the final tree's normalisation), not exact.
/// With expand.search kSurface the costs are the surface VVH's (build_svh.h surface_node_costs,
/// `points` the query sample, r = expand.surface_radius or estimated from them), so the check
/// judges the tops on the cost the surface expansion minimises; TopCheck's costs are then those.
TopCheck check_top_points(const KdTree& top, const std::vector<Vec3>& points, const CostModel& cm,
                          const GreedyOptions& expand, double scale = 1);

/// The same for an rt top over triangles: judged on the mesh triangles `subset` (ids, ascending,
/// unique), each node's greedy subtree built over the subset's triangles reaching it (clipped to
/// its cell) as expand_leaves_triangles builds a leaf, in the root box `world` (the final tree's).
/// Expanding the returned top (populated with the subset) on the subset gives a tree of exactly
/// `cost`, when `scale` is 1: the subset's trees priced as they stand.
/// `scale` > 1 (the SAH): each subset triangle stands for `scale` of the mesh the top will be built
/// on. The subset's trees then stop at buckets of kDefaultBucket triangles, and each leaf costs
/// what the fitted SAH expansion term (LeafTerm::fitted_sah, its tight box the leaf's triangles
/// clipped to its cell) says a leaf of scale times its count costs once expanded; `cost` is that
/// estimate, normalised by ci scale n, not exact (docs/results/rt_check.md measures both).
TopCheck check_top_triangles(const KdTree& top, const Mesh& mesh, const std::vector<uint32_t>& subset,
                             const Bounds& world, const CostModel& cm, const GreedyOptions& expand,
                             double scale = 1);

}  // namespace nkd
