// SPDX-License-Identifier: MIT
// The surface-VVH builder (build_svh.h): valid trees that hold every point once, exact answers
// through the same queries, the split it must choose on sets where the answer is known, and the
// radius estimate.
#include <gtest/gtest.h>

#include <cmath>

#include "nkd/kdtree/build_svh.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/query/point_index.h"
#include "test_support.h"

using namespace nkd;

TEST(SvhBuilder, TreesAreValidHoldEveryPointOnceAndAnswerKnnExactly) {
  for (size_t n : {1u, 17u, 5000u, 200000u}) {
    std::vector<Vec3> pts = test::clustered_points(n, 3 + n);
    SvhOptions o;
    KdTree t = build_svh_points(pts, o);
    EXPECT_EQ(test::check_point_tree(t, pts), "") << n;
    PointIndex ix(t, pts);
    std::vector<Vec3> qs = test::random_points(200, 9);
    std::vector<uint32_t> ids;
    std::vector<float> d2;
    ix.knn_batch(qs, 4, ids, d2);
    EXPECT_EQ(test::check_knn(pts, qs, 4, ids, d2), "") << n;
  }
}

// Two slabs far apart along x: no point near a plane in the gap, and the gap splits the mass in
// two, so the root splits there; a uniform line splits at its median.
TEST(SvhBuilder, SplitsThroughTheEmptyGapAndAtTheMedianOfAUniformLine) {
  std::vector<Vec3> slabs = test::random_points(4000, 5);
  for (size_t i = 0; i < slabs.size(); ++i) slabs[i].x = i % 2 ? 0.1f * slabs[i].x : 0.9f + 0.1f * slabs[i].x;
  KdTree t = build_svh_points(slabs, SvhOptions());
  ASSERT_FALSE(t.nodes[0].is_leaf());
  EXPECT_EQ(t.nodes[0].axis, 0u);
  EXPECT_GT(t.nodes[0].split, 0.1f);
  EXPECT_LE(t.nodes[0].split, 0.9f);
  std::vector<Vec3> line;
  for (int i = 0; i < 1000; ++i) line.emplace_back(float(i) / 999.0f, 0.0f, 0.0f);
  KdTree l = build_svh_points(line, SvhOptions());
  ASSERT_FALSE(l.nodes[0].is_leaf());
  EXPECT_EQ(l.nodes[0].axis, 0u);
  EXPECT_NEAR(l.nodes[0].split, 0.5f, 0.01f);
}

TEST(SvhBuilder, QueryRadiusIsTheMedianNearestDistance) {
  std::vector<Vec3> grid;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) grid.emplace_back(0.01f * float(i), 0.01f * float(j), 0.0f);
  EXPECT_NEAR(estimate_query_radius(grid), 0.01f, 1e-5f);
  EXPECT_EQ(estimate_query_radius({Vec3(1.0f)}), 0.0f);
}

// Large sets: a grid stored row by row (an ordered array) gives its spacing; a random sphere's
// surface the median of other probes within 15 %.
TEST(SvhBuilder, QueryRadiusOfLargeSetsIsTheirMedianNearestDistance) {
  std::vector<Vec3> grid;
  for (int i = 0; i < 500; ++i)
    for (int j = 0; j < 500; ++j) grid.emplace_back(0.002f * float(i), 0.002f * float(j), 0.0f);
  EXPECT_NEAR(estimate_query_radius(grid), 0.002f, 1e-6f);
  std::vector<Vec3> sphere = test::random_points(200000, 12, -1.0f, 1.0f);
  for (Vec3& p : sphere) p = p / std::sqrt(p.x * p.x + p.y * p.y + p.z * p.z);
  std::vector<float> d;
  for (size_t i = 0; i < sphere.size(); i += sphere.size() / 256) {
    float best = 1e30f;
    for (size_t j = 0; j < sphere.size(); ++j)
      if (j != i) {
        const Vec3 v = sphere[j] - sphere[i];
        best = std::min(best, v.x * v.x + v.y * v.y + v.z * v.z);
      }
    d.push_back(std::sqrt(best));
  }
  std::nth_element(d.begin(), d.begin() + long(d.size() / 2), d.end());
  EXPECT_NEAR(estimate_query_radius(sphere), d[d.size() / 2], 0.15f * d[d.size() / 2]);
}

// The surface VVH as the expansion of a top tree's leaves (--expansion surface): valid, every point
// once, exact answers; its radius is estimated once for the build.
TEST(SvhBuilder, ExpandsTheLeavesOfATopTree) {
  std::vector<Vec3> pts = test::clustered_points(60000, 21);
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 4;
  req.expansion = SplitSearch::kSurface;
  BuildReport r = run_build_points(pts, req);
  EXPECT_EQ(test::check_point_tree(r.tree, pts), "");
  EXPECT_GT(r.tree.nodes.size(), r.top.nodes.size());
  PointIndex ix(r.tree, pts);
  std::vector<Vec3> qs = test::random_points(300, 4);
  std::vector<uint32_t> ids;
  std::vector<float> d2;
  ix.knn_batch(qs, 1, ids, d2);
  EXPECT_EQ(test::check_knn(pts, qs, 1, ids, d2), "");
  EXPECT_EQ(parse_split_search_name("surface"), SplitSearch::kSurface);
  EXPECT_THROW(parse_split_search_name("magic"), InvalidArgument);
}
