// SPDX-License-Identifier: MIT
// The hybrid BVH of paper §6.4: a k-d top tree (neural, greedy or oracle, built on samples) becomes
// the upper part of a BVH. Every triangle goes to each top leaf its bounds overlap, with its bounds
// clipped exactly to the leaf's cell (polygon clipping, not box intersection); each leaf is then
// expanded on its own, in parallel, by Embree's builder (build_embree.h); the upper boxes are
// refitted tightly bottom-up. Empty cells are dropped (their parent becomes its other child).
#pragma once
#include <cstddef>

#include "nkd/bvh/build_embree.h"
#include "nkd/kdtree/kdtree.h"

namespace nkd {

struct HybridBvhReport {
  size_t triangles = 0;
  size_t top_leaves = 0, empty_leaves = 0;
  size_t references = 0;       ///< triangle references after distribution to the top leaves
  size_t leaf_references = 0;  ///< in the final leaves (Embree's spatial splits add more)
  double ms_distribute = 0;    ///< distribution to the top leaves and exact clipping
  double ms_leaves = 0;        ///< the per-leaf Embree builds (parallel)
  double ms_assemble = 0;      ///< refit and splice into one layout
  /// Triangles held by more than one top leaf, as a fraction of the triangle count (paper: 0.4-7.6 %).
  double duplication() const { return triangles ? double(references) / double(triangles) - 1.0 : 0.0; }
  double ms_total() const { return ms_distribute + ms_leaves + ms_assemble; }
};

/// Converts `top` (only its splits are used; its root box grows to the mesh) into a BVH over
/// every triangle of `mesh`, each leaf built with options `o`.
Bvh bvh_from_kdtree(const KdTree& top, const Mesh& mesh, const BvhBuildOptions& o, HybridBvhReport* report = nullptr);

}  // namespace nkd
