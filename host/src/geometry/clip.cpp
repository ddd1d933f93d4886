// SPDX-License-Identifier: MIT
#include "nkd/geometry/clip.h"

#include <algorithm>
#include <cmath>

#include "split_sse.h"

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
      // A plane the whole triangle lies inside cuts nothing (the polygon is part of the triangle);
      // skipping it also keeps the vertices of earlier cuts from being cut again by rounding.
      if (side == 0 ? tb.lo[ax] >= box.lo[ax] : tb.hi[ax] <= box.hi[ax]) continue;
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

void split_triangle_bounds_scalar(const Vec3 (&v)[3], const Bounds& box, int d, float pos, Bounds& left,
                                  Bounds& right) {
  // Plain float arrays indexed by axis (glm's operator[] is a switch per access).
  float lo[2][3], hi[2][3];
  for (int s = 0; s < 2; ++s)
    for (int k = 0; k < 3; ++k) lo[s][k] = INFINITY, hi[s][k] = -INFINITY;
  auto grow = [&](int s, const float* x) {
    for (int k = 0; k < 3; ++k) lo[s][k] = std::min(lo[s][k], x[k]), hi[s][k] = std::max(hi[s][k], x[k]);
  };
  for (int i = 0; i < 3; ++i) {
    const float* a = &v[i].x;
    const float* b = &v[i == 2 ? 0 : i + 1].x;
    if (a[d] <= pos) grow(0, a);
    if (a[d] >= pos) grow(1, a);
    if ((a[d] < pos && b[d] > pos) || (a[d] > pos && b[d] < pos)) {
      const float f = (pos - a[d]) / (b[d] - a[d]);
      float xl[3], xh[3];
      for (int k = 0; k < 3; ++k) {
        const float x = k == d ? pos : a[k] + f * (b[k] - a[k]);
        const float slack = k == d ? 0.0f : (std::abs(a[k]) + std::abs(b[k])) * 0x1.0p-21f;
        xl[k] = x - slack, xh[k] = x + slack;
      }
      for (int s = 0; s < 2; ++s)
        for (int k = 0; k < 3; ++k) lo[s][k] = std::min(lo[s][k], xl[k]), hi[s][k] = std::max(hi[s][k], xh[k]);
    }
  }
  const float blo[3] = {box.lo.x, box.lo.y, box.lo.z}, bhi[3] = {box.hi.x, box.hi.y, box.hi.z};
  Bounds* out[2] = {&left, &right};
  for (int s = 0; s < 2; ++s) {
    float clo[3] = {blo[0], blo[1], blo[2]}, chi[3] = {bhi[0], bhi[1], bhi[2]};  // the box cut at the plane
    (s == 0 ? chi : clo)[d] = pos;
    float rlo[3], rhi[3];
    for (int k = 0; k < 3; ++k) rlo[k] = std::max(clo[k], lo[s][k]), rhi[k] = std::min(chi[k], hi[s][k]);
    // The triangle only touches this side (or rounding emptied it): keep the cut box.
    if (rlo[0] > rhi[0] || rlo[1] > rhi[1] || rlo[2] > rhi[2])
      for (int k = 0; k < 3; ++k) rlo[k] = clo[k], rhi[k] = chi[k];
    out[s]->lo = Vec3(rlo[0], rlo[1], rlo[2]);
    out[s]->hi = Vec3(rhi[0], rhi[1], rhi[2]);
  }
}

#if defined(__SSE2__)
namespace {
__m128 load3(const Vec3& p) { return _mm_setr_ps(p.x, p.y, p.z, 0.0f); }
void store3(__m128 x, Vec3& p) {
  alignas(16) float f[4];
  _mm_store_ps(f, x);
  p = Vec3(f[0], f[1], f[2]);
}
}  // namespace

void split_triangle_bounds(const Vec3 (&v)[3], const Bounds& box, int d, float pos, Bounds& left, Bounds& right) {
  const __m128 vx[3] = {load3(v[0]), load3(v[1]), load3(v[2])};
  const float vd[3] = {v[0][d], v[1][d], v[2][d]};
  __m128 lo[2], hi[2];
  detail::split_triangle_sse(vx, vd, load3(box.lo), load3(box.hi), d, pos, lo, hi);
  store3(lo[0], left.lo), store3(hi[0], left.hi);
  store3(lo[1], right.lo), store3(hi[1], right.hi);
}
#else
void split_triangle_bounds(const Vec3 (&v)[3], const Bounds& box, int d, float pos, Bounds& left, Bounds& right) {
  split_triangle_bounds_scalar(v, box, d, pos, left, right);
}
#endif

}  // namespace nkd
