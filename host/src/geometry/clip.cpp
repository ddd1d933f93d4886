// SPDX-License-Identifier: MIT
#include "nkd/geometry/clip.h"

#include <cmath>

namespace nkd {

Bounds clip_triangle_bounds(const Vec3& a, const Vec3& b, const Vec3& c, const Bounds& box) {
  Bounds tb;
  tb.grow(a);
  tb.grow(b);
  tb.grow(c);
  if (box.is_empty()) return Bounds::empty();
  // Fast path: wholly inside, or box-disjoint.
  if (box.contains(tb)) return tb;
  for (int ax = 0; ax < 3; ++ax)
    if (tb.lo[ax] > box.hi[ax] || tb.hi[ax] < box.lo[ax]) return Bounds::empty();

  // Polygon with at most 3 + 6 vertices after six half-space clips.
  DVec3 poly[16], tmp[16];
  int n = 3;
  poly[0] = DVec3(a), poly[1] = DVec3(b), poly[2] = DVec3(c);
  for (int ax = 0; ax < 3 && n > 0; ++ax) {
    for (int side = 0; side < 2 && n > 0; ++side) {
      double plane = side == 0 ? box.lo[ax] : box.hi[ax];
      auto inside = [&](const DVec3& p) { return side == 0 ? p[ax] >= plane : p[ax] <= plane; };
      int m = 0;
      for (int i = 0; i < n; ++i) {
        const DVec3& p = poly[i];
        const DVec3& q = poly[(i + 1) % n];
        bool pin = inside(p), qin = inside(q);
        if (pin) tmp[m++] = p;
        if (pin != qin) {
          double t = (plane - p[ax]) / (q[ax] - p[ax]);
          DVec3 x = p + t * (q - p);
          x[ax] = plane;  // exactly on the plane, whatever the rounding of t
          tmp[m++] = x;
        }
      }
      n = m;
      for (int i = 0; i < n; ++i) poly[i] = tmp[i];
    }
  }
  if (n == 0) return Bounds::empty();
  DVec3 lo = poly[0], hi = poly[0];
  for (int i = 1; i < n; ++i) {
    lo = glm::min(lo, poly[i]);
    hi = glm::max(hi, poly[i]);
  }
  // Round outwards to float, then never exceed the box or the triangle's own bounds.
  Bounds out;
  for (int ax = 0; ax < 3; ++ax) {
    float l = float(lo[ax]), h = float(hi[ax]);
    if (double(l) > lo[ax]) l = std::nextafter(l, -INFINITY);
    if (double(h) < hi[ax]) h = std::nextafter(h, INFINITY);
    out.lo[ax] = std::max(l, std::max(box.lo[ax], tb.lo[ax]));
    out.hi[ax] = std::min(h, std::min(box.hi[ax], tb.hi[ax]));
  }
  return out;
}

}  // namespace nkd
