// SPDX-License-Identifier: MIT
// The leaf term of a top tree's cost (issue 20, item 1). Eq. 4 prices a top leaf at ci N as if it
// stayed one leaf; but every top leaf is expanded, and what its expansion costs per primitive
// spreads 5-24x between leaves (docs/results/leaf_term.md). kExpansion prices a top leaf of N
// primitives in the cell B, whose points have the tight box T, at what its greedy VVH expansion
// costs (relative to B's measure, like every cost of Eq. 4):
//   C(N, B, T) = min(ci N, a ct + P(T) / P(B) g),
//   ln g = b0 + b1 ln N + b2 ln(t_max / r) + b3 ln(t_min / t_max) + b4 ln(t_mid / t_max),
// P the VVH measure (box grown by r), t the sorted extents of T grown by 2r: the expansion first
// cuts B down to T (a ct), then pays g relative to T, a fit over the shared scenes' greedy trees
// (scripts/leaf_term_fit.py). N = scale n: a top built on n of the samples stands for scale n
// primitives. The SAH term (`area`, LeafTerm::fitted_sah) takes P the surface area and t the
// extents of T without r; it has no ln(t_max / r) (b2 = 0), and floors t_min and t_mid at
// 1e-3 t_max in the shape ratios (a flat wall's cell is no singularity). The same function serves the oracle (host), the CPU reference and, as OpenCL C,
// leaf_cost_forward / leaf_cost_backward (kernels/nkd_common.clh), which the tests compare.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <string>

namespace nkd {

enum class LeafTermKind { kLinear, kExpansion };
const char* to_string(LeafTermKind k);
/// InvalidArgument naming the accepted names for any other.
LeafTermKind parse_leaf_term_kind(const std::string& s);

struct LeafTerm {
  LeafTermKind kind = LeafTermKind::kLinear;
  double a = 0;                  ///< the cut to the tight box, in units of ct
  std::array<double, 5> b = {};  ///< ln g's coefficients (above)
  double scale = 1;              ///< primitives per counted point
  bool area = false;             ///< P the surface area (the SAH term), else the VVH measure
  /// The committed fits (docs/results/leaf_term.md, leaf_term_rt.md), scale 1.
  static LeafTerm fitted_vvh();
  static LeafTerm fitted_sah();
  bool linear() const { return kind == LeafTermKind::kLinear; }
  /// The kernels' term (NKD_LEAF_TERM_*, kernels/nkd_constants.h).
  int code() const { return linear() ? 0 : area ? 2 : 1; }
};

/// C of a leaf and its derivatives in n and in the cell's 6 coordinates (lo xyz, hi xyz); T is
/// held fixed (it moves only when points cross, where the count gradient takes over).
struct LeafTermValue {
  double cost = 0, d_n = 0;
  double d_box[6] = {0, 0, 0, 0, 0, 0};
};

/// `box`, `tight`: lo xyz, hi xyz; r the VVH radius in the same units. n = 0 costs 0.
inline LeafTermValue leaf_term_value(const LeafTerm& t, double ct, double ci, double r, double n, const double* box,
                                     const double* tight) {
  LeafTermValue v;
  if (n <= 0) return v;
  if (t.linear()) {
    v.cost = ci * n, v.d_n = ci;
    return v;
  }
  const double N = t.scale * n, grow = t.area ? 0.0 : 2 * r;
  double eb[3], et[3];
  for (int k = 0; k < 3; ++k) {
    eb[k] = std::max(box[3 + k] - box[k], 0.0) + grow;
    et[k] = std::max(tight[3 + k] - tight[k], 0.0) + grow;
  }
  // P: the volume, or the half surface area.
  const double pb = t.area ? eb[0] * eb[1] + eb[1] * eb[2] + eb[2] * eb[0] : eb[0] * eb[1] * eb[2];
  const double pt = t.area ? et[0] * et[1] + et[1] * et[2] + et[2] * et[0] : et[0] * et[1] * et[2];
  double s[3] = {et[0], et[1], et[2]};
  std::sort(s, s + 3);  // t_min, t_mid, t_max
  const double tiny = 1e-30, rs = std::max(r, s[2] * 1e-9 + tiny);
  if (t.area) s[0] = std::max(s[0], 1e-3 * s[2]), s[1] = std::max(s[1], 1e-3 * s[2]);
  const double scale_term = t.area ? 0.0 : t.b[2] * std::log(std::max(s[2], tiny) / rs);
  const double lg = t.b[0] + t.b[1] * std::log(N) + scale_term +
                    t.b[3] * std::log(std::max(s[0], tiny) / std::max(s[2], tiny)) +
                    t.b[4] * std::log(std::max(s[1], tiny) / std::max(s[2], tiny));
  // ln g clamped to [-80, 80] (float's exp stays finite; the fit's ln g is 0-6): a hostile model
  // file cannot turn the costs into inf or NaN.
  const double rho = pb > tiny ? std::min(pt / pb, 1.0) : 1.0, g = std::exp(std::clamp(lg, -80.0, 80.0));
  const double expanded = t.a * ct + rho * g;
  if (ci * N <= expanded) {  // the leaf stays a leaf
    v.cost = ci * N, v.d_n = ci * t.scale;
    return v;
  }
  v.cost = expanded;
  v.d_n = rho * g * t.b[1] / n;  // d/dn of g = exp(b1 ln(scale n) + ...)
  if (pb > tiny && pt < pb)      // d rho / d box = -rho (d ln P / d e_k) on hi, + on lo
    for (int k = 0; k < 3; ++k) {
      const double d = t.area ? rho * g * (eb[(k + 1) % 3] + eb[(k + 2) % 3]) / pb : rho * g / eb[k];
      v.d_box[3 + k] = box[3 + k] > box[k] ? -d : 0.0;
      v.d_box[k] = box[3 + k] > box[k] ? d : 0.0;
    }
  return v;
}

}  // namespace nkd
