// SPDX-License-Identifier: MIT
// encoder_*_backward: gradients of encoder_forward.cl's layers.
//   dense_backward_input:  grad_x = (grad_y * act') W^T           [R, I]   (overwritten, =)
//   dense_backward_params: grad_w += x^T (grad_y * act'), grad_b += sum_r (grad_y * act')
//                          (accumulated, +=, so levels and batches can be summed; zeroed by the host)
//   mean_pool_backward:    grad_x[p] = grad_y[row(p)] / count     [P, C]   (overwritten)
// One work-item per output element, loops in a fixed order: bit-reproducible, no atomics.
#include "nkd_common.clh"

__kernel void dense_backward_input(const uint I, const uint O, const uint relu, __global const real* y,
                                   __global const real* grad_y, __global const real* w, __global real* grad_x) {
  const size_t gid = get_global_id(0);
  const uint i = (uint)(gid % I);
  const size_t r = gid / I;
  real s = (real)0;
  for (uint o = 0; o < O; ++o) {
    real g = grad_y[r * O + o];
    if (relu && y[r * O + o] <= (real)0) g = (real)0;  // ReLU'(0) = 0, as the reference
    s += g * w[(size_t)i * O + o];
  }
  grad_x[gid] = s;
}

// One work-item per parameter: (i, o) for i < I, then the O biases.
__kernel void dense_backward_params(const uint R, const uint I, const uint O, const uint relu,
                                    __global const real* x, __global const real* y, __global const real* grad_y,
                                    __global real* grad_w, __global real* grad_b) {
  const uint gid = get_global_id(0);
  if (gid < I * O) {
    const uint i = gid / O, o = gid % O;
    real s = (real)0;
    for (uint r = 0; r < R; ++r) {
      real g = grad_y[(size_t)r * O + o];
      if (relu && y[(size_t)r * O + o] <= (real)0) g = (real)0;
      s += x[(size_t)r * I + i] * g;
    }
    grad_w[gid] += s;
  } else {
    const uint o = gid - I * O;
    real s = (real)0;
    for (uint r = 0; r < R; ++r) {
      real g = grad_y[(size_t)r * O + o];
      if (relu && y[(size_t)r * O + o] <= (real)0) g = (real)0;
      s += g;
    }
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
__kernel void dense_backward_params_partial(const uint R, const uint I, const uint O, const uint relu,
                                            const uint block, __global const real* x, __global const real* y,
                                            __global const real* grad_y, __global real* partial) {
  const size_t gid = get_global_id(0);
  const uint P = I * O + O;
  const uint p = (uint)(gid % P);
  const size_t blk = gid / P;
  const size_t r0 = blk * block, r1 = min((size_t)R, r0 + block);
  real s = (real)0;
  if (p < I * O) {
    const uint i = p / O, o = p % O;
    for (size_t r = r0; r < r1; ++r) {
      real g = grad_y[r * O + o];
      if (relu && y[r * O + o] <= (real)0) g = (real)0;
      s += x[r * I + i] * g;
    }
  } else {
    const uint o = p - I * O;
    for (size_t r = r0; r < r1; ++r) {
      real g = grad_y[r * O + o];
      if (relu && y[r * O + o] <= (real)0) g = (real)0;
      s += g;
    }
  }
  partial[gid] = s;
}

__kernel void dense_backward_params_reduce(const uint I, const uint O, const uint blocks,
                                           __global const real* partial, __global real* grad_w,
                                           __global real* grad_b) {
  const uint p = get_global_id(0);
  const uint P = I * O + O;
  real s = (real)0;
  for (uint b = 0; b < blocks; ++b) s += partial[(size_t)b * P + p];
  if (p < I * O)
    grad_w[p] += s;
  else
    grad_b[p - I * O] += s;
}
