// SPDX-License-Identifier: MIT
// Axis-aligned boxes and the two measures of the paper's cost functions: surface area (SAH, Eq. 5)
// and volume expanded by r on every side (VVH, Eq. 6). Measures are computed in double.
#pragma once
#include <algorithm>
#include <cmath>
#include <limits>

#include "nkd/core/vec.h"

namespace nkd {

/// An axis-aligned box [lo, hi]; empty when lo > hi on any axis.
struct Bounds {
  Vec3 lo{std::numeric_limits<float>::infinity()};
  Vec3 hi{-std::numeric_limits<float>::infinity()};

  static Bounds empty() { return {}; }
  bool is_empty() const { return lo.x > hi.x || lo.y > hi.y || lo.z > hi.z; }
  void grow(const Vec3& p) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  void grow(const Bounds& b) {
    lo = glm::min(lo, b.lo);
    hi = glm::max(hi, b.hi);
  }
  Vec3 extent() const { return is_empty() ? Vec3(0.0f) : hi - lo; }
  bool contains(const Vec3& p) const {
    return p.x >= lo.x && p.x <= hi.x && p.y >= lo.y && p.y <= hi.y && p.z >= lo.z && p.z <= hi.z;
  }
  bool contains(const Bounds& b) const { return b.is_empty() || (contains(b.lo) && contains(b.hi)); }
  bool is_finite() const {
    for (int a = 0; a < 3; ++a)
      if (!std::isfinite(lo[a]) || !std::isfinite(hi[a])) return false;
    return true;
  }
  float max_extent() const {
    Vec3 e = extent();
    return std::max(e.x, std::max(e.y, e.z));
  }
  /// The two children of an axis-aligned split at `pos` on `axis` (paper Eqs. 1-2).
  Bounds left_of(int axis, float pos) const {
    Bounds b = *this;
    b.hi[axis] = pos;
    return b;
  }
  Bounds right_of(int axis, float pos) const {
    Bounds b = *this;
    b.lo[axis] = pos;
    return b;
  }
  bool operator==(const Bounds& o) const { return lo == o.lo && hi == o.hi; }
};

/// Surface area of a box (0 for an empty box).
inline double surface_area(const Bounds& b) {
  if (b.is_empty()) return 0.0;
  double x = double(b.hi.x) - b.lo.x, y = double(b.hi.y) - b.lo.y, z = double(b.hi.z) - b.lo.z;
  return 2.0 * (x * y + y * z + z * x);
}

/// Volume of a box expanded by r on every side (VVH, Eq. 6); 0 for an empty box.
inline double expanded_volume(const Bounds& b, double r) {
  if (b.is_empty()) return 0.0;
  double x = double(b.hi.x) - b.lo.x + 2 * r, y = double(b.hi.y) - b.lo.y + 2 * r, z = double(b.hi.z) - b.lo.z + 2 * r;
  return x * y * z;
}

/// Smallest measure treated as non-zero. A parent whose measure is below it is a degenerate box
/// (a point, or a line for SAH): its children are the same degenerate box, so each gets weight 1.
constexpr double kMeasureEpsilon = 1e-300;

/// w = child / parent (Eq. 5, 6), defined as 1 for a degenerate parent (see kMeasureEpsilon).
inline double measure_ratio(double child, double parent) { return parent > kMeasureEpsilon ? child / parent : 1.0; }

}  // namespace nkd
