// SPDX-License-Identifier: MIT
// bound_penalty_forward [B, N, A]: scale * Lb(lambda') (Eq. 9) for non-empty nodes, 0 otherwise;
// scale = bound_weight * gamma, gamma = 2^(d-k) - 1 (Eq. 10). The host sums (the batch mean).
// The tree loss (Eq. 8) needs only the B root costs and is formed on the host.
#include "nkd_common.clh"

inline real huber(real v, real delta) {
  real a = fabs(v);
  return a <= delta ? (real)0.5 * v * v : delta * (a - (real)0.5 * delta);
}

__kernel void bound_penalty_forward(const real scale, const real huber_delta, __global const uint* count,
                                    __global const real* lambda_local, __global real* penalty) {
  const uint i = get_global_id(0);
  const real x = lambda_local[i];
  real p = (real)0;
  if (x < (real)0) p = huber(x, huber_delta);
  if (x > (real)1) p = huber((real)1 - x, huber_delta);
  penalty[i] = count[i / 3u] ? scale * p : (real)0;
}
