// SPDX-License-Identifier: MIT
// The ray-tracing build end to end, for any top-tree builder: triangle samples -> top k-d tree of
// depth d (neural, greedy, binned, oracle) -> hybrid BVH (build_from_kdtree.h). The baseline
// ("full") is Embree's builder over the whole scene into the same layout.
#pragma once
#include <string>

#include "nkd/bvh/build_from_kdtree.h"
#include "nkd/kdtree/pipeline.h"

namespace nkd {

struct RtBuildRequest {
  Builder builder = Builder::kGreedy;  ///< full | greedy | binned | oracle | neural (needs a TopBuilder)
  BvhBuildOptions bvh;
  int depth = 4;          ///< top-tree depth (hybrids)
  size_t samples = 2048;  ///< M, a triangle uniformly then a point on it (§6.1)
  uint64_t seed = 1;
};

struct RtBuildReport {
  RtBuildRequest request;
  Bvh bvh;
  BvhCost cost;            ///< SAH (ct, ci of request.bvh) of the final BVH
  HybridBvhReport hybrid;  ///< hybrids: the parts of the conversion
  BvhBuildStats full;      ///< full: Embree's references in and out
  size_t triangles = 0;
  int top_depth = 0;
  size_t top_leaves = 0;
  double ms_samples = 0, ms_top = 0;
  double ms_full = 0;  ///< full: the whole build
  double ms_build() const { return request.builder == Builder::kFull ? ms_full : ms_top + hybrid.ms_total(); }
};

/// The top k-d tree of a hybrid (req.builder greedy | binned | oracle, or `top` for the neural
/// one) over the request's samples; fills rep's ms_samples, ms_top, top_depth and top_leaves.
KdTree build_rt_top(const Mesh& mesh, const RtBuildRequest& req, const TopBuilder& top, RtBuildReport& rep);

/// Builds a BVH of `mesh`; `top` replaces the named top builder (the neural one is passed here).
RtBuildReport build_rt(const Mesh& mesh, const RtBuildRequest& req, const TopBuilder& top = {});

}  // namespace nkd
