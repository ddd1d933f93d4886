// SPDX-License-Identifier: MIT
#include "nkd/geometry/mesh.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"

namespace nkd {

namespace {

// The union of grow(i, part) over i < n, on every thread: fixed chunks of at least 2^min_log2
// items merged in order (min and max are exact, so the result is the same on any thread count).
template <class Grow>
Bounds chunked_bounds(size_t n, int min_log2, Grow grow) {
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(16, n >> min_log2));
  std::vector<Bounds> part(chunks);
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c)
      for (size_t i = n * c / chunks, e = n * (c + 1) / chunks; i < e; ++i) grow(i, part[c]);
  });
  Bounds b;
  for (const Bounds& p : part) b.grow(p);
  return b;
}

}  // namespace

Bounds Mesh::bounds() const {
  return chunked_bounds(triangles.size(), 15, [&](size_t i, Bounds& b) {
    for (int k = 0; k < 3; ++k) b.grow(positions[triangles[i][k]]);
  });
}

double Mesh::double_area(size_t tri) const {
  DVec3 a(vertex(tri, 0)), b(vertex(tri, 1)), c(vertex(tri, 2));
  return glm::length(glm::cross(b - a, c - a));
}

Bounds bounds_of(const std::vector<Vec3>& points) {
  return chunked_bounds(points.size(), 16, [&](size_t i, Bounds& b) { b.grow(points[i]); });
}

static bool finite3(const Vec3& p) { return std::isfinite(p.x) && std::isfinite(p.y) && std::isfinite(p.z); }

namespace {
std::string format_g(double v) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", v);
  return b;
}
bool in_range(const Vec3& p) {
  return std::abs(p.x) <= kMaxCoordinate && std::abs(p.y) <= kMaxCoordinate && std::abs(p.z) <= kMaxCoordinate;
}
// The first offending index of `what` beyond kMaxCoordinate, as an InputError.
template <class Get>
void check_range(size_t n, Get get, const std::string& path, const char* what, const char* whats) {
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < n; ++i)
    if (!in_range(get(i)) && bad++ == 0) first = i;
  if (bad)
    throw InputError(path, std::to_string(bad) + " " + whats + " with coordinates beyond +-1e18 (first: " + what + " " +
                               std::to_string(first) +
                               "): squared distances and Embree's rays leave float32's range "
                               "there; rescale the data");
}
}  // namespace

namespace {
// Every coordinate finite and within kMaxCoordinate: one pass over the floats, on every thread
// (|x| <= kMaxCoordinate is false for NaN and Inf as well).
bool all_in_range(const std::vector<Vec3>& points) {
  static_assert(sizeof(Vec3) == 3 * sizeof(float), "Vec3 is three packed floats");
  const size_t n = 3 * points.size(), chunks = std::max<size_t>(1, std::min<size_t>(16, n >> 16));
  const float* f = points.empty() ? nullptr : &points[0].x;
  std::vector<char> ok(chunks, 1);
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c) {
      int out = 0;
      for (size_t i = n * c / chunks, e = n * (c + 1) / chunks; i < e; ++i) out |= !(std::abs(f[i]) <= kMaxCoordinate);
      ok[c] = !out;
    }
  });
  return std::all_of(ok.begin(), ok.end(), [](char c) { return c != 0; });
}
}  // namespace

void validate_points(const std::vector<Vec3>& points, const std::string& path) {
  if (all_in_range(points)) return;  // the common case; the passes below name what is wrong
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < points.size(); ++i)
    if (!finite3(points[i]) && bad++ == 0) first = i;
  if (bad)
    throw InputError(
        path, std::to_string(bad) + " points with NaN/Inf coordinates (first: point " + std::to_string(first) + ")");
  check_range(
      points.size(), [&](size_t i) { return points[i]; }, path, "point", "points");
}

void validate_point_extent(const Bounds& box, const std::string& path) {
  const double e = box.max_extent();
  if (e > 0 && e < kMinExtent)
    throw InputError(path, "the points span " + format_g(e) +
                               " (largest extent): below 1e-15, squared distances "
                               "between neighbours fall below float32's normal range; rescale the data");
}

void validate_mesh(Mesh& mesh, const std::string& path, MeshReport& report) {
  size_t bad = 0, first = 0;
  for (size_t i = 0; i < mesh.positions.size(); ++i)
    if (!finite3(mesh.positions[i]) && bad++ == 0) first = i;
  if (bad)
    throw InputError(
        path, std::to_string(bad) + " vertices with NaN/Inf coordinates (first: vertex " + std::to_string(first) + ")");
  check_range(
      mesh.positions.size(), [&](size_t i) { return mesh.positions[i]; }, path, "vertex", "vertices");
  // Drop zero-area triangles: they can never be hit and carry no surface to sample.
  size_t out = 0;
  for (size_t t = 0; t < mesh.triangles.size(); ++t) {
    if (mesh.double_area(t) > 0.0)
      mesh.triangles[out++] = mesh.triangles[t];
    else
      ++report.zero_area_dropped;
  }
  mesh.triangles.resize(out);
}

}  // namespace nkd
