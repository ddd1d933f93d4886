// SPDX-License-Identifier: MIT
// adam_step [P]: one Adam update (Kingma & Ba) in place on the gradient times grad_scale (1, or
// the global-norm clip's factor: nkd-train --clip); c1 = 1 - beta1^t, c2 = 1 - beta2^t are
// computed on the host in double. m, v, params are overwritten.
#include "nkd_common.clh"

__kernel void adam_step(const real lr, const real beta1, const real beta2, const real eps, const real c1, const real c2,
                        const real grad_scale, __global const real* grad, __global real* m, __global real* v,
                        __global real* params) {
  const uint i = get_global_id(0);
  const real g = grad[i] * grad_scale;
  const real mi = beta1 * m[i] + ((real)1 - beta1) * g;
  const real vi = beta2 * v[i] + ((real)1 - beta2) * g * g;
  m[i] = mi;
  v[i] = vi;
  params[i] -= lr * (mi / c1) / (sqrt(vi / c2) + eps);
}
