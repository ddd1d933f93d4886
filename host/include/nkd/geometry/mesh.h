// SPDX-License-Identifier: MIT
// Triangle meshes and point sets, the two kinds of primitive the builders take.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/core/bbox.h"

namespace nkd {

/// A triangle soup in world space: positions plus triangles indexing them.
struct Mesh {
  std::vector<Vec3> positions;
  std::vector<UVec3> triangles;

  size_t triangle_count() const { return triangles.size(); }
  Vec3 vertex(size_t tri, int k) const { return positions[triangles[tri][k]]; }
  Bounds triangle_bounds(size_t tri) const {
    Bounds b;
    for (int k = 0; k < 3; ++k) b.grow(vertex(tri, k));
    return b;
  }
  Bounds bounds() const;
  /// Twice the area of triangle `tri`, in double.
  double double_area(size_t tri) const;
};

/// Bounds of a point set (empty box for no points).
Bounds bounds_of(const std::vector<Vec3>& points);

/// What validation found: counts of what was rejected or dropped.
struct MeshReport {
  size_t input_triangles = 0;
  size_t zero_area_dropped = 0;     ///< triangles of zero area (repeated or collinear vertices)
  size_t non_triangle_skipped = 0;  ///< primitives of mode points/lines, skipped
};

/// Coordinates beyond this magnitude are refused: squared differences of float32 coordinates stay
/// finite up to it ((2e18)^2 < FLT_MAX), and Embree asserts on rays and boxes past about 1.8e18.
constexpr float kMaxCoordinate = 1e18f;
/// A non-degenerate point set must span at least this much (largest extent): below it, squared
/// distances between neighbours fall below float32's normal range.
constexpr double kMinExtent = 1e-15;

/// Throws InputError(path) naming the count and first index of non-finite coordinates, or of
/// coordinates beyond kMaxCoordinate.
void validate_points(const std::vector<Vec3>& points, const std::string& path);

/// Throws InputError(path) when a point set's box spans more than 0 but less than kMinExtent.
void validate_point_extent(const Bounds& box, const std::string& path);

/// Drops zero-area triangles in place and counts them; non-finite vertices, or vertices beyond
/// kMaxCoordinate, are an InputError.
void validate_mesh(Mesh& mesh, const std::string& path, MeshReport& report);

}  // namespace nkd
