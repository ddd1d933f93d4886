// SPDX-License-Identifier: MIT
// encoder_*_forward: the per-level encoder (paper §4.1, Fig. 1), one row per (batch, node, axis).
//   encoder_summary_compact: rows' coordinates normalised to the node's tight bounds -> histogram
//     fractions [R, H] (compact architecture)
//   encoder_point_input:     the same coordinates as 1 + t in [1, 2], one per point [P, 1]
//     (paper architecture; point p of row (b, n, a) sits at (b*3 + a)*S + first[b, n] + j)
//   dense_forward:           y = act(x W + bias), [R, I] -> [R, O]; dense_forward_tiled the same
//                            in register tiles (O a multiple of 16)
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
                                      __global const uint* first, __global const uint* count, __global const real* box,
                                      __global const real* tight, __global real* features) {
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
  __global const real* pa = points + (size_t)b * M * 3u + a;  // coordinate a of point 0
  for (uint j = 0; j < c; ++j) {
    real t = safe_div(pa[(size_t)ids[j] * 3u] - lo, ext);
    int k = clamp((int)(t * (real)H), 0, (int)H - 1);  // truncation: the same bin as floor after the clamp
    out[k] += (real)1;
  }
  for (uint h = 0; h < H; ++h) out[h] /= (real)c;
}

// One work-item per row: writes its points' 1 + t into the point-row buffer.
__kernel void encoder_point_input(const uint N, const uint M, const uint S, __global const real* points,
                                  __global const uint* list, __global const uint* first, __global const uint* count,
                                  __global const real* tight, __global real* point_rows) {
  const uint r = get_global_id(0);
  const uint a = r % 3u, bn = r / 3u, b = bn / N;
  const uint c = count[bn];
  const real lo = tight[bn * 6u + a], ext = tight[bn * 6u + 3u + a] - lo;
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global real* out = point_rows + ((size_t)b * 3u + a) * S + first[bn];
  for (uint j = 0; j < c; ++j) out[j] = (real)1 + safe_div(points[((size_t)b * M + ids[j]) * 3u + a] - lo, ext);
}

// One work-item per (row, output). W [I, O] row-major.
__kernel void dense_forward(const uint I, const uint O, const uint relu, __global const real* x, __global const real* w,
                            __global const real* bias, __global real* y) {
  const size_t gid = get_global_id(0);
  const uint o = (uint)(gid % O);
  const size_t r = gid / O;
  real s = bias[o];
  __global const real* xr = x + r * I;
  for (uint i = 0; i < I; ++i) s += xr[i] * w[(size_t)i * O + o];
  y[gid] = relu ? fmax(s, (real)0) : s;
}

// dense_forward in register tiles, for O a multiple of 16: one work-item per (block of 4 rows,
// 16 outputs); each weight vector is loaded once for the 4 rows. Every output is the bias (0
// without has_bias: bias is then not read) plus x[i] w[i, o] summed over i in order, as in
// dense_forward. Also the input gradient of a layer, as grad_y times W transposed.
__kernel void dense_forward_tiled(const uint R, const uint I, const uint O, const uint relu, const uint has_bias,
                                  __global const real* x, __global const real* w, __global const real* bias,
                                  __global real* y) {
  const size_t gid = get_global_id(0);
  const uint chunks = O / 16u, oc = (uint)(gid % chunks);
  const size_t r0 = (gid / chunks) * 4u;
  // Rows past R repeat the last row (read, never stored), so the loop has no branches.
  const size_t r1 = min(r0 + 1u, (size_t)R - 1u), r2 = min(r0 + 2u, (size_t)R - 1u), r3 = min(r0 + 3u, (size_t)R - 1u);
  __global const real *x0 = x + r0 * I, *x1 = x + r1 * I, *x2 = x + r2 * I, *x3 = x + r3 * I;
  __global const real* wc = w + 16u * oc;
  const real16 b = has_bias ? vload16(oc, bias) : (real16)0;
  real16 s0 = b, s1 = b, s2 = b, s3 = b;
  for (uint i = 0; i < I; ++i) {
    const real16 wv = vload16(0, wc + (size_t)i * O);
    s0 += x0[i] * wv;
    s1 += x1[i] * wv;
    s2 += x2[i] * wv;
    s3 += x3[i] * wv;
  }
  if (relu) {
    s0 = fmax(s0, (real16)0);
    s1 = fmax(s1, (real16)0);
    s2 = fmax(s2, (real16)0);
    s3 = fmax(s3, (real16)0);
  }
  vstore16(s0, 0, y + r0 * O + 16u * oc);
  if (r0 + 1u < R) vstore16(s1, 0, y + r1 * O + 16u * oc);
  if (r0 + 2u < R) vstore16(s2, 0, y + r2 * O + 16u * oc);
  if (r0 + 3u < R) vstore16(s3, 0, y + r3 * O + 16u * oc);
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
