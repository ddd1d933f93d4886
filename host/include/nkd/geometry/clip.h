// SPDX-License-Identifier: MIT
// Exact clipping of a triangle against an axis-aligned box (Sutherland-Hodgman on the six planes,
// in double). Used by the SAH k-d builder ("perfect splits", Havran) and the BVH conversion (§6.4).
#pragma once
#include "nkd/core/bbox.h"

namespace nkd {

/// Bounds of (triangle ∩ box); empty when they do not intersect. Exact up to double rounding,
/// then rounded outwards to float so the result always contains the true intersection.
Bounds clip_triangle_bounds(const Vec3& a, const Vec3& b, const Vec3& c, const Bounds& box);

/// A spatial split of a primitive reference (its triangle `v`, its bounds `box`) at the plane
/// x[dim] = pos, the way Embree splits its own triangles: each side's bounds are the triangle's
/// vertices on that side and its edges' crossings of the plane, intersected with the box cut at
/// the plane (the cut box itself where the triangle only touches that side). A crossing is
/// widened by 2^-21 of its edge's magnitude per coordinate, so the bounds stay conservative.
/// Embree calls this for every reference at every spatial bin boundary it crosses (most of a
/// HIGH build), so it is float arithmetic on the vertices, not the exact clip above.
/// SSE2 where the compiler targets it, else split_triangle_bounds_scalar.
void split_triangle_bounds(const Vec3 (&v)[3], const Bounds& box, int dim, float pos, Bounds& left, Bounds& right);

/// The same split in plain float code, one coordinate at a time: the portable form and the
/// reference that the SSE2 form equals to the bit.
void split_triangle_bounds_scalar(const Vec3 (&v)[3], const Bounds& box, int dim, float pos, Bounds& left,
                                  Bounds& right);

}  // namespace nkd
