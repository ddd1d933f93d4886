// SPDX-License-Identifier: MIT
// The hybrid with Embree's own scenes below the top: the top k-d tree's cells partition the
// triangles by centroid (each triangle in exactly one cell), each non-empty cell becomes an Embree
// scene (rtcCommitScene at the build quality), all built at once, and one Embree scene of
// instances over them (identity transforms) is traced with one rtcIntersect1 per ray.
//
// The other expansion (build_from_kdtree.h) builds each cell with Embree's custom-BVH builder
// (rtcBuildBVH) into nkd's own layout over the cell-clipped references: one BVH whose SAH cost can
// be read and whose rays nkd traces. Embree's scene builder is its native one (triangles in its
// own leaf layout, its vectorised binning and splitter) and 2-3x faster at HIGH than rtcBuildBVH
// with callbacks, but its trees are opaque: no SAH cost. Here the top is an object partition (the
// cells' scenes may overlap where triangles cross a plane), not the k-d top's clipped split.
// (Until 2026-12-22 each cell held every triangle reaching it and a walk of the top called
// rtcIntersect1 per cell entered: 1.2-2x slower rays, docs/results/build_speed.md.)
#pragma once
#include <memory>
#include <vector>

#include "nkd/bvh/build_embree.h"
#include "nkd/bvh/traverse.h"
#include "nkd/geometry/mesh.h"
#include "nkd/kdtree/kdtree.h"

namespace nkd {

struct LeafScenesReport {
  size_t triangles = 0, top_leaves = 0, empty_leaves = 0;
  size_t references = 0;  ///< triangles over all cells (each triangle is in one: the triangle count)
  double ms_distribute = 0, ms_leaves = 0;
  double ms_total() const { return ms_distribute + ms_leaves; }
  double duplication() const { return triangles ? double(references) / double(triangles) - 1.0 : 0.0; }
};

class LeafScenes {
 public:
  /// Distributes the mesh's triangles to the cells of `top` by centroid and builds one Embree
  /// scene per non-empty cell at `quality`, and the scene of their instances. The mesh's vertices
  /// are copied once (shared by the cells' scenes), its triangles per cell.
  LeafScenes(const KdTree& top, const Mesh& mesh, BvhQuality quality, LeafScenesReport* report = nullptr);
  ~LeafScenes();
  LeafScenes(const LeafScenes&) = delete;
  LeafScenes& operator=(const LeafScenes&) = delete;

  /// Closest hit, as Embree's own scene finds it (its interval and its ties). The ray must be
  /// one Embree can trace (finite, non-zero direction, 0 <= tnear <= tfar).
  Hit intersect(const Ray& ray) const;
  bool occluded(const Ray& ray) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nkd
