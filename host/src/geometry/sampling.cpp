// SPDX-License-Identifier: MIT
#include "nkd/geometry/sampling.h"

#include <algorithm>
#include <cmath>
#include <unordered_set>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"

namespace nkd {
namespace {

// Uniform point on a triangle from two uniforms (Osada et al. square-root warp), in double.
Vec3 point_on_triangle(const Mesh& mesh, size_t tri, double u, double v) {
  double su = std::sqrt(u);
  double b0 = 1.0 - su, b1 = su * (1.0 - v), b2 = su * v;
  DVec3 p = b0 * DVec3(mesh.vertex(tri, 0)) + b1 * DVec3(mesh.vertex(tri, 1)) + b2 * DVec3(mesh.vertex(tri, 2));
  return Vec3(p);
}

void require_triangles(const Mesh& mesh) {
  if (mesh.triangles.empty()) throw InvalidArgument("sampling: the mesh has no triangles");
}

// Each sample i uses its own substream, so the result is independent of the thread count.
template <class Pick>
std::vector<Vec3> sample_with(const Mesh& mesh, size_t n, uint64_t seed, Pick pick) {
  std::vector<Vec3> out(n);
  const size_t kChunk = 4096;
  size_t chunks = (n + kChunk - 1) / kChunk;
  Rng base(seed);
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c) {
      Rng rng = base.fork(c);
      for (size_t i = c * kChunk; i < std::min(n, (c + 1) * kChunk); ++i) {
        size_t tri = pick(rng);
        double u = rng.uniform(), v = rng.uniform();
        out[i] = point_on_triangle(mesh, tri, u, v);
      }
    }
  });
  return out;
}

}  // namespace

std::vector<Vec3> sample_surface_area_weighted(const Mesh& mesh, size_t n, uint64_t seed) {
  require_triangles(mesh);
  // Cumulative areas in double; a uniform in [0, total) picks a triangle by binary search.
  std::vector<double> cdf(mesh.triangle_count());
  double acc = 0;
  for (size_t t = 0; t < cdf.size(); ++t) cdf[t] = (acc += mesh.double_area(t));
  if (!(acc > 0)) throw InvalidArgument("sampling: the mesh has zero total area");
  return sample_with(mesh, n, seed, [&](Rng& rng) {
    double x = rng.uniform() * acc;
    size_t t = size_t(std::upper_bound(cdf.begin(), cdf.end(), x) - cdf.begin());
    return std::min(t, cdf.size() - 1);
  });
}

std::vector<Vec3> sample_triangles_uniform(const Mesh& mesh, size_t n, uint64_t seed) {
  require_triangles(mesh);
  size_t count = mesh.triangle_count();
  return sample_with(mesh, n, seed, [&](Rng& rng) { return size_t(rng.below(count)); });
}

std::vector<uint32_t> subsample_indices(size_t n, size_t m, uint64_t seed) {
  std::vector<uint32_t> idx;
  if (m >= n) {
    idx.resize(n);
    for (size_t i = 0; i < n; ++i) idx[i] = uint32_t(i);
    return idx;
  }
  // Floyd's algorithm: m distinct values, O(m) expected, no O(n) scratch.
  Rng rng(seed);
  std::unordered_set<uint32_t> chosen;
  chosen.reserve(m * 2);
  for (size_t j = n - m; j < n; ++j) {
    uint32_t t = uint32_t(rng.below(j + 1));
    if (!chosen.insert(t).second) chosen.insert(uint32_t(j));
  }
  idx.assign(chosen.begin(), chosen.end());
  std::sort(idx.begin(), idx.end());
  return idx;
}

std::vector<Vec3> subsample(const std::vector<Vec3>& points, size_t m, uint64_t seed) {
  std::vector<Vec3> out;
  for (uint32_t i : subsample_indices(points.size(), m, seed)) out.push_back(points[i]);
  return out;
}

RootTransform RootTransform::fit(const Bounds& world) {
  RootTransform t;
  if (world.is_empty()) return t;
  t.origin = world.lo;
  float e = world.max_extent();
  // A single point (zero extent) maps to the origin with unit scale.
  t.scale = e > 0 ? 1.0f / e : 1.0f;
  return t;
}

std::vector<Vec3> to_root_space(const std::vector<Vec3>& points, const RootTransform& t) {
  std::vector<Vec3> out(points.size());
  for (size_t i = 0; i < points.size(); ++i) out[i] = t.to_root(points[i]);
  return out;
}

}  // namespace nkd
