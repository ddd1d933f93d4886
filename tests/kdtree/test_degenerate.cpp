// SPDX-License-Identifier: MIT
// Degenerate inputs: every builder still gives a valid tree (or a clear error where one is due).
#include <gtest/gtest.h>

#include <cmath>

#include "nkd/core/error.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/build_oracle.h"
#include "test_support.h"

using namespace nkd;

namespace {
void all_builders_valid(const std::vector<Vec3>& pts) {
  for (CostKind k : {CostKind::kSah, CostKind::kVvh}) {
    CostParams c;
    c.kind = k;
    for (SplitSearch s : {SplitSearch::kExact, SplitSearch::kBinned, SplitSearch::kFast}) {
      for (bool complete : {false, true}) {
        GreedyOptions o;
        o.search = s;
        o.complete = complete;
        if (complete) o.max_depth = 5;
        KdTree t = build_greedy_points(pts, c, o);
        EXPECT_EQ(test::check_point_tree(t, pts), "") << to_string(k);
      }
    }
    if (!pts.empty()) {
      Bounds box = bounds_of(pts);
      OracleOptions oo;
      oo.depth = 3;
      OracleResult r = build_oracle(pts, box, CostModel(c, box), oo);
      EXPECT_EQ(test::check_point_tree(r.tree, pts), "");
    }
  }
}
}  // namespace

TEST(Degenerate, AllPointsIdentical) {
  std::vector<Vec3> pts(500, Vec3(0.3f, -2.0f, 7.0f));
  all_builders_valid(pts);
  KdTree t = build_greedy_points(pts, CostParams(), GreedyOptions());
  EXPECT_EQ(t.nodes.size(), 1u);  // nothing can separate identical points
}

TEST(Degenerate, AllPointsOnAPlane) {
  auto pts = test::random_points(800, 2);
  for (auto& p : pts) p.z = 0.25f;
  all_builders_valid(pts);
}

TEST(Degenerate, AllPointsOnALine) {
  auto pts = test::random_points(800, 3);
  for (auto& p : pts) p.y = p.z = 1.0f;
  all_builders_valid(pts);
}

TEST(Degenerate, ManyDuplicates) {
  auto base = test::random_points(20, 4);
  std::vector<Vec3> pts;
  for (int r = 0; r < 50; ++r) pts.insert(pts.end(), base.begin(), base.end());
  all_builders_valid(pts);
}

TEST(Degenerate, SinglePoint) { all_builders_valid({Vec3(1, 2, 3)}); }

TEST(Degenerate, NoPointsGiveAnEmptyTreeOrAClearError) {
  KdTree t = build_greedy_points({}, CostParams(), GreedyOptions());
  EXPECT_EQ(t.nodes.size(), 1u);
  EXPECT_EQ(t.nodes[0].count(), 0u);
  Mesh empty;
  EXPECT_THROW(sample_surface_area_weighted(empty, 10, 1), InvalidArgument);
}

TEST(Degenerate, CoordinatesFromMicroToMega) {
  auto pts = test::clustered_points(2000, 5);
  for (size_t i = 0; i < pts.size(); ++i) pts[i] *= (i % 2 ? 1e-6f : 1e6f);
  all_builders_valid(pts);
}

TEST(Degenerate, NonFinitePointsAreRejectedWithTheirIndex) {
  auto pts = test::random_points(10, 6);
  pts[7].y = std::numeric_limits<float>::quiet_NaN();
  try {
    build_greedy_points(pts, CostParams(), GreedyOptions());
    FAIL() << "expected InputError";
  } catch (const InputError& e) {
    EXPECT_NE(std::string(e.what()).find("point 7"), std::string::npos) << e.what();
  }
}

TEST(Degenerate, BadOptionsAreInvalidArguments) {
  GreedyOptions o;
  o.max_depth = -1;
  EXPECT_THROW(build_greedy_points(test::random_points(5, 1), CostParams(), o), InvalidArgument);
  o.max_depth = 10;
  o.search = SplitSearch::kBinned;
  o.bins = 1;
  EXPECT_THROW(build_greedy_points(test::random_points(5, 1), CostParams(), o), InvalidArgument);
  o.bins = 32;
  o.search = SplitSearch::kFast;
  for (double scale : {0.5, std::nan(""), double(INFINITY)}) {
    o.count_scale = scale;
    EXPECT_THROW(build_greedy_points(test::random_points(5, 1), CostParams(), o), InvalidArgument) << scale;
  }
}
