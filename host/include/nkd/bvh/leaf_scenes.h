// SPDX-License-Identifier: MIT
// The hybrid with Embree's own scenes below the top: each cell of the top k-d tree holds an
// Embree scene (rtcCommitScene at the build quality) of the triangles that reach it, all built at
// once; a ray walks the top's cells in nkd's traversal and calls rtcIntersect1 in each it enters.
//
// The other expansion (build_from_kdtree.h) builds each cell with Embree's custom-BVH builder
// (rtcBuildBVH) into nkd's own layout over the cell-clipped references: one BVH whose SAH cost can
// be read and whose rays nkd traces. Embree's scene builder is its native one (triangles in its
// own leaf layout, its vectorised binning and splitter) and 2-3x faster at HIGH than rtcBuildBVH
// with callbacks, but its trees are opaque: no SAH cost, and its triangles are not clipped to the
// cell (a triangle reaching two cells is in both scenes whole; the cell box bounds where its part
// can be hit, so every hit is still found).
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
  size_t references = 0;  ///< triangles over all cells (a triangle counts once per cell it reaches)
  double ms_distribute = 0, ms_leaves = 0;
  double ms_total() const { return ms_distribute + ms_leaves; }
  double duplication() const { return triangles ? double(references) / double(triangles) - 1.0 : 0.0; }
};

class LeafScenes {
 public:
  /// Distributes the mesh's triangles to the cells of `top` (populate_triangles) and builds one
  /// Embree scene per non-empty cell at `quality`. `mesh` must outlive the object (its vertices
  /// are copied once, its triangles per cell). A top deeper than 60 levels is an InvalidArgument.
  LeafScenes(const KdTree& top, const Mesh& mesh, BvhQuality quality, LeafScenesReport* report = nullptr);
  ~LeafScenes();
  LeafScenes(const LeafScenes&) = delete;
  LeafScenes& operator=(const LeafScenes&) = delete;

  /// Closest hit in (tnear, tfar] (ties between cells: the smaller triangle id). The ray must be
  /// one Embree can trace (finite, non-zero direction, 0 <= tnear <= tfar).
  Hit intersect(const Ray& ray) const;
  bool occluded(const Ray& ray) const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace nkd
