// SPDX-License-Identifier: MIT
// Exact clipping of a triangle against an axis-aligned box (Sutherland-Hodgman on the six planes,
// in double). Used by the SAH k-d builder ("perfect splits", Havran) and the BVH conversion (§6.4).
#pragma once
#include "nkd/core/bbox.h"

namespace nkd {

/// Bounds of (triangle ∩ box); empty when they do not intersect. Exact up to double rounding,
/// then rounded outwards to float so the result always contains the true intersection.
Bounds clip_triangle_bounds(const Vec3& a, const Vec3& b, const Vec3& c, const Bounds& box);

}  // namespace nkd
