// SPDX-License-Identifier: MIT
// The SSE2 spatial split of a triangle reference (clip.h, split_triangle_bounds) on four-lane
// registers, inline: the BVH builder's split callback (build_embree.cpp) calls it on Embree's own
// bounds layout, without the round trips through memory of a call with Bounds arguments.
#pragma once
#if defined(__SSE2__)
#include <emmintrin.h>

#include <cmath>
#include <cstdint>

namespace nkd::detail {

// Lanes x, y, z of `v` (three vertices) and of the box; lane 3 is ignored (each lane is computed
// on its own, and the results' lane 3 is zero). The scalar form's operations lane by lane, with
// its branches (a branch-free form measured 10 % slower: without SSE4.1's blends its selects cost
// more than the branches they replace). Equal to it to the bit: the same float operations in the
// same order, and each min and max with its operands placed so that ties (-0 against +0) keep the
// same one as std::min and std::max (_mm_min_ps(a, b) is a < b ? a : b, std::min(x, y) is
// y < x ? y : x). `vd` holds the vertices' coordinates on axis d.
inline void split_triangle_sse(const __m128 (&v)[3], const float (&vd)[3], __m128 blo, __m128 bhi, int d, float pos,
                               __m128 (&out_lo)[2], __m128 (&out_hi)[2]) {
  alignas(16) static constexpr int32_t kLane[3][4] = {{-1, 0, 0, 0}, {0, -1, 0, 0}, {0, 0, -1, 0}};
  const __m128 on_d = _mm_castsi128_ps(_mm_load_si128(reinterpret_cast<const __m128i*>(kLane[d])));  // lane d
  const __m128 plane = _mm_set1_ps(pos);
  const __m128 abs_mask = _mm_castsi128_ps(_mm_set1_epi32(0x7fffffff));
  const __m128 xyz = _mm_castsi128_ps(_mm_setr_epi32(-1, -1, -1, 0));
  const __m128 ulp21 = _mm_set1_ps(0x1.0p-21f);
  __m128 lo[2] = {_mm_set1_ps(INFINITY), _mm_set1_ps(INFINITY)};
  __m128 hi[2] = {_mm_set1_ps(-INFINITY), _mm_set1_ps(-INFINITY)};
  for (int i = 0; i < 3; ++i) {
    const int j = i == 2 ? 0 : i + 1;
    const __m128 a = v[i], b = v[j];
    const float ad = vd[i], bd = vd[j];
    if (ad <= pos) lo[0] = _mm_min_ps(a, lo[0]), hi[0] = _mm_max_ps(a, hi[0]);
    if (ad >= pos) lo[1] = _mm_min_ps(a, lo[1]), hi[1] = _mm_max_ps(a, hi[1]);
    if ((ad < pos && bd > pos) || (ad > pos && bd < pos)) {
      const __m128 f = _mm_set1_ps((pos - ad) / (bd - ad));
      __m128 x = _mm_add_ps(a, _mm_mul_ps(f, _mm_sub_ps(b, a)));
      __m128 slack = _mm_mul_ps(_mm_add_ps(_mm_and_ps(a, abs_mask), _mm_and_ps(b, abs_mask)), ulp21);
      x = _mm_or_ps(_mm_and_ps(on_d, plane), _mm_andnot_ps(on_d, x));  // pos on the axis, exactly
      slack = _mm_andnot_ps(on_d, slack);                              // and no slack there
      const __m128 xl = _mm_sub_ps(x, slack), xh = _mm_add_ps(x, slack);
      for (int s = 0; s < 2; ++s) lo[s] = _mm_min_ps(xl, lo[s]), hi[s] = _mm_max_ps(xh, hi[s]);
    }
  }
  const __m128 cut = _mm_and_ps(on_d, plane);
  for (int s = 0; s < 2; ++s) {
    // The box cut at the plane, then the triangle's side within it.
    const __m128 clo = s == 0 ? blo : _mm_or_ps(cut, _mm_andnot_ps(on_d, blo));
    const __m128 chi = s == 0 ? _mm_or_ps(cut, _mm_andnot_ps(on_d, bhi)) : bhi;
    __m128 rlo = _mm_max_ps(lo[s], clo), rhi = _mm_min_ps(hi[s], chi);
    // The triangle only touches this side (or rounding emptied it): keep the cut box.
    if (_mm_movemask_ps(_mm_cmpgt_ps(rlo, rhi)) & 7) rlo = clo, rhi = chi;
    out_lo[s] = _mm_and_ps(rlo, xyz);
    out_hi[s] = _mm_and_ps(rhi, xyz);
  }
}

}  // namespace nkd::detail
#endif
