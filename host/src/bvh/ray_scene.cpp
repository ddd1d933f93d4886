// SPDX-License-Identifier: MIT
// The ray facade (nkd/nkd_rt.h): the BVH of any builder, or Embree's own scene, behind one call.
#include "nkd/nkd_rt.h"

#include <cmath>
#include <nlohmann/json.hpp>

#include "nkd/bvh/embree_scene.h"
#include "nkd/bvh/leaf_scenes.h"
#include "nkd/bvh/pipeline.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/mesh.h"

using nlohmann::json;

namespace nkd {

struct RayScene::Impl {
  Mesh mesh;                  // the triangles built over (zero-area ones dropped)
  std::vector<uint32_t> ids;  // mesh triangle -> the caller's triangle id (empty: the same)
  RtBuildReport rep;
  std::unique_ptr<BvhTracer> tracer;
  std::unique_ptr<EmbreeScene> embree;
  std::unique_ptr<LeafScenes> scenes;

  // A hybrid with Embree scenes below its top (leaf_scenes.h); returns its report.
  json build_scenes(const RtBuildRequest& req, const TopBuilder& top) {
    rep.request = req;
    rep.triangles = mesh.triangle_count();
    KdTree kd = build_rt_top(mesh, req, top, rep);
    LeafScenesReport ls;
    scenes = std::make_unique<LeafScenes>(kd, mesh, req.bvh.quality, &ls);
    return {{"builder", to_string(req.builder)},
            {"quality", to_string(req.bvh.quality)},
            {"expansion", "scene"},
            {"ms_build", rep.ms_top + ls.ms_total()},
            {"top", {{"depth", rep.top_depth}, {"leaves", rep.top_leaves}, {"empty", ls.empty_leaves}}},
            {"duplication", ls.duplication()},
            {"references", ls.references},
            {"ms",
             {{"samples", rep.ms_samples},
              {"top", rep.ms_top},
              {"distribute", ls.ms_distribute},
              {"leaf_builds", ls.ms_leaves}}}};
  }

  // Embree's own scene over the whole mesh (builder embree, and the scene expansion's fallback).
  json build_embree_scene(Builder b, BvhQuality q) {
    embree = std::make_unique<EmbreeScene>(mesh, q);
    return {{"builder", to_string(b)}, {"quality", to_string(q)}, {"ms_build", embree->build_ms()}};
  }

