// SPDX-License-Identifier: MIT
// Gradients of encoder_forward.cl's layers: the kernels of the host ops dense_backward (one layer:
// relu_backward, dense_backward_params or its blocked form, the input gradient) and
// encoder_backward (its layers last to first, mean_pool_backward for the paper architecture).
//   dense_backward_input:  grad_x = grad_y W^T                    [R, I]   (overwritten, =)
//   dense_backward_params: grad_w += x^T grad_y, grad_b += sum_r grad_y
//                          (accumulated, +=, so levels and batches can be summed; zeroed by the host)
//   (grad_y is the layer's output gradient, already masked by relu_backward for a ReLU layer)
//   mean_pool_backward:    grad_x[p] = grad_y[row(p)] / count     [P, C]   (overwritten)
//   relu_backward:         grad_y * act' once per layer, so no dense kernel (nor
//                          dense_forward_tiled for grad_x = grad_y W^T) needs the mask
//   transpose:             W [I, O] -> W^T [O, I]
// One work-item per output element, loops in a fixed order: bit-reproducible, no atomics.
#include "nkd_common.clh"

__kernel void dense_backward_input(const uint I, const uint O, __global const real* grad_y, __global const real* w,
                                   __global real* grad_x) {
  const size_t gid = get_global_id(0);
  const uint i = (uint)(gid % I);
  const size_t r = gid / I;
  real s = (real)0;
  for (uint o = 0; o < O; ++o) s += grad_y[r * O + o] * w[(size_t)i * O + o];
  grad_x[gid] = s;
}

// One work-item per parameter: (i, o) for i < I, then the O biases.
__kernel void dense_backward_params(const uint R, const uint I, const uint O, __global const real* x,
                                    __global const real* grad_y, __global real* grad_w, __global real* grad_b) {
  const uint gid = get_global_id(0);
  if (gid < I * O) {
    const uint i = gid / O, o = gid % O;
    real s = (real)0;
    for (uint r = 0; r < R; ++r) s += x[(size_t)r * I + i] * grad_y[(size_t)r * O + o];
    grad_w[gid] += s;
  } else {
    const uint o = gid - I * O;
    real s = (real)0;
    for (uint r = 0; r < R; ++r) s += grad_y[(size_t)r * O + o];
    grad_b[o] += s;
  }
}

// One work-item per row (b, n, a) and channel: spreads the row's gradient over its points.
__kernel void mean_pool_backward(const uint N, const uint S, const uint C, __global const uint* first,
                                 __global const uint* count, __global const real* grad_y, __global real* grad_x) {
  const size_t gid = get_global_id(0);
  const uint ch = (uint)(gid % C);
  const uint r = (uint)(gid / C);
  const uint a = r % 3u, bn = r / 3u, b = bn / N;
  const uint c = count[bn];
  const size_t p0 = ((size_t)b * 3u + a) * S + first[bn];
  for (uint j = 0; j < c; ++j) grad_x[(p0 + j) * C + ch] = grad_y[gid] / (real)c;
}

// The same sums as dense_backward_params in two stages, for many rows: stage 1 sums each block
// of `block` rows per parameter (one work-item per (block, parameter), parameters fastest) into
// `partial` [blocks, I*O + O] (overwritten); stage 2 adds the blocks in order (+= into the
// gradients). Fixed summation order: bit-reproducible, no atomics.
__kernel void dense_backward_params_partial(const uint R, const uint I, const uint O, const uint block,
                                            __global const real* x, __global const real* grad_y,
                                            __global real* partial) {
  const size_t gid = get_global_id(0);
  const uint P = I * O + O;
  const uint p = (uint)(gid % P);
  const size_t blk = gid / P;
  const size_t r0 = blk * block, r1 = min((size_t)R, r0 + block);
  real s = (real)0;
  if (p < I * O) {
    const uint i = p / O, o = p % O;
    for (size_t r = r0; r < r1; ++r) s += x[r * I + i] * grad_y[r * O + o];
  } else {
    const uint o = p - I * O;
    for (size_t r = r0; r < r1; ++r) s += grad_y[r * O + o];
  }
  partial[gid] = s;
}

__kernel void dense_backward_params_reduce(const uint I, const uint O, const uint blocks, __global const real* partial,
                                           __global real* grad_w, __global real* grad_b) {
  const uint p = get_global_id(0);
  const uint P = I * O + O;
  real s = (real)0;
  for (uint b = 0; b < blocks; ++b) s += partial[(size_t)b * P + p];
  if (p < I * O)
    grad_w[p] += s;
  else
    grad_b[p - I * O] += s;
}

// g * ReLU'(y), ReLU'(0) = 0 as the reference. One work-item per element.
__kernel void relu_backward(__global const real* y, __global const real* grad_y, __global real* grad_masked) {
  const size_t gid = get_global_id(0);
  grad_masked[gid] = y[gid] > (real)0 ? grad_y[gid] : (real)0;
}

// W [I, O] -> WT [O, I]. One work-item per element of WT.
__kernel void transpose(const uint I, const uint O, __global const real* w, __global real* wt) {
  const size_t gid = get_global_id(0);
  const uint o = (uint)(gid / I), i = (uint)(gid % I);
  wt[gid] = w[(size_t)i * O + o];
}

// dense_backward_params_partial in register tiles, for O a multiple of 16 and a gradient already
// masked (relu_backward): per block of `block` rows, T = ceil(I/4) * O/16 work-items each sum
// x[r, i] g[r, o] for 4 inputs and 16 outputs, then O/16 more sum g[r, o] for the biases; rows in
// order from 0, as the untiled kernel, into the same `partial` layout [blocks, I*O + O].
__kernel void dense_backward_params_partial_tiled(const uint R, const uint I, const uint O, const uint block,
                                                  __global const real* x, __global const real* grad,
                                                  __global real* partial) {
  const size_t gid = get_global_id(0);
  const uint chunks = O / 16u, itiles = (I + 3u) / 4u, T = itiles * chunks + chunks;
  const uint t = (uint)(gid % T);
  const size_t blk = gid / T;
  const size_t r0 = blk * block, r1 = min((size_t)R, r0 + block);
  __global real* out = partial + blk * (size_t)(I * O + O);
  if (t >= itiles * chunks) {
    const uint oc = t - itiles * chunks;
    real16 s = (real16)0;
    for (size_t r = r0; r < r1; ++r) s += vload16(0, grad + r * O + 16u * oc);
    vstore16(s, 0, out + I * O + 16u * oc);
    return;
  }
  const uint it = t / chunks, oc = t % chunks, i0 = 4u * it;
  // Inputs past I repeat the last one (summed, never stored).
  const uint i1 = min(i0 + 1u, I - 1u), i2 = min(i0 + 2u, I - 1u), i3 = min(i0 + 3u, I - 1u);
  real16 s0 = (real16)0, s1 = (real16)0, s2 = (real16)0, s3 = (real16)0;
  for (size_t r = r0; r < r1; ++r) {
    const real16 g = vload16(0, grad + r * O + 16u * oc);
    __global const real* xr = x + r * I;
    s0 += xr[i0] * g;
    s1 += xr[i1] * g;
    s2 += xr[i2] * g;
    s3 += xr[i3] * g;
  }
  vstore16(s0, 0, out + (size_t)i0 * O + 16u * oc);
  if (i0 + 1u < I) vstore16(s1, 0, out + (size_t)i1 * O + 16u * oc);
  if (i0 + 2u < I) vstore16(s2, 0, out + (size_t)i2 * O + 16u * oc);
  if (i0 + 3u < I) vstore16(s3, 0, out + (size_t)i3 * O + 16u * oc);
}
