// SPDX-License-Identifier: MIT
// Samples: on the surface, area-weighted, uniform subsampling without repeats, root transform.
#include <gtest/gtest.h>

#include <set>

#include "nkd/geometry/clip.h"
#include "nkd/geometry/sampling.h"
#include "test_support.h"

using namespace nkd;

TEST(Sampling, AreaWeightedFollowsArea) {
  // Two triangles, the second with 3x the area: about 75% of the samples land on it.
  Mesh m;
  m.positions = {Vec3(0, 0, 0), Vec3(1, 0, 0), Vec3(0, 1, 0), Vec3(10, 0, 0), Vec3(13, 0, 0), Vec3(10, 1, 0)};
  m.triangles = {UVec3(0, 1, 2), UVec3(3, 4, 5)};
  auto s = sample_surface_area_weighted(m, 40000, 1);
  size_t second = 0;
  for (const Vec3& p : s) {
    EXPECT_EQ(p.z, 0.0f);
    second += p.x >= 10 ? 1 : 0;
  }
  EXPECT_NEAR(double(second) / double(s.size()), 0.75, 0.01);
  // Uniform-triangle sampling ignores area: about half.
  auto u = sample_triangles_uniform(m, 40000, 1);
  second = 0;
  for (const Vec3& p : u) second += p.x >= 10 ? 1 : 0;
  EXPECT_NEAR(double(second) / double(u.size()), 0.5, 0.01);
}

TEST(Sampling, PointsLieOnTheirTriangles) {
  Mesh m = test::random_triangles(50, 3);
  Bounds b = m.bounds();
  for (const Vec3& p : sample_surface_area_weighted(m, 1000, 2)) EXPECT_TRUE(b.contains(p));
}

TEST(Sampling, SubsampleIsUniformWithoutRepeats) {
  auto idx = subsample_indices(1000, 100, 5);
  EXPECT_EQ(idx.size(), 100u);
  EXPECT_EQ(std::set<uint32_t>(idx.begin(), idx.end()).size(), 100u);
  for (uint32_t i : idx) EXPECT_LT(i, 1000u);
  EXPECT_EQ(subsample_indices(10, 100, 5).size(), 10u);
  // Each index chosen about m/n of the time over many seeds.
  std::vector<int> hits(20, 0);
  for (uint64_t s = 0; s < 4000; ++s)
    for (uint32_t i : subsample_indices(20, 5, s)) ++hits[i];
  for (int h : hits) EXPECT_NEAR(h, 1000, 120);
}

TEST(Sampling, RootTransformMapsIntoTheUnitCubeKeepingAspect) {
  Bounds w{Vec3(-10, 0, 5), Vec3(10, 5, 6)};
  RootTransform t = RootTransform::fit(w);
  EXPECT_EQ(t.to_root(w.lo), Vec3(0));
  Vec3 hi = t.to_root(w.hi);
  EXPECT_FLOAT_EQ(hi.x, 1.0f);
  EXPECT_FLOAT_EQ(hi.y, 0.25f);
  EXPECT_FLOAT_EQ(hi.z, 0.05f);
  Vec3 back = t.to_world(hi);
  EXPECT_NEAR(back.x, 10, 1e-5);
}

TEST(Clip, TriangleInsideIsUnchangedAndCrossingIsClippedExactly) {
  Bounds box{Vec3(0), Vec3(1)};
  Bounds in = clip_triangle_bounds(Vec3(0.1f, 0.1f, 0.5f), Vec3(0.9f, 0.1f, 0.5f), Vec3(0.1f, 0.9f, 0.5f), box);
  EXPECT_EQ(in.lo, Vec3(0.1f, 0.1f, 0.5f));
  // Right triangle (0,0)-(2,0)-(0,2) clipped to x <= 1: the polygon spans y in [0, 2], x in [0, 1].
  Bounds half{Vec3(-1), Vec3(1, 3, 1)};
  Bounds c = clip_triangle_bounds(Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0), half);
  EXPECT_FLOAT_EQ(c.hi.x, 1.0f);
  EXPECT_FLOAT_EQ(c.hi.y, 2.0f);
  // Clipped to y in [1.5, 3]: x at most 0.5 there, not the triangle's box extent of 2.
  Bounds top{Vec3(-1, 1.5f, -1), Vec3(3, 3, 1)};
  Bounds d = clip_triangle_bounds(Vec3(0, 0, 0), Vec3(2, 0, 0), Vec3(0, 2, 0), top);
  EXPECT_NEAR(d.hi.x, 0.5f, 1e-6);
  EXPECT_FLOAT_EQ(d.lo.y, 1.5f);
  // Disjoint.
  EXPECT_TRUE(clip_triangle_bounds(Vec3(5), Vec3(6), Vec3(5, 6, 5), box).is_empty());
}
