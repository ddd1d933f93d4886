// SPDX-License-Identifier: MIT
// Oracle: never above the greedy top tree of the same depth; equal to exhaustive brute force on
// tiny inputs; valid trees whose cost is what it reports.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/build_oracle.h"
#include "test_support.h"

using namespace nkd;

namespace {
// Plain exhaustive recursion: every coordinate on both sides, every axis, leaf option everywhere
// (complete: only where no split exists, and at depth 0); leaves at the top leaf term of cm.
double brute_force(const std::vector<Vec3>& p, const std::vector<uint32_t>& ids, const Bounds& box, int k,
                   const CostModel& cm, bool complete = false) {
  Bounds tight;
  for (uint32_t i : ids) tight.grow(p[i]);
  const double leaf = cm.top_leaf_cost(double(ids.size()), box, tight);
  if (k == 0 || ids.empty()) return leaf;
  double best = complete ? std::numeric_limits<double>::infinity() : leaf;
  double m = cm.measure(box);
  for (int a = 0; a < 3; ++a) {
    for (uint32_t i : ids) {
      for (float s : {p[i][a], std::nextafter(p[i][a], INFINITY)}) {
        if (!(s > box.lo[a] && s < box.hi[a])) continue;
        std::vector<uint32_t> l, r;
        for (uint32_t j : ids) (p[j][a] < s ? l : r).push_back(j);
        double c = cm.params.cost_traversal +
                   measure_ratio(cm.measure(box.left_of(a, s)), m) *
                       brute_force(p, l, box.left_of(a, s), k - 1, cm, complete) +
                   measure_ratio(cm.measure(box.right_of(a, s)), m) *
                       brute_force(p, r, box.right_of(a, s), k - 1, cm, complete);
        best = std::min(best, c);
      }
    }
  }
  return std::isinf(best) ? leaf : best;
}
CostParams cost(CostKind k) {
  CostParams c;
  c.kind = k;
  c.radius = 1e-2;
  return c;
}
}  // namespace

TEST(Oracle, EqualsExhaustiveBruteForceOnTinyInputs) {
  for (CostKind kind : {CostKind::kSah, CostKind::kVvh}) {
    for (uint64_t seed = 1; seed <= 6; ++seed) {
      auto pts = test::clustered_points(7, seed);
      Bounds box = bounds_of(pts);
      CostModel cm(cost(kind), box);
      std::vector<uint32_t> ids(pts.size());
      for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
      for (int depth : {1, 2, 3}) {
        OracleOptions o;
        o.depth = depth;
        o.exhaustive = true;
        OracleResult r = build_oracle(pts, box, cm, o);
        double bf = brute_force(pts, ids, box, depth, cm);
        EXPECT_NEAR(r.cost, bf, 1e-9 * bf) << "seed " << seed << " depth " << depth;
        EXPECT_NEAR(tree_cost(r.tree, cm, pts.size()).cost, r.cost, 1e-9 * r.cost);
        EXPECT_EQ(test::check_point_tree(r.tree, pts), "");
        EXPECT_LE(r.tree.depth(), depth);
      }
    }
  }
}

TEST(Oracle, NeverAboveGreedyAtTheSameDepth) {
  for (CostKind kind : {CostKind::kSah, CostKind::kVvh}) {
    for (uint64_t seed = 1; seed <= 4; ++seed) {
      auto pts = seed % 2 ? test::clustered_points(512, seed) : test::random_points(512, seed);
      Bounds box = bounds_of(pts);
      CostModel cm(cost(kind), box);
      for (int depth : {1, 2, 3}) {
        GreedyOptions g;
        g.max_depth = depth;
        std::vector<uint32_t> ids(pts.size());
        for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
        double greedy = tree_cost(build_greedy_points(pts, ids, box, cm, g), cm, pts.size()).cost;
        OracleOptions o;
        o.depth = depth;
        o.bins = 8;
        OracleResult r = build_oracle(pts, box, cm, o);
        EXPECT_LE(r.cost, greedy * (1 + 1e-12)) << "seed " << seed << " depth " << depth;
        EXPECT_EQ(test::check_point_tree(r.tree, pts), "");
      }
    }
  }
}

TEST(Oracle, SameTreeForAnyThreadCount) {
  // The root's candidates are split over threads; the result must not depend on how.
  auto pts = test::clustered_points(600, 21);
  Bounds box = bounds_of(pts);
  CostModel cm(cost(CostKind::kVvh), box);
  OracleOptions o;
  o.depth = 3;
  o.bins = 8;
  set_thread_count(1);
  OracleResult a = build_oracle(pts, box, cm, o);
  for (int threads : {2, 3, 5}) {
    set_thread_count(threads);
    OracleResult b = build_oracle(pts, box, cm, o);
    EXPECT_EQ(a.cost, b.cost) << threads;
    ASSERT_EQ(a.tree.nodes.size(), b.tree.nodes.size()) << threads;
    for (size_t i = 0; i < a.tree.nodes.size(); ++i) {
      EXPECT_EQ(a.tree.nodes[i].axis, b.tree.nodes[i].axis) << threads << " node " << i;
      EXPECT_EQ(a.tree.nodes[i].split, b.tree.nodes[i].split) << threads << " node " << i;
    }
    EXPECT_EQ(a.tree.prim_indices, b.tree.prim_indices) << threads;
  }
  set_thread_count(0);
}

