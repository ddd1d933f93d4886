// SPDX-License-Identifier: MIT
#include "nkd/bvh/pipeline.h"

#include "embree_device.h"

#include "nkd/core/error.h"
#include "nkd/core/timer.h"

namespace nkd {

KdTree build_rt_top(const Mesh& mesh, const RtBuildRequest& req, const TopBuilder& top_override, RtBuildReport& rep) {
  if (req.samples == 0) throw InvalidArgument("build_rt: samples must be positive");
  if (req.depth < 0) throw InvalidArgument("build_rt: top depth must be >= 0");
  TopBuilder builder = top_override;
  if (!builder) {
    if (req.builder == Builder::kNeural)
      throw InvalidArgument("build_rt: the neural builder needs a model (TopBuilder)");
    BuildRequest b = make_request(Task::kRt, req.builder);
    builder = top_builder(b);
  }
  Timer t;
  std::vector<Vec3> samples = rt_top_samples(mesh, req.samples, req.seed);
  rep.ms_samples = t.ms();
  CostParams cp = default_cost(Task::kRt);
  cp.cost_traversal = req.bvh.cost_traversal;
  cp.cost_intersect = req.bvh.cost_intersect;
  CostModel cm(cp, mesh.bounds());
  t.reset();
  KdTree top = builder(samples, bounds_of(samples), cm, req.depth);
  rep.ms_top = t.ms();
  rep.top_depth = top.depth();
  rep.top_leaves = top.leaf_count();
  return top;
}

RtBuildReport build_rt(const Mesh& mesh, const RtBuildRequest& req, const TopBuilder& top_override) {
  if (mesh.triangle_count() == 0) throw InvalidArgument("build_rt: the mesh has no triangles");
  RtBuildReport rep;
  rep.request = req;
  rep.triangles = mesh.triangle_count();
  embree_device();  // Embree's start-up (its thread pool) is the process's, not the build's
  if (req.builder == Builder::kEmbree) throw InvalidArgument("build_rt: Embree's own scene is RayScene's (embree)");
  if (req.builder == Builder::kFull) {
    Timer t;
    rep.bvh = build_bvh_embree(mesh, req.bvh, &rep.full);
    rep.ms_full = t.ms();
  } else {
    KdTree top = build_rt_top(mesh, req, top_override, rep);
    rep.bvh = bvh_from_kdtree(top, mesh, req.bvh, &rep.hybrid);
  }
  rep.cost = bvh_cost(rep.bvh, rep.triangles, req.bvh.cost_traversal, req.bvh.cost_intersect);
  return rep;
}

}  // namespace nkd
