// SPDX-License-Identifier: MIT
// The spatial split of a triangle reference (Embree's HIGH builds call it at every bin boundary)
// against the exact clip of the triangle to each side of the cut box.
#include <gtest/gtest.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <random>
#include <vector>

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

// The SSE2 form (where built) against the scalar reference: the same bounds to the bit, signed
// zeros included, on the cases above and on splits of the fragments already split.
TEST(SplitTriangle, EqualsTheScalarFormToTheBit) {
  size_t compared = 0;
  for (const Case& c : cases(50000, 23)) {
    Bounds box = c.box;
    float pos = c.pos;
    for (int round = 0; round < 3; ++round) {
      Bounds fast[2], ref[2];
      split_triangle_bounds(c.v, box, c.dim, pos, fast[0], fast[1]);
      split_triangle_bounds_scalar(c.v, box, c.dim, pos, ref[0], ref[1]);
      for (int s = 0; s < 2; ++s)
        ASSERT_EQ(0, std::memcmp(&fast[s], &ref[s], sizeof(Bounds))) << "side " << s << " dim " << c.dim;
      ++compared;
      box = ref[1];  // the right part, split again further right (Embree's binning walks so)
      pos = box.lo[c.dim] + 0.37f * (box.hi[c.dim] - box.lo[c.dim]);
    }
  }
  EXPECT_EQ(compared, 150000u);
}

namespace {
// The triangle clipped to the box by all six planes in long double (Sutherland-Hodgman): the
// reference bounds of the part of the triangle inside the box, before any rounding to float.
bool reference_clip(const Vec3 (&v)[3], const Bounds& box, long double lo[3], long double hi[3]) {
  std::vector<std::array<long double, 3>> poly, next;
  for (const Vec3& p : v) poly.push_back({p.x, p.y, p.z});
  for (int ax = 0; ax < 3; ++ax)
    for (int side = 0; side < 2; ++side) {
      const long double plane = side == 0 ? box.lo[ax] : box.hi[ax];
      auto inside = [&](const std::array<long double, 3>& p) { return side == 0 ? p[ax] >= plane : p[ax] <= plane; };
      next.clear();
      for (size_t i = 0; i < poly.size(); ++i) {
        const auto& p = poly[i];
        const auto& q = poly[(i + 1) % poly.size()];
        if (inside(p)) next.push_back(p);
        if (inside(p) != inside(q)) {
          const long double t = (plane - p[ax]) / (q[ax] - p[ax]);
          std::array<long double, 3> x;
          for (int k = 0; k < 3; ++k) x[k] = p[k] + t * (q[k] - p[k]);
          x[ax] = plane;
          next.push_back(x);
        }
      }
      poly.swap(next);
      if (poly.empty()) return false;
    }
  for (int k = 0; k < 3; ++k) {
    lo[k] = hi[k] = poly[0][k];
    for (const auto& p : poly) lo[k] = std::min(lo[k], p[k]), hi[k] = std::max(hi[k], p[k]);
  }
  return true;
}
}  // namespace

// clip_triangle_bounds against the long-double clip by all six planes: it contains the exact part
// of the triangle in the box, stays in the box and the triangle's own bounds, and is at most two
// float ulps wider on any side (it skips the planes the whole triangle lies inside).
TEST(ClipTriangle, BoundsAreTheExactClipRoundedOutwards) {
  std::mt19937 rng(5);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  int clipped = 0;
  for (const Case& c : cases(20000, 17)) {
    Bounds tb, box = c.box;
    for (const Vec3& p : c.v) tb.grow(p);
    for (int a = 0; a < 3; ++a) {  // a box cutting the triangle on some sides, or around it
      const float e = tb.hi[a] - tb.lo[a];
      if (rng() % 2) box.lo[a] = tb.lo[a] + (u(rng) - 0.2f) * e;
      if (rng() % 2) box.hi[a] = tb.hi[a] - (u(rng) - 0.2f) * e;
      if (box.lo[a] > box.hi[a]) std::swap(box.lo[a], box.hi[a]);
    }
    long double lo[3], hi[3];
    const bool hit = reference_clip(c.v, box, lo, hi);
    const Bounds b = clip_triangle_bounds(c.v[0], c.v[1], c.v[2], box);
    if (!hit || b.is_empty()) continue;  // a touch at a corner may round either way
    ++clipped;
    for (int k = 0; k < 3; ++k) {
      ASSERT_LE((long double)b.lo[k], lo[k]) << k;
      ASSERT_GE((long double)b.hi[k], hi[k]) << k;
      ASSERT_TRUE(box.contains(b) && tb.contains(b));
      ASSERT_GE(b.lo[k], std::nextafter(std::nextafter(float(lo[k]), -INFINITY), -INFINITY)) << k;
      ASSERT_LE(b.hi[k], std::nextafter(std::nextafter(float(hi[k]), INFINITY), INFINITY)) << k;
    }
  }
  EXPECT_GT(clipped, 10000);
}
