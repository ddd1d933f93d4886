// SPDX-License-Identifier: MIT
// nkd's public facade for rays (library nkd::rt, needs Embree): a BVH over a triangle mesh, built
// by any builder (the neural hybrid, the greedy/binned/oracle hybrids, Embree's builder over the
// whole scene, or Embree's own scene), and rays traced against it.
//
//   nkd::RayScene scene(mesh);                 // neural hybrid, HIGH quality leaves
//   scene.intersect(rays, hits);               // closest hit: t, triangle, barycentrics
//   scene.occluded(rays, occluded);            // any hit in (tnear, tfar]
//
// Triangle ids in hits are the mesh's own, zero-area triangles included (they are never hit).
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "nkd/bvh/build_embree.h"
#include "nkd/bvh/traverse.h"
#include "nkd/nkd.h"

namespace nkd {

/// The builders of a ray scene: the k-d tree's (as hybrid BVH tops; kFull: Embree's builder over the
/// whole scene into nkd's layout) and kEmbree.
inline const std::vector<Builder> kRayBuilders = {Builder::kNeural, Builder::kGreedy, Builder::kBinned,
                                                  Builder::kOracle, Builder::kFull,   Builder::kEmbree};

/// How a hybrid's top cells are built below the top (leaf_scenes.h): kBvh, Embree's custom-BVH
/// builder per cell into nkd's layout over cell-clipped triangles, traced by nkd (its SAH cost is
/// reported); kScene, the cells as a partition of the triangles by centroid, an Embree scene per
/// cell (Embree's native builder, 2-3x faster at HIGH) under one Embree scene of their instances,
/// traced by rtcIntersect1 (no SAH cost: the trees are Embree's).
enum class RayLeaves { kBvh, kScene };
RayLeaves parse_ray_leaves(const std::string& s);  ///< "bvh" | "scene"
const char* to_string(RayLeaves l);

struct RayOptions {
  /// neural | greedy | binned | oracle (hybrids: top k-d tree, Embree's builder per leaf) | full
  /// (Embree's builder over the whole scene into nkd's layout) | embree (Embree's own scene and
  /// rtcIntersect1, the reference).
  Builder builder = Builder::kNeural;
  BvhQuality quality = BvhQuality::kHigh;  ///< high: spatial splits; medium: binned SAH
  RayLeaves leaves = RayLeaves::kBvh;      ///< hybrids: what is built below the top
  uint32_t max_leaf = 8;                   ///< 1..32
  /// HIGH: the spatial splits' budget, extra references x the references of each Embree build
  /// (the whole scene, or each cell of a hybrid), in [0, 4]; Embree's own scene build uses 0.2;
  /// 0: no spatial splits. The Embree-scene leaves (kScene) and builder kEmbree ignore it.
  double split_capacity = 0.2;
  int depth = -1;                          ///< top depth; -1: the policy (neural) or 4
  size_t samples = 2048;
  uint64_t seed = 1;
  std::string model;  ///< neural: .nkdm; "" the bundled SAH model
  Inference inference = Inference::kRecursive;
  int threads = 0;  ///< 0: thread_count()
};

class RayScene {
 public:
  /// Validates the mesh (finite, within kMaxCoordinate, indices in range: InputError naming
  /// `source`), drops zero-area triangles for the build (ids stay the mesh's) and builds.
  RayScene(const Mesh& mesh, const RayOptions& options = {}, Device* device = nullptr,
           const std::string& source = "<mesh>");
  ~RayScene();
  RayScene(const RayScene&) = delete;
  RayScene& operator=(const RayScene&) = delete;

  /// Closest hits, in ray order; threaded (`threads` 0: thread_count()). A ray with a component
  /// beyond kMaxCoordinate is an InvalidArgument naming its row; NaN or zero directions miss.
  void intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits, int threads = 0) const;
  void occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occluded, int threads = 0) const;

  size_t triangles() const { return triangles_; }
  /// What the build cost and made: builder, quality, sah_cost, nodes, ms_build, top, neural, ...
  const std::string& report_json() const { return report_; }
  /// The BVH (nullptr for builder embree and for leaves kScene).
  const Bvh* bvh() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
  size_t triangles_ = 0;
  std::string report_;
};

/// Rays from an (N, 6) row-major float array (origin, direction), tnear and tfar for all; throws
/// InputError(source) naming the row of a component beyond kMaxCoordinate. `zero_directions`
/// receives how many rows have a zero direction (they miss).
std::vector<Ray> rays_from_rows(const float* rows, size_t n, float tnear, float tfar, const std::string& source,
                                size_t* zero_directions = nullptr);

}  // namespace nkd
