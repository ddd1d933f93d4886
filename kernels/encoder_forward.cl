// SPDX-License-Identifier: MIT
// encoder_*_forward: the per-level encoder (paper §4.1, Fig. 1), one row per (batch, node, axis).
//   encoder_summary_compact: rows' coordinates normalised to the node's tight bounds -> histogram
//     fractions [R, H] (compact architecture)
//   encoder_point_input:     the same coordinates as 1 + t in [1, 2], one per point [P, 1]
//     (paper architecture; point p of row (b, n, a) sits at (b*3 + a)*S + first[b, n] + j)
//   dense_forward:           y = act(x W + bias), [R, I] -> [R, O]
//   mean_pool_forward:       mean over each row's points [P, C] -> [R, C] (0 for empty rows)
// Outputs are overwritten. One work-item per output element; no atomics: bit-reproducible.
#include "nkd_common.clh"

inline real context_extent_ratio(real e, real ext) {
  return clamp(log2((e + (real)1e-9) / (ext + (real)1e-9)), (real)-8, (real)8) / (real)8;
}

// Row r = (b*N + n)*3 + a. points [B, M, 3]; list [B, S]; first, count [B, N]; box, tight
// [B, N, 6]. features [R, W]: the H histogram fractions, then (W = H + 4, EncoderConfig::context)
// the empty space below / above the tight bounds and the other two box extents relative to this one.
__kernel void encoder_summary_compact(const uint N, const uint M, const uint S, const uint H, const uint W,
                                      __global const real* points, __global const uint* list,
                                      __global const uint* first, __global const uint* count,
                                      __global const real* box, __global const real* tight, __global real* features) {
  const uint r = get_global_id(0);
  const uint a = r % 3u, bn = r / 3u, b = bn / N;
  __global real* out = features + (size_t)r * W;
  for (uint h = 0; h < W; ++h) out[h] = (real)0;
  const uint c = count[bn];
  if (c == 0u) return;
  if (W > H) {
    __global const real* bx = box + bn * 6u;
    const real ext = bx[3u + a] - bx[a];
    const real r1 = context_extent_ratio(bx[3u + (a + 1u) % 3u] - bx[(a + 1u) % 3u], ext);
    const real r2 = context_extent_ratio(bx[3u + (a + 2u) % 3u] - bx[(a + 2u) % 3u], ext);
    out[H] = safe_div(tight[bn * 6u + a] - bx[a], ext);
    out[H + 1u] = safe_div(bx[3u + a] - tight[bn * 6u + 3u + a], ext);
    out[H + 2u] = fmin(r1, r2);
    out[H + 3u] = fmax(r1, r2);
  }
  const real lo = tight[bn * 6u + a], ext = tight[bn * 6u + 3u + a] - lo;
  __global const uint* ids = list + (size_t)b * S + first[bn];
  for (uint j = 0; j < c; ++j) {
    real t = safe_div(points[((size_t)b * M + ids[j]) * 3u + a] - lo, ext);
    int k = clamp((int)floor(t * (real)H), 0, (int)H - 1);
    out[k] += (real)1;
  }
  for (uint h = 0; h < H; ++h) out[h] /= (real)c;
}

// One work-item per row: writes its points' 1 + t into the point-row buffer.
__kernel void encoder_point_input(const uint N, const uint M, const uint S, __global const real* points,
                                  __global const uint* list, __global const uint* first,
                                  __global const uint* count, __global const real* tight,
                                  __global real* point_rows) {
  const uint r = get_global_id(0);
  const uint a = r % 3u, bn = r / 3u, b = bn / N;
  const uint c = count[bn];
  const real lo = tight[bn * 6u + a], ext = tight[bn * 6u + 3u + a] - lo;
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global real* out = point_rows + ((size_t)b * 3u + a) * S + first[bn];
  for (uint j = 0; j < c; ++j) out[j] = (real)1 + safe_div(points[((size_t)b * M + ids[j]) * 3u + a] - lo, ext);
}

// One work-item per (row, output). W [I, O] row-major.
__kernel void dense_forward(const uint I, const uint O, const uint relu, __global const real* x,
                            __global const real* w, __global const real* bias, __global real* y) {
  const size_t gid = get_global_id(0);
  const uint o = (uint)(gid % O);
  const size_t r = gid / O;
  real s = bias[o];
  __global const real* xr = x + r * I;
  for (uint i = 0; i < I; ++i) s += xr[i] * w[(size_t)i * O + o];
  y[gid] = relu ? fmax(s, (real)0) : s;
}

// One work-item per (row, channel). Row (b, n, a)'s points: (b*3 + a)*S + first[b, n], count[b, n].
__kernel void mean_pool_forward(const uint N, const uint S, const uint C, __global const uint* first,
                                __global const uint* count, __global const real* x, __global real* y) {
  const size_t gid = get_global_id(0);
  const uint ch = (uint)(gid % C);
  const uint r = (uint)(gid / C);
  const uint a = r % 3u, bn = r / 3u, b = bn / N;
  const uint c = count[bn];
  real s = (real)0;
  const size_t p0 = ((size_t)b * 3u + a) * S + first[bn];
  for (uint j = 0; j < c; ++j) s += x[(p0 + j) * C + ch];
  y[gid] = c ? s / (real)c : (real)0;
}

// lambda' = 0.5 + y (the encoder starts near the middle of the tight bounds; matches the reference).
__kernel void encoder_output_forward(__global const real* y, __global real* lambda_local) {
  const uint r = get_global_id(0);
  lambda_local[r] = (real)0.5 + y[r];
}
