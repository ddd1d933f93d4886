// SPDX-License-Identifier: MIT
// BVHs built by Embree 3's custom-BVH builder (rtcBuildBVH) into the project's own layout:
// the baselines over a whole scene, and the per-leaf expansion of the hybrid (paper §6.4).
// HIGH quality is Embree's SAH builder with spatial splits; Embree only splits when a
// splitPrimitive callback is set and the primitive array has spare capacity, so both are given:
// the callback splits the triangle's edges at the plane (as Embree splits its own triangles).
// MEDIUM is Embree's binned SAH without splits.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/bvh/bvh.h"
#include "nkd/geometry/mesh.h"

namespace nkd {

enum class BvhQuality { kMedium, kHigh };
BvhQuality parse_bvh_quality(const std::string& s);  ///< "medium" | "high"
const char* to_string(BvhQuality q);

/// The largest spatial-split budget (BvhBuildOptions::split_capacity) a build accepts.
constexpr double kMaxSplitCapacity = 4.0;

struct BvhBuildOptions {
  BvhQuality quality = BvhQuality::kHigh;
  uint32_t max_leaf = 8;        ///< Embree maxLeafSize (its limit is 32)
  uint32_t sah_block = 4;       ///< Embree sahBlockSize: leaves cost per block of 4 (one 4-wide test)
  float cost_traversal = 1.2f;  ///< SAH constants given to Embree (the project's ct, ci)
  float cost_intersect = 1.0f;
  /// HIGH: spare array capacity for split references, x count, in [0, 4] (Embree's own builder
  /// reserves 1.2x; 0: no spatial splits, the binned SAH build)
  double split_capacity = 0.2;
};

/// A primitive reference: a triangle of the mesh and the bounds of the part of it that counts.
struct BuildPrim {
  Bounds box;
  uint32_t tri = 0;
};

struct BvhBuildStats {
  size_t input_refs = 0;  ///< references given to the builder
  size_t leaf_refs = 0;   ///< references in its leaves (more than input_refs when it split)
};

/// Embree build over `prims` into a self-contained BVH (its own node and id arrays). Empty
/// `prims` is an InvalidArgument. Deterministic for the same input (Embree's builders are).
Bvh build_bvh_embree(const Mesh& mesh, const std::vector<BuildPrim>& prims, const BvhBuildOptions& o,
                     BvhBuildStats* stats = nullptr);

/// The baseline: every triangle of the mesh with its own bounds.
Bvh build_bvh_embree(const Mesh& mesh, const BvhBuildOptions& o, BvhBuildStats* stats = nullptr);

/// Embree's version string, for reports.
std::string embree_version();

}  // namespace nkd
