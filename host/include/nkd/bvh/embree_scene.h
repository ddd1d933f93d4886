// SPDX-License-Identifier: MIT
// Embree's own scene and rtcIntersect1 over a mesh: the reference every hit is checked against,
// and the external anchor of the ray benchmarks.
#pragma once
#include <memory>
#include <vector>

#include "nkd/bvh/build_embree.h"
#include "nkd/bvh/traverse.h"
#include "nkd/geometry/mesh.h"

namespace nkd {

class EmbreeScene {
 public:
  /// Builds an Embree scene of the mesh's triangles (one geometry, primID = triangle index) at
  /// Embree's build quality `quality` (rtcSetSceneBuildQuality; HIGH adds spatial splits).
  explicit EmbreeScene(const Mesh& mesh, BvhQuality quality = BvhQuality::kMedium);
  ~EmbreeScene();
  EmbreeScene(const EmbreeScene&) = delete;
  EmbreeScene& operator=(const EmbreeScene&) = delete;

  Hit intersect(const Ray& ray) const;  ///< rtcIntersect1
  bool occluded(const Ray& ray) const;  ///< rtcOccluded1
  double build_ms() const { return build_ms_; }

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  double build_ms_ = 0;
};

/// How our hits agree with rtcIntersect1 on the same rays: hit/miss disagreements, distances
/// further apart than 1e-4 relative (far_strict) and also beyond the float resolution of the ray
/// origin (far), and other triangles that are not ties (a tie: both hits within 1e-6 relative of
/// each other, as for a ray through a shared edge, or Embree's triangle hit at our distance by
/// our own test).
struct EmbreeAgreement {
  size_t rays = 0, hits = 0, hit_miss = 0, far = 0, far_strict = 0, other_triangle = 0, ties = 0;
};
EmbreeAgreement compare_with_embree(const Mesh& mesh, const EmbreeScene& embree, const std::vector<Ray>& rays,
                                    const std::vector<Hit>& ours);

}  // namespace nkd