  void map(Hit& h) const {
    if (h.hit() && !ids.empty()) h.tri = ids[h.tri];
  }
};

namespace {

void check_ray(const Ray& r, size_t row) {
  for (int k = 0; k < 3; ++k)
    if (std::fabs(r.org[k]) > kMaxCoordinate || std::fabs(r.dir[k]) > kMaxCoordinate)
      throw InvalidArgument("ray " + std::to_string(row) +
                            ": a component beyond +-1e18 (Embree's and float32 distances' range)");
}

// Embree asserts on rays it calls invalid; those nkd's tracer would miss are answered here.
bool embree_can_trace(const Ray& r) {
  for (int k = 0; k < 3; ++k)
    if (!std::isfinite(r.org[k]) || !std::isfinite(r.dir[k])) return false;
  return r.dir != Vec3(0.0f) && r.tnear >= 0.0f && !(r.tfar < r.tnear) && !std::isnan(r.tfar);
}

// The report of a BVH in nkd's layout (builder full or a hybrid with leaves kBvh).
json bvh_info(const RtBuildReport& r, Builder b) {
  const RtBuildRequest& req = r.request;
  json info = {{"builder", to_string(b)},      {"quality", to_string(req.bvh.quality)},
               {"max_leaf", req.bvh.max_leaf}, {"sah_cost", r.cost.normalised},
               {"nodes", r.bvh.nodes.size()},  {"leaves", r.bvh.leaf_count()},
               {"depth", r.bvh.depth()},       {"references", r.bvh.prim_indices.size()},
               {"ms_build", r.ms_build()}};
  if (req.bvh.quality == BvhQuality::kHigh) info["split_capacity"] = req.bvh.split_capacity;
  if (req.builder != Builder::kFull) {
    info["top"] = {{"depth", r.top_depth}, {"leaves", r.top_leaves}, {"kd_nodes", r.bvh.kd_nodes}};
    info["expansion"] = "bvh";
    info["duplication"] = r.hybrid.duplication();
    info["ms"] = {{"samples", r.ms_samples},
                  {"top", r.ms_top},
                  {"distribute_clip", r.hybrid.ms_distribute},
                  {"leaf_builds", r.hybrid.ms_leaves},
                  {"assemble", r.hybrid.ms_assemble}};
  }
  return info;
}

}  // namespace

RayLeaves parse_ray_leaves(const std::string& s) {
  if (s == "bvh") return RayLeaves::kBvh;
  if (s == "scene") return RayLeaves::kScene;
  throw InvalidArgument("unknown leaves '" + s + "' (expected bvh or scene)");
}

const char* to_string(RayLeaves l) { return l == RayLeaves::kScene ? "scene" : "bvh"; }

std::vector<Ray> rays_from_rows(const float* rows, size_t n, float tnear, float tfar, const std::string& source,
                                size_t* zero_directions) {
  if (!(tnear >= 0.0f) || std::isnan(tfar)) throw InvalidArgument("rays need tnear >= 0 and a tfar that is a number");
  std::vector<Ray> rays(n);
  size_t zero = 0;
  for (size_t i = 0; i < n; ++i) {
    const float* r = rows + 6 * i;
    for (int k = 0; k < 6; ++k)
      if (std::fabs(r[k]) > kMaxCoordinate)
        throw InputError(source, "row " + std::to_string(i) + ": ray component " + std::to_string(k) +
                                     " beyond +-1e18 (Embree's and float32 distances' range)");
    rays[i].org = Vec3(r[0], r[1], r[2]);
    rays[i].dir = Vec3(r[3], r[4], r[5]);
    rays[i].tnear = tnear;
    rays[i].tfar = tfar;
    zero += rays[i].dir == Vec3(0.0f);
  }
  if (zero_directions) *zero_directions = zero;
  return rays;
}

RayScene::RayScene(const Mesh& mesh, const RayOptions& o, Device* device, const std::string& source)
    : impl_(std::make_unique<Impl>()) {
  const Builder b = o.builder;
  if (o.max_leaf < 1 || o.max_leaf > 32) throw InvalidArgument("max_leaf must be in [1, 32]");
  if (!(o.split_capacity >= 0.0 && o.split_capacity <= kMaxSplitCapacity))
    throw InvalidArgument("split_capacity must be in [0, " + std::to_string(int(kMaxSplitCapacity)) + "]");
  if (o.depth < -1 || o.depth > (b == Builder::kOracle ? 6 : 12))
    throw InvalidArgument("depth " + std::to_string(o.depth) + " is beyond the builder's limit");
  if (o.samples < 1) throw InvalidArgument("samples must be at least 1");
  ScopedThreads threads(o.threads);
  for (size_t t = 0; t < mesh.triangles.size(); ++t)
    for (int k = 0; k < 3; ++k)
      if (mesh.triangles[t][k] >= mesh.positions.size())
        throw InputError(source, "triangle " + std::to_string(t) + " indexes vertex " +
                                     std::to_string(mesh.triangles[t][k]) + " of " +
                                     std::to_string(mesh.positions.size()));
  Impl& m = *impl_;
  m.mesh = mesh;
  MeshReport report;
  validate_mesh(m.mesh, source, report);
  if (report.zero_area_dropped > 0) {
    m.ids.reserve(m.mesh.triangle_count());
    for (size_t t = 0; t < mesh.triangles.size(); ++t)
      if (mesh.double_area(t) > 0.0) m.ids.push_back(uint32_t(t));
    NKD_CHECK(m.ids.size() == m.mesh.triangle_count()) << "zero-area triangles counted twice differently";
  }
  triangles_ = mesh.triangle_count();
  if (m.mesh.triangle_count() == 0) throw InputError(source, "no triangle of non-zero area");
  json info;
  if (b == Builder::kEmbree) {
    info = m.build_embree_scene(b, o.quality);
  } else {
    RtBuildRequest req;
    req.builder = b;
    req.bvh.quality = o.quality;
    req.bvh.max_leaf = o.max_leaf;
    req.bvh.split_capacity = o.split_capacity;
    req.depth = o.depth >= 0 ? o.depth : 4;
    req.samples = o.samples;
    req.seed = o.seed;
    std::unique_ptr<NeuralTop> neural;
    std::unique_lock<std::mutex> lock;
    if (b == Builder::kNeural) {
      Device& dev = device ? *device : Device::shared();
      lock = dev.lock();
      neural = make_neural_top(dev, Task::kRt, CostKind::kSah, o.model, o.inference, m.mesh.triangle_count(), o.depth);
      req.depth = neural->choice.depth;
      if (!neural->choice.neural) {
        lock = {};
        req.builder = Builder::kFull;  // the policy's fallback: Embree's builder over the whole scene
      }
    }
    const TopBuilder top = neural && neural->choice.neural ? neural->top : TopBuilder();
    if (o.leaves == RayLeaves::kScene && req.builder == Builder::kFull) {
      // The policy's fallback for this expansion: Embree's own scene over the whole mesh.
      info = m.build_embree_scene(b, o.quality);
      info["expansion"] = "scene";
    } else if (o.leaves == RayLeaves::kScene) {
      info = m.build_scenes(req, top);
      lock = {};
    } else {
      m.rep = build_rt(m.mesh, req, top);
      lock = {};
      info = bvh_info(m.rep, b);
      m.tracer = std::make_unique<BvhTracer>(m.rep.bvh, m.mesh);
    }
    if (neural) info["neural"] = json::parse(neural->info_json());
  }
  info["triangles"] = triangles_;
  info["zero_area_triangles"] = report.zero_area_dropped;
  report_ = info.dump();
}

RayScene::~RayScene() = default;

const Bvh* RayScene::bvh() const { return impl_->tracer ? &impl_->rep.bvh : nullptr; }

void RayScene::intersect(const std::vector<Ray>& rays, std::vector<Hit>& hits, int threads) const {
  for (size_t i = 0; i < rays.size(); ++i) check_ray(rays[i], i);
  ScopedThreads scoped(threads);
  const Impl& m = *impl_;
  if (m.tracer) {
    m.tracer->intersect(rays, hits);
  } else {
    hits.assign(rays.size(), Hit());
    parallel_for_dynamic(rays.size(), 1024, [&](size_t b, size_t e) {
      for (size_t i = b; i < e; ++i)
        if (embree_can_trace(rays[i])) hits[i] = m.scenes ? m.scenes->intersect(rays[i]) : m.embree->intersect(rays[i]);
    });
  }
  if (!m.ids.empty())
    for (Hit& h : hits) m.map(h);
}

void RayScene::occluded(const std::vector<Ray>& rays, std::vector<uint8_t>& occ, int threads) const {
  for (size_t i = 0; i < rays.size(); ++i) check_ray(rays[i], i);
  ScopedThreads scoped(threads);
  const Impl& m = *impl_;
  if (m.tracer) return m.tracer->occluded(rays, occ);
  occ.assign(rays.size(), 0);
  parallel_for_dynamic(rays.size(), 1024, [&](size_t b, size_t e) {
    for (size_t i = b; i < e; ++i)
      if (embree_can_trace(rays[i])) occ[i] = m.scenes ? m.scenes->occluded(rays[i]) : m.embree->occluded(rays[i]);
  });
}

}  // namespace nkd
