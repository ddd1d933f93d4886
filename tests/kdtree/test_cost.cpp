// SPDX-License-Identifier: MIT
// Eq. 4 with SAH (Eq. 5) and VVH (Eq. 6) on hand-built trees, against values worked out by hand;
// the VVH against the sampled work of uniform queries.
#include <gtest/gtest.h>

#include "nkd/core/error.h"
#include "nkd/core/rng.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/cost.h"
#include "nkd/kdtree/populate.h"

using namespace nkd;

namespace {
KdTree one_split(float pos, uint32_t nl, uint32_t nr) {
  KdTree t;
  t.bounds = {Vec3(0), Vec3(1)};
  KdNode root;
  root.axis = 0;
  root.split = pos;
  root.a = 2;
  KdNode l, r;
  l.a = 0, l.b = nl;
  r.a = nl, r.b = nr;
  t.nodes = {root, l, r};
  t.prim_indices.resize(nl + nr);
  return t;
}
CostParams params(CostKind k, double r = 0) {
  CostParams p;
  p.kind = k;
  p.radius = r;
  return p;
}
}  // namespace

TEST(TreeCost, SahOneSplitMatchesHandValue) {
  // SA(root) = 6, SA(left [0,.25]) = 3, SA(right) = 5: C = 1.2 + 3/6 * 1 + 5/6 * 3 = 4.2.
  KdTree t = one_split(0.25f, 1, 3);
  TreeCost c = tree_cost(t, CostModel(params(CostKind::kSah), t.bounds), 4);
  EXPECT_NEAR(c.cost, 4.2, 1e-6);
  EXPECT_NEAR(c.normalised, 4.2 / 4, 1e-6);
}

TEST(TreeCost, VvhOneSplitMatchesHandValue) {
  KdTree t = one_split(0.25f, 1, 3);
  // r = 0: volumes 1, .25, .75: C = 1.2 + .25 + 2.25 = 3.7.
  EXPECT_NEAR(tree_cost(t, CostModel(params(CostKind::kVvh, 0), t.bounds), 4).cost, 3.7, 1e-6);
  // r = .1: V = 1.2^3 = 1.728, left .45*1.44 = .648, right .95*1.44 = 1.368: C = 1.2 + .375 + 2.375.
  EXPECT_NEAR(tree_cost(t, CostModel(params(CostKind::kVvh, 0.1), t.bounds), 4).cost, 3.95, 1e-6);
}

TEST(TreeCost, RadiusIsInNormalisedUnits) {
  // The same tree scaled by 10 has the same VVH cost when r is given in root units.
  KdTree t = one_split(0.25f, 1, 3);
  KdTree s = one_split(2.5f, 1, 3);
  s.bounds = {Vec3(0), Vec3(10)};
  double a = tree_cost(t, CostModel(params(CostKind::kVvh, 0.1), t.bounds), 4).cost;
  double b = tree_cost(s, CostModel(params(CostKind::kVvh, 0.1), s.bounds), 4).cost;
  EXPECT_NEAR(a, b, 1e-5);
}

TEST(TreeCost, SahTwoLevelsMatchesHandValue) {
  // root x = .5; left child y = .5 with leaves (2, 1); right leaf 1.
  // C(left) = 1.2 + 2.5/4 * 2 + 2.5/4 * 1 = 3.075; C = 1.2 + 4/6 * 3.075 + 4/6 * 1 = 3.916667.
  KdTree t;
  t.bounds = {Vec3(0), Vec3(1)};
  KdNode root, left, ll, lr, r;
  root.axis = 0, root.split = 0.5f, root.a = 4;
  left.axis = 1, left.split = 0.5f, left.a = 3;
  ll.a = 0, ll.b = 2;
  lr.a = 2, lr.b = 1;
  r.a = 3, r.b = 1;
  t.nodes = {root, left, ll, lr, r};
  t.prim_indices.resize(4);
  EXPECT_EQ(check_structure(t), "");
  EXPECT_NEAR(tree_cost(t, CostModel(params(CostKind::kSah), t.bounds), 4).cost, 1.2 + 4.0 / 6 * 3.075 + 4.0 / 6, 1e-6);
}

