// SPDX-License-Identifier: MIT
// Rays against a Bvh in host C++: closest hit and any hit, one ray at a time or threaded over
// batches. The ray-triangle test is Moeller-Trumbore in Embree's factorisation (one cross product
// per test against a precomputed normal), so distances agree with rtcIntersect1 to rounding.
// Ties (two triangles at exactly the same distance, e.g. a ray through a shared edge) go to the
// smaller triangle index, so the answer does not depend on the tree or the traversal order.
#pragma once
#include <cstdint>
#include <limits>
#include <vector>

#include "nkd/bvh/bvh.h"
#include "nkd/geometry/mesh.h"

namespace nkd {

/// A ray with a NaN or infinite origin or direction, or a zero direction, hits nothing.
struct Ray {
  Vec3 org{0.0f};
  float tnear = 0.0f;  ///< hits count for tnear < t <= tfar
  Vec3 dir{0.0f, 0.0f, 1.0f};
  float tfar = std::numeric_limits<float>::infinity();
};

struct Hit {
  static constexpr uint32_t kMiss = 0xffffffffu;
  float t = std::numeric_limits<float>::infinity();
  uint32_t tri = kMiss;      ///< triangle index in the mesh, kMiss on a miss
  float u = 0.0f, v = 0.0f;  ///< barycentrics of vertices 1 and 2
  bool hit() const { return tri != kMiss; }
};

/// A triangle prepared for the test: v0, e1 = v0 - v1, e2 = v2 - v0, ng = e2 x e1.
struct PackedTriangle {
  Vec3 v0, e1, e2, ng;
  uint32_t id;
};
PackedTriangle pack_triangle(const Mesh& mesh, uint32_t tri);

/// Four triangles as structure of arrays for the 4-wide test of a leaf (unused lanes: id kMiss
/// and all zero, so their determinant is 0 and they never hit).
struct alignas(16) PackedTriangle4 {
  float v0[3][4], e1[3][4], e2[3][4], ng[3][4];
  uint32_t id[4];
};

/// The end of every triangle test, once the ray is known to pass inside the triangle: the scaled
/// distance tt (t = tt / abs_den) against (tnear, hit.t], and the hit update. The far end is decided
/// on t itself, not on tt <= abs_den * hit.t, so whether a triangle at the current best distance
/// counts does not depend on the order the triangles are tested in; ties keep the smaller id.
inline bool accept_hit(float tt, float abs_den, float u, float v, float tnear, uint32_t id, Hit& hit) {
  if (!(abs_den * tnear < tt)) return false;
  const float t = tt / abs_den;
  if (!(t <= hit.t)) return false;
  if (t == hit.t && id >= hit.tri) return true;
  const float inv = 1.0f / abs_den;
  hit.t = t;
  hit.tri = id;
  hit.u = u * inv;
  hit.v = v * inv;
  return true;
}

/// The one ray-triangle test. Updates `hit` when the triangle is hit at t in (tnear, hit.t] and is
/// nearer, or equally near with a smaller id. Returns whether it was hit at all in that range.
inline bool intersect_triangle(const PackedTriangle& tri, const Vec3& org, const Vec3& dir, float tnear, Hit& hit) {
  const Vec3 c = tri.v0 - org;
  const Vec3 r = glm::cross(c, dir);
  const float den = glm::dot(tri.ng, dir);
  const float abs_den = std::fabs(den);
  const float sgn = den < 0.0f ? -1.0f : 1.0f;
  const float u = glm::dot(r, tri.e2) * sgn;
  const float v = glm::dot(r, tri.e1) * sgn;
  if (!(den != 0.0f && u >= 0.0f && v >= 0.0f && u + v <= abs_den)) return false;
  return accept_hit(glm::dot(tri.ng, c) * sgn, abs_den, u, v, tnear, tri.id, hit);
}

/// Every triangle against the ray: the slow twin the traversal is tested against. It uses the
/// same triangle test as the tracers: fused (FMA) where the CPU has it, see fma_path().
Hit intersect_brute_force(const Mesh& mesh, const Ray& ray);

/// Whether rays use the fused-multiply-add triangle test: x86-64 CPUs with FMA, unless
/// NKD_NO_FMA is set. It rounds each difference of products once, so long rays do not cancel
/// into wrong hits; answers are then the same bits on every FMA machine, and on every other.
bool fma_path();

/// Traversal counters of one batch (summed over rays).
struct TraversalStats {
  uint64_t rays = 0, nodes = 0, leaves = 0, triangles = 0;
};

/// A BVH ready for rays: the triangles repacked in the order its leaves reference them. Holds
/// references to `bvh`, which must outlive it.
class BvhTracer {
 public:
  BvhTracer(const Bvh& bvh, const Mesh& mesh);

  Hit intersect(const Ray& ray, TraversalStats* stats = nullptr) const;
  bool occluded(const Ray& ray, TraversalStats* stats = nullptr) const;
  /// Threaded over chunks of rays; hits[i] answers rays[i]; same answers for any thread count.
  void intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits, int threads = 0) const;
  void occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occluded, int threads = 0) const;

  const Bvh& bvh() const { return bvh_; }

 private:
  template <bool kAny, bool kFma>
  Hit traverse(const Ray& ray, TraversalStats* stats) const;

  const Bvh& bvh_;
  std::vector<PackedTriangle4> tris4_;  // each leaf's triangles in groups of four
  std::vector<uint32_t> group_;         // [prim_indices.size()]: first group of the leaf starting there
  bool fma_;                            // the fused triangle test (fma_path())
};

}  // namespace nkd
