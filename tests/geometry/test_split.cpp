// SPDX-License-Identifier: MIT
// The spatial split of a triangle reference (Embree's HIGH builds call it at every bin boundary)
// against the exact clip of the triangle to each side of the cut box.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "nkd/geometry/clip.h"

using namespace nkd;

namespace {

struct Case {
  Vec3 v[3];
  Bounds box;
  int dim;
  float pos;
};

// Random triangles, fragments of their boxes and planes through them, with the cases that break
// splitters: vertices on the plane, edges along it, signed zeros, slivers, huge coordinates.
std::vector<Case> cases(int n, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> u(-1.0f, 1.0f);
  std::vector<Case> out;
  for (int i = 0; i < n; ++i) {
    Case c;
    const float scale = std::ldexp(1.0f, int(rng() % 40) - 20);
    for (Vec3& p : c.v) p = Vec3(u(rng), u(rng), u(rng)) * scale;
    c.dim = int(rng() % 3);
    const int kind = int(rng() % 6);
    if (kind == 1) c.v[1][c.dim] = c.v[0][c.dim];                // an edge in a plane of the axis
    if (kind == 2) c.v[2] = c.v[0] + (c.v[1] - c.v[0]) * 0.5f;   // a sliver
    if (kind == 3) c.v[0][c.dim] = 0.0f, c.v[1][c.dim] = -0.0f;  // signed zeros
    Bounds tb;
    for (const Vec3& p : c.v) tb.grow(p);
    c.box = tb;
    if (rng() % 2) {  // a fragment: the box cut somewhere inside on another axis
      const int a = int(rng() % 3);
      const float t = std::uniform_real_distribution<float>(0.0f, 1.0f)(rng);
      c.box.hi[a] = tb.lo[a] + t * (tb.hi[a] - tb.lo[a]);
    }
    const float t = std::uniform_real_distribution<float>(0.0f, 1.0f)(rng);
    c.pos = c.box.lo[c.dim] + t * (c.box.hi[c.dim] - c.box.lo[c.dim]);
    if (kind == 4) c.pos = c.v[int(rng() % 3)][c.dim];  // the plane through a vertex
    if (kind == 3) c.pos = 0.0f;
    out.push_back(c);
  }
  return out;
}

}  // namespace

TEST(SplitTriangle, EachSideHoldsTheExactPartOfTheTriangleOnIt) {
  int nonempty = 0;
  for (const Case& c : cases(50000, 11)) {
    Bounds side[2];
    split_triangle_bounds(c.v, c.box, c.dim, c.pos, side[0], side[1]);
    for (int s = 0; s < 2; ++s) {
      Bounds cut = c.box;
      (s == 0 ? cut.hi : cut.lo)[c.dim] = c.pos;
      const Bounds exact = clip_triangle_bounds(c.v[0], c.v[1], c.v[2], cut);
      if (exact.is_empty()) continue;
      ++nonempty;
      // The exact clip rounds outwards to float: allow it one ulp beyond the split's bounds.
      Bounds grown = side[s];
      for (int k = 0; k < 3; ++k)
        grown.lo[k] = std::nextafter(grown.lo[k], -INFINITY), grown.hi[k] = std::nextafter(grown.hi[k], INFINITY);
      ASSERT_TRUE(grown.contains(exact)) << "side " << s << " dim " << c.dim << " pos " << c.pos;
      ASSERT_TRUE(cut.contains(side[s])) << "side " << s << " leaves the cut box";
    }
  }
  EXPECT_GT(nonempty, 50000);
}
