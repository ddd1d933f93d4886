// SPDX-License-Identifier: MIT
#include "nkd/geometry/clip.h"

#include <algorithm>
#include <cmath>
#include <cstring>

#if defined(__SSE2__)
#include <emmintrin.h>
#endif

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

// The scalar form's operations lane by lane, with its branches (a branch-free form measured 10 %
// slower: without SSE4.1's blends its selects cost more than the branches they replace). Equal to
// it to the bit: the same float operations in the same order, and each min and max with its
// operands placed so that ties (-0 against +0) keep the same one as std::min and std::max
// (_mm_min_ps(a, b) is a < b ? a : b, std::min(x, y) is y < x ? y : x).
void split_triangle_bounds(const Vec3 (&v)[3], const Bounds& box, int d, float pos, Bounds& left, Bounds& right) {
  const __m128 vx[3] = {load3(v[0]), load3(v[1]), load3(v[2])};
  const float vd[3] = {v[0][d], v[1][d], v[2][d]};
  alignas(16) float lane_d[4] = {0.0f, 0.0f, 0.0f, 0.0f};
  std::memset(&lane_d[d], 0xff, sizeof(float));
  const __m128 on_d = _mm_load_ps(lane_d);  // all ones in lane d
  const __m128 plane = _mm_set1_ps(pos);
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const __m128 ulp21 = _mm_set1_ps(0x1.0p-21f);
  __m128 lo[2] = {_mm_set1_ps(INFINITY), _mm_set1_ps(INFINITY)};
  __m128 hi[2] = {_mm_set1_ps(-INFINITY), _mm_set1_ps(-INFINITY)};
  for (int i = 0; i < 3; ++i) {
    const int j = i == 2 ? 0 : i + 1;
    const __m128 a = vx[i], b = vx[j];
    const float ad = vd[i], bd = vd[j];
    if (ad <= pos) lo[0] = _mm_min_ps(a, lo[0]), hi[0] = _mm_max_ps(a, hi[0]);
    if (ad >= pos) lo[1] = _mm_min_ps(a, lo[1]), hi[1] = _mm_max_ps(a, hi[1]);
    if ((ad < pos && bd > pos) || (ad > pos && bd < pos)) {
      const __m128 f = _mm_set1_ps((pos - ad) / (bd - ad));
      __m128 x = _mm_add_ps(a, _mm_mul_ps(f, _mm_sub_ps(b, a)));
      __m128 slack = _mm_mul_ps(_mm_add_ps(_mm_and_ps(a, abs_mask), _mm_and_ps(b, abs_mask)), ulp21);
      x = _mm_or_ps(_mm_and_ps(on_d, plane), _mm_andnot_ps(on_d, x));  // pos on the axis, exactly
      slack = _mm_andnot_ps(on_d, slack);                               // and no slack there
      const __m128 xl = _mm_sub_ps(x, slack), xh = _mm_add_ps(x, slack);
      for (int s = 0; s < 2; ++s) lo[s] = _mm_min_ps(xl, lo[s]), hi[s] = _mm_max_ps(xh, hi[s]);
    }
  }
  const __m128 blo = load3(box.lo), bhi = load3(box.hi);
  Bounds* out[2] = {&left, &right};
  for (int s = 0; s < 2; ++s) {
    // The box cut at the plane, then the triangle's side within it.
    const __m128 clo = s == 0 ? blo : _mm_or_ps(_mm_and_ps(on_d, plane), _mm_andnot_ps(on_d, blo));
    const __m128 chi = s == 0 ? _mm_or_ps(_mm_and_ps(on_d, plane), _mm_andnot_ps(on_d, bhi)) : bhi;
    __m128 rlo = _mm_max_ps(lo[s], clo), rhi = _mm_min_ps(hi[s], chi);
    // The triangle only touches this side (or rounding emptied it): keep the cut box.
    if (_mm_movemask_ps(_mm_cmpgt_ps(rlo, rhi)) & 7) rlo = clo, rhi = chi;
    store3(rlo, out[s]->lo);
    store3(rhi, out[s]->hi);
  }
}
#else
void split_triangle_bounds(const Vec3 (&v)[3], const Bounds& box, int d, float pos, Bounds& left, Bounds& right) {
  split_triangle_bounds_scalar(v, box, d, pos, left, right);
}
#endif

}  // namespace nkd