TEST(Oracle, RejectsBadOptions) {
  std::vector<Vec3> pts = test::random_points(10, 1);
  CostModel cm(cost(CostKind::kSah), bounds_of(pts));
  OracleOptions o;
  o.depth = -1;
  EXPECT_THROW(build_oracle(pts, bounds_of(pts), cm, o), InvalidArgument);
  o.depth = 2;
  o.bins = 1;
  EXPECT_THROW(build_oracle(pts, bounds_of(pts), cm, o), InvalidArgument);
}

// The oracle is the exact reference of the expansion leaf term too (leaf_term.h): equal to the
// brute force with leaves priced by it, with and without the complete constraint, and the tree
// it returns costs what it reports.
TEST(Oracle, EqualsBruteForceUnderTheExpansionLeafTerm) {
  for (CostKind kind : {CostKind::kVvh, CostKind::kSah}) {
  CostParams c = cost(kind);
  c.leaf = fitted_leaf_term(kind);  // SAH: the area term
  c.leaf.scale = 3;
  for (uint64_t seed = 1; seed <= 5; ++seed) {
    auto pts = test::clustered_points(7, seed);
    Bounds box = bounds_of(pts);
    CostModel cm(c, box);
    std::vector<uint32_t> ids(pts.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
    for (bool complete : {false, true})
      for (int depth : {1, 2, 3}) {
        OracleOptions o;
        o.depth = depth;
        o.exhaustive = true;
        o.complete = complete;
        OracleResult r = build_oracle(pts, box, cm, o);
        const double bf = brute_force(pts, ids, box, depth, cm, complete);
        EXPECT_NEAR(r.cost, bf, 1e-9 * bf) << "seed " << seed << " depth " << depth << " complete " << complete;
        EXPECT_NEAR(top_tree_cost(r.tree, cm, pts).cost, r.cost, 1e-9 * r.cost);
        EXPECT_EQ(test::check_point_tree(r.tree, pts), "");
      }
  }
  }
}

// Complete tops under the expansion term: never above the greedy builder's complete top priced the
// same way (its splits are among the oracle's candidates), and every non-empty leaf at the full depth.
TEST(Oracle, CompleteNeverAboveTheGreedyTopUnderTheExpansionLeafTerm) {
  CostParams c = cost(CostKind::kVvh);
  c.leaf = LeafTerm::fitted_vvh();
  c.leaf.scale = 400;
  for (uint64_t seed = 1; seed <= 3; ++seed) {
    auto pts = test::clustered_points(400, seed);
    Bounds box = bounds_of(pts);
    CostModel cm(c, box);
    std::vector<uint32_t> ids(pts.size());
    for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
    for (int depth : {2, 3}) {
      GreedyOptions g;
      g.max_depth = depth;
      g.complete = true;
      const double greedy = top_tree_cost(build_greedy_points(pts, ids, box, cm, g), cm, pts).cost;
      OracleOptions o;
      o.depth = depth;
      o.bins = 8;
      o.complete = true;
      OracleResult r = build_oracle(pts, box, cm, o);
      EXPECT_LE(r.cost, greedy * (1 + 1e-12)) << "seed " << seed << " depth " << depth;
      const std::vector<int> d = r.tree.node_depths();
      for (size_t i = 0; i < r.tree.nodes.size(); ++i) {  // leaves above the depth are empty cells
        if (r.tree.nodes[i].is_leaf()) {
          EXPECT_TRUE(d[i] == depth || r.tree.nodes[i].count() == 0) << i;
        }
      }
      EXPECT_NEAR(top_tree_cost(r.tree, cm, pts).cost, r.cost, 1e-9 * r.cost);
    }
  }
}

TEST(LeafTermKind, ParsesItsNamesAndRefusesAnotherCostsMeasure) {
  EXPECT_EQ(parse_leaf_term_kind("linear"), LeafTermKind::kLinear);
  EXPECT_EQ(parse_leaf_term_kind("expansion"), LeafTermKind::kExpansion);
  EXPECT_STREQ(to_string(LeafTermKind::kExpansion), "expansion");
  EXPECT_THROW(parse_leaf_term_kind("quadratic"), InvalidArgument);
  CostParams c = cost(CostKind::kSah);
  c.leaf = LeafTerm::fitted_vvh();
  EXPECT_THROW(CostModel(c, Bounds{Vec3(0.0f), Vec3(1.0f)}), InvalidArgument);
  c.leaf = LeafTerm::fitted_sah();
  EXPECT_NO_THROW(CostModel(c, Bounds{Vec3(0.0f), Vec3(1.0f)}));
  c.kind = CostKind::kVvh;
  EXPECT_THROW(CostModel(c, Bounds{Vec3(0.0f), Vec3(1.0f)}), InvalidArgument);
}
