// SPDX-License-Identifier: MIT
// The final cost split where the top tree ends (split_at_top, BuildReport::final_split): its parts
// add up to the expanded tree's cost and to the populated top's, for points and triangles.
#include <gtest/gtest.h>

#include "nkd/core/error.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/pipeline.h"
#include "test_support.h"

using namespace nkd;

namespace {
size_t nonempty_leaves(const KdTree& t) {
  size_t n = 0;
  for (const KdNode& nd : t.nodes) n += nd.is_leaf() && nd.count() > 0;
  return n;
}
}  // namespace

TEST(SplitAtTop, PartsAddUpToTheExpandedAndTheTopCostForPoints) {
  std::vector<Vec3> pts = sample_surface_area_weighted(test::random_triangles(300, 9, 0.05f), 20000, 4);
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 4;
  BuildReport r = run_build_points(pts, req);
  CostModel cm(req.cost, r.tree.bounds);
  const TopCostSplit& s = r.final_split;
  double final_cost = tree_cost(r.tree, cm, pts.size()).cost, top_cost = tree_cost(r.top, cm, pts.size()).cost;
  EXPECT_NEAR(s.inner + s.expanded, final_cost, 1e-9 * final_cost);
  EXPECT_NEAR(s.inner + s.as_leaves, top_cost, 1e-9 * top_cost);
  EXPECT_NEAR((s.inner + s.expanded) / (req.cost.cost_intersect * pts.size()), r.final_cost, 1e-12);
  ASSERT_EQ(s.per_primitive.size(), nonempty_leaves(r.top));
  // 20000 points in 16 leaves: every leaf is split further, so each costs less than as a leaf.
  for (double e : s.per_primitive) EXPECT_LT(e, 1.0);
  EXPECT_LT(s.expanded, s.as_leaves);
  // The node costs tree_cost returns give the same split; another tree's are refused.
  std::vector<double> costs;
  tree_cost(r.tree, cm, pts.size(), &costs);
  TopCostSplit again = split_at_top(r.tree, r.top, cm, &costs);
  EXPECT_EQ(again.inner, s.inner);
  EXPECT_EQ(again.expanded, s.expanded);
  EXPECT_EQ(again.per_primitive, s.per_primitive);
  costs.pop_back();
  EXPECT_THROW(split_at_top(r.tree, r.top, cm, &costs), InvalidArgument);
}

TEST(SplitAtTop, LeafBoundsFromThePopulationEqualTheGatheredOnes) {
  // The pipeline passes the bounds populate_points finds in its pass; gathering each leaf's points
  // again must give the same boxes, bit for bit (min and max are exact).
  std::vector<Vec3> pts = sample_surface_area_weighted(test::random_triangles(300, 5, 0.05f), 300000, 7);
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 5;
  BuildReport r = run_build_points(pts, req);
  CostModel cm(req.cost, r.tree.bounds);
  TopCostSplit gathered = split_at_top(r.tree, r.top, cm, nullptr, &pts);
  ASSERT_EQ(gathered.leaves.size(), r.final_split.leaves.size());
  size_t nonempty = 0;
  for (size_t k = 0; k < gathered.leaves.size(); ++k) {
    const Bounds &a = gathered.leaves[k].tight, &b = r.final_split.leaves[k].tight;
    nonempty += !a.is_empty();
    for (int ax = 0; ax < 3; ++ax) {
      EXPECT_EQ(a.lo[ax], b.lo[ax]) << "leaf " << k;
      EXPECT_EQ(a.hi[ax], b.hi[ax]) << "leaf " << k;
    }
  }
  EXPECT_GT(nonempty, 16u);
  std::vector<Bounds> wrong(r.top.nodes.size() + 1);
  EXPECT_THROW(split_at_top(r.tree, r.top, cm, nullptr, &pts, &wrong), InvalidArgument);
}

TEST(SplitAtTop, AnUnexpandedTreeCostsItsLeavesAsLeaves) {
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 3;
  BuildReport r = run_build_points(test::clustered_points(5000, 2), req);
  CostModel cm(req.cost, r.top.bounds);
  TopCostSplit s = split_at_top(r.top, r.top, cm);
  EXPECT_DOUBLE_EQ(s.expanded, s.as_leaves);
  for (double e : s.per_primitive) EXPECT_DOUBLE_EQ(e, 1.0);
  req.expand = false;  // stopped after populating: no split reported
  EXPECT_TRUE(run_build_points(test::clustered_points(5000, 2), req).final_split.per_primitive.empty());
}

TEST(SplitAtTop, TrianglesMayStraddleBelowTheTop) {
  Scene scene;
  scene.mesh = test::random_triangles(2000, 3, 0.08f);
  BuildRequest req = make_request(Task::kRt, Builder::kGreedy);
  req.depth = 3;
  BuildReport r = run_build(scene, req);
  CostModel cm(req.cost, r.tree.bounds);
  double final_cost = tree_cost(r.tree, cm, scene.mesh.triangle_count()).cost;
  EXPECT_NEAR(r.final_split.inner + r.final_split.expanded, final_cost, 1e-9 * final_cost);
  EXPECT_EQ(r.final_split.per_primitive.size(), nonempty_leaves(r.top));
  // The leaves' tight boxes (a clip of every reference) only when asked for, the tree the same.
  for (const auto& l : r.final_split.leaves) EXPECT_TRUE(l.tight.is_empty());
  req.leaf_tight = true;
  BuildReport t = run_build(scene, req);
  ASSERT_EQ(t.tree.nodes.size(), r.tree.nodes.size());
  EXPECT_EQ(t.final_cost, r.final_cost);
  for (const auto& l : t.final_split.leaves) {
    EXPECT_EQ(l.tight.is_empty(), l.count == 0);
    if (l.count == 0) continue;
    for (int a = 0; a < 3; ++a) {
      EXPECT_GE(l.tight.lo[a], l.box.lo[a]);
      EXPECT_LE(l.tight.hi[a], l.box.hi[a]);
    }
  }
}

TEST(SplitAtTop, RefusesATreeThatDoesNotStartWithTheTop) {
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 3;
  BuildReport r = run_build_points(test::clustered_points(5000, 2), req);
  CostModel cm(req.cost, r.tree.bounds);
  KdTree moved = r.top;
  moved.nodes[0].split = 0.5f * (moved.nodes[0].split + moved.bounds.lo[moved.nodes[0].axis]);
  EXPECT_THROW(split_at_top(r.tree, moved, cm), InvalidArgument);
  KdTree recounted = r.top;
  for (KdNode& nd : recounted.nodes)
    if (nd.is_leaf() && nd.count() > 0) {
      nd.b -= 1;
      break;
    }
  EXPECT_THROW(split_at_top(r.tree, recounted, cm), InvalidArgument);
}
