// SPDX-License-Identifier: MIT
// Deterministic samples (paper §4.1, §6.1): area-weighted surface points, the ray-tracing scheme
// (a triangle uniformly, then a uniform point on it), uniform subsampling of M out of N, and the
// normalised root space in which the neural builder sees its input.
#pragma once
#include <cstdint>
#include <vector>

#include "nkd/geometry/mesh.h"

namespace nkd {

/// `n` points on the surface, each triangle chosen with probability proportional to its area.
std::vector<Vec3> sample_surface_area_weighted(const Mesh& mesh, size_t n, uint64_t seed);

/// `n` points: a triangle chosen uniformly, then a uniform point on it (paper §6.1, ray tracing).
std::vector<Vec3> sample_triangles_uniform(const Mesh& mesh, size_t n, uint64_t seed);

/// Indices of `m` distinct items out of `n`, uniformly, in increasing order (all if m >= n).
std::vector<uint32_t> subsample_indices(size_t n, size_t m, uint64_t seed);

/// `m` of `points`, chosen by subsample_indices.
std::vector<Vec3> subsample(const std::vector<Vec3>& points, size_t m, uint64_t seed);

/// The map from world space to the normalised root space: p' = (p - origin) * scale.
/// One scale for all axes (1 / the largest extent), so the root box fits [0,1]^3 and surface-area
/// ratios are unchanged; a per-axis scale would distort the SAH.
struct RootTransform {
  Vec3 origin{0.0f};
  float scale = 1.0f;

  static RootTransform fit(const Bounds& world);
  Vec3 to_root(const Vec3& p) const { return (p - origin) * scale; }
  Vec3 to_world(const Vec3& q) const { return q / scale + origin; }
  float coord_to_world(int axis, float v) const { return v / scale + origin[axis]; }
};

/// Points mapped into root space.
std::vector<Vec3> to_root_space(const std::vector<Vec3>& points, const RootTransform& t);

}  // namespace nkd