TEST(TreeCost, PointsAreCountedByTheLayoutRule) {
  // A point on the plane goes right.
  KdTree t = one_split(0.5f, 0, 0);
  std::vector<Vec3> pts = {Vec3(0.1f, 0.5f, 0.5f), Vec3(0.5f, 0.5f, 0.5f), Vec3(0.9f, 0.1f, 0.1f)};
  KdTree p = populate_points(t, pts);
  EXPECT_EQ(p.nodes[1].count(), 1u);
  EXPECT_EQ(p.nodes[2].count(), 2u);
}

TEST(TreeCost, StraddlingTriangleCountsOnBothSides) {
  KdTree t = one_split(0.5f, 0, 0);
  Mesh m;
  m.positions = {Vec3(0.2f, 0.2f, 0.5f), Vec3(0.8f, 0.2f, 0.5f), Vec3(0.5f, 0.8f, 0.5f),   // straddles
                 Vec3(0.1f, 0.1f, 0.1f), Vec3(0.2f, 0.1f, 0.1f), Vec3(0.1f, 0.2f, 0.1f)};  // left only
  m.triangles = {UVec3(0, 1, 2), UVec3(3, 4, 5)};
  CostModel cm(params(CostKind::kSah), t.bounds);
  TreeCost c = tree_cost_with_mesh(t, cm, m);
  EXPECT_EQ(c.references, 3u);
  EXPECT_EQ(c.primitives, 2u);
  // left [0,.5]: SA 4, right SA 4: C = 1.2 + 4/6*2 + 4/6*1 = 3.2
  EXPECT_NEAR(c.cost, 3.2, 1e-6);
}

TEST(TreeCost, DegenerateParentGivesUnitWeights) {
  // All points identical: the root box is a point, both children the same point: w = 1.
  KdTree t = one_split(0.5f, 1, 1);
  t.bounds = {Vec3(0.5f), Vec3(0.5f)};
  EXPECT_NEAR(tree_cost(t, CostModel(params(CostKind::kSah), t.bounds), 2).cost, 1.2 + 2, 1e-9);
}

TEST(TreeCost, VvhIsTheMeanWorkOfUniformQueries) {
  // Eq. 4 with VVH weights is the expected work of a query uniform in the root box expanded by r
  // (ct per inner node, ci per point of each leaf whose expanded box holds it): sampled here on a
  // greedy tree, with an r large enough that the expanded boxes overlap a lot.
  std::vector<Vec3> pts;
  Rng rng(5);
  for (int i = 0; i < 4000; ++i)
    pts.push_back(Vec3(float(rng.uniform()), float(rng.uniform() * rng.uniform()), float(0.3 * rng.uniform())));
  for (double radius : {1e-4, 0.02}) {
    CostModel cm(params(CostKind::kVvh, radius), bounds_of(pts));
    KdTree t = build_greedy_points(pts, cm.params, GreedyOptions{});
    const double want = tree_cost(t, cm, pts.size()).cost;
    const Vec3 lo = t.bounds.lo - Vec3(float(cm.radius_world)),
               ext = t.bounds.hi - t.bounds.lo + Vec3(float(2 * cm.radius_world));
    double sum = 0;
    const int n = 200000;
    for (int k = 0; k < n; ++k) {
      Vec3 q = lo + Vec3(float(rng.uniform()), float(rng.uniform()), float(rng.uniform())) * ext;
      sum += vvh_query_work(t, cm, q);
    }
    EXPECT_NEAR(sum / n, want, 0.005 * want) << radius;
  }
  CostModel cm(params(CostKind::kVvh, 0.0), bounds_of(pts));
  EXPECT_EQ(vvh_query_work(KdTree{}, cm, Vec3(0)), 0.0);
  EXPECT_THROW(vvh_query_work(KdTree{}, CostModel(params(CostKind::kSah), bounds_of(pts)), Vec3(0)), InvalidArgument);
}
