// SPDX-License-Identifier: MIT
// check_finite [n]: flags[i] = 1 where x[i] is NaN or Inf (debug aid; the host counts).
#include "nkd_common.clh"

__kernel void check_finite(__global const real* x, __global uchar* flags) {
  const uint i = get_global_id(0);
  flags[i] = isfinite(x[i]) ? 0 : 1;
}
