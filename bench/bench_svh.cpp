// SPDX-License-Identifier: MIT
// nkd_bench_svh (issue 20 item 2): the surface VVH (build_svh.h) against today's greedy VVH tree
// (the fast builder, leaves of 16 points: what `--builder full` builds) per scene. N area-weighted
// surface samples (seed 1); Q queries on the surface (seed 1000) and Q uniform in the bounds (seed
// 2000); 1-NN and radius counts at r = the queries' typical search radius (estimate_query_radius,
// the radius the surface cost uses), on one thread, with the queries in spatial order and as
// generated. The two trees are timed back to back in R interleaved rounds, each call after an
// untimed warm-up on the same tree (bench_common.h time_interleaved); ratios svh / vvh are the
// median of the per-round ratios. Every answer of the two trees must be equal (exact searches,
// ties by index).
//
// With --model, also the neural hybrid expanded by the surface VVH, checked in the surface cost
// (hyb_svh) and unchecked (hyb_svh_nocheck); with --model2 a second model's in the same run
// (hyb2_svh, hyb2_svh_nocheck), e.g. one trained on the surface cost against one trained on VVH.
//
// --costs-only: the trees and their costs, no query timing (scoring models, e.g. seeds).
//
//   nkd_bench_svh [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--rounds R] [--model M.nkdm]
//                 [--model2 M2.nkdm] [--costs-only] [--json F]
#include <cstdio>
#include <functional>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "bench_common.h"
#include "nkd/core/parallel.h"
#include "nkd/core/rng.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/build_svh.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

using namespace nkd;
using json = nlohmann::json;

namespace {

std::vector<Vec3> uniform_in(const Bounds& b, size_t n, uint64_t seed) {
  Rng rng(seed);
  std::vector<Vec3> q(n);
  for (Vec3& p : q)
    for (int a = 0; a < 3; ++a) p[a] = b.lo[a] + float(rng.uniform()) * (b.hi[a] - b.lo[a]);
  return q;
}

struct Trees {
  KdTree vvh, vvh_r, svh;  // VVH at r = 1e-4 (today's), VVH at the queries' radius, surface VVH
  double ms_vvh = 0, ms_vvh_r = 0, ms_svh = 0, cost_vvh = 0, cost_vvh_r = 0, cost_svh = 0;
  float radius = 0;
};

Trees build_both(const std::vector<Vec3>& pts) {
  Trees t;
  const Bounds world = bounds_of(pts);
  CostParams vvh;
  vvh.kind = CostKind::kVvh;
  const CostModel cm(vvh, world);
  GreedyOptions g;
  g.search = SplitSearch::kFast;
  g.min_leaf = kDefaultBucket;
  std::vector<uint32_t> ids(pts.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  Timer timer;
  t.vvh = build_greedy_points(pts, ids, world, cm, g);
  t.ms_vvh = timer.ms();
  t.radius = estimate_query_radius(pts);
  CostParams vvh_r = vvh;
  vvh_r.radius = double(t.radius) / double(world.max_extent());
  timer.reset();
  t.vvh_r = build_greedy_points(pts, ids, world, CostModel(vvh_r, world), g);
  t.ms_vvh_r = timer.ms();
  SvhOptions s;
  s.radius = t.radius;
  s.min_leaf = kDefaultBucket;
  timer.reset();
  t.svh = build_svh_points(pts, s);
  t.ms_svh = timer.ms();
  t.cost_vvh = tree_cost(t.vvh, cm, pts.size()).normalised;
  t.cost_svh = tree_cost(t.svh, cm, pts.size()).normalised;
  t.cost_vvh_r = tree_cost(t.vvh_r, cm, pts.size()).normalised;
  return t;
}

// One query kind on the three indexes (vvh first): per order, back to back; answers compared;
// times relative to vvh's.
json compare(const std::vector<const PointIndex*>& ix, const std::vector<std::string>& names,
             const std::vector<Vec3>& qs, float r, int rounds, const char* what) {
  json out;
  for (QueryOrder order : {QueryOrder::kSpatial, QueryOrder::kInput}) {
    std::vector<std::vector<uint32_t>> ids(ix.size()), counts(ix.size());
    std::vector<std::vector<float>> d(ix.size());
    std::vector<std::function<void(int)>> knn, rad;
    for (size_t k = 0; k < ix.size(); ++k) {
      knn.push_back([&, k](int) { ix[k]->knn_batch(qs, 1, ids[k], d[k], order); });
      rad.push_back([&, k](int) { counts[k] = ix[k]->radius_count_batch(qs, r, order); });
    }
    const auto ms_knn = bench::time_interleaved(rounds, knn, true), ms_rad = bench::time_interleaved(rounds, rad, true);
    json o;
    for (size_t k = 0; k < ix.size(); ++k) {
      if (ids[k] != ids[0] || counts[k] != counts[0])
        throw std::runtime_error(std::string(what) + ": " + names[k] + "'s answers differ from " + names[0] + "'s");
      o[names[k]] = {{"knn1_ms", bench::median(ms_knn[k])},
                     {"radius_ms", bench::median(ms_rad[k])},
                     {"knn1_ratio", bench::median_ratio(ms_knn[k], ms_knn[0])},
                     {"radius_ratio", bench::median_ratio(ms_rad[k], ms_rad[0])}};
    }
    out[to_string(order)] = o;
  }
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  return bench::run_main("nkd_bench_svh", [&] {
    cli::Args args(argc, argv, 1, {"costs-only"}, {"scenes", "scene", "points", "queries", "rounds", "json", "model", "model2",
                                          "inference"});
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "nn");
    std::unique_ptr<bench::NeuralBench> nb2 = bench::neural_from_args(args, "nn", "model2");
    if (nb2->top && !nb->top) throw cli::UsageError("--model2 needs --model");
    const std::string dir = args.str("scenes", shared_scenes_dir());
    const size_t n = size_t(args.integer("points", 1000000, 1000, 1 << 26));
    const size_t q = size_t(args.integer("queries", 100000, 100, 1 << 24));
    const int rounds = int(args.integer("rounds", 5, 1, 100));
    json out = {{"points", n}, {"queries", q}, {"rounds", rounds}, {"scenes", json::array()}};
    for (const SceneEntry& e : bench::selected_scenes(args, dir)) {
      Scene scene = load_gltf(dir + "/" + e.file);
      std::vector<Vec3> pts = sample_surface_area_weighted(scene.mesh, n, 1);
      const std::vector<Vec3> surface = sample_surface_area_weighted(scene.mesh, q, 1000);
      const std::vector<Vec3> uniform = uniform_in(bounds_of(pts), q, 2000);
      Trees t = build_both(pts);
      PointIndex vvh(t.vvh, pts), vvh_r(t.vvh_r, pts), svh(t.svh, pts);
      std::vector<const PointIndex*> ix = {&vvh, &vvh_r, &svh};
      std::vector<std::string> names = {"vvh", "vvh_r", "svh"};
      // A tree's cost in the surface VVH over the surface queries at r (surface_node_costs): the
      // measure the surface trees minimise, deterministic where the times are not.
      auto surface_cost = [&](const KdTree& tree) {
        return surface_node_costs(tree, surface, t.radius, 1.2, 1.0).cost[0];
      };
      // With --model: the neural hybrid expanded by the surface VVH, its top checked on 8192 points
      // in the surface cost (hyb_svh) and unchecked (hyb_svh_nocheck).
      std::vector<std::unique_ptr<PointIndex>> hybrids;
      json hybrid_info = json::object();
      for (const bench::NeuralBench* model : {nb.get(), nb2.get()})
        for (int checked = 1; checked >= 0 && model->top; --checked) {
          BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
          req.expansion = SplitSearch::kSurface;
          req.depth = model->depth;
          req.check = checked ? kCheckPointsNn : 0;
          BuildReport r = run_build_points(pts, req, model->top);
          const std::string name = std::string(model == nb.get() ? "hyb" : "hyb2") + (checked ? "_svh" : "_svh_nocheck");
          hybrid_info[name] = {{"build_ms", r.ms_top + r.ms_check + r.ms_populate + r.ms_expand},
                               {"surface_cost", surface_cost(r.tree)},
                               {"check_pruned", r.check_pruned},
                               {"check_replaced", r.check_replaced},
                               {"leaves", r.leaves}};
          hybrids.push_back(std::make_unique<PointIndex>(std::move(r.tree), pts));
          ix.push_back(hybrids.back().get());
          names.push_back(name);
        }
      json js = {
          {"scene", e.file},
          {"radius", t.radius},
          {"radius_normalised", t.radius / bounds_of(pts).max_extent()},
          {"build_ms", {{"vvh", t.ms_vvh}, {"vvh_r", t.ms_vvh_r}, {"svh", t.ms_svh}}},
          {"vvh_cost", {{"vvh", t.cost_vvh}, {"vvh_r", t.cost_vvh_r}, {"svh", t.cost_svh}}},
          {"surface_cost", {{"vvh", surface_cost(t.vvh)}, {"vvh_r", surface_cost(t.vvh_r)}, {"svh", surface_cost(t.svh)}}},
          {"leaves", {{"vvh", t.vvh.leaf_count()}, {"vvh_r", t.vvh_r.leaf_count()}, {"svh", t.svh.leaf_count()}}},
          {"depth", {{"vvh", t.vvh.depth()}, {"vvh_r", t.vvh_r.depth()}, {"svh", t.svh.depth()}}},
          {"hybrids", hybrid_info}};
      if (args.flag("costs-only")) {
        std::fprintf(stderr, "%-28s surface VVH cost: svh %.4f, vvh %.4f\n", e.file.c_str(),
                     js["surface_cost"]["svh"].get<double>(), js["surface_cost"]["vvh"].get<double>());
        out["scenes"].push_back(js);
        continue;
      }
      set_thread_count(1);
      js["surface"] = compare(ix, names, surface, t.radius, rounds, e.file.c_str());
      js["uniform"] = compare(ix, names, uniform, t.radius, rounds, e.file.c_str());
      set_thread_count(0);
      auto ratio = [&](const char* qs, const char* order, const char* tree, const char* what) {
        return js[qs][order][tree][what].get<double>();
      };
      std::fprintf(stderr,
                   "%-28s / vvh: svh knn1 surface %.3f (input order %.3f) uniform %.3f, radius surface %.3f; "
                   "vvh_r knn1 surface %.3f, radius %.3f\n",
                   e.file.c_str(), ratio("surface", "spatial", "svh", "knn1_ratio"),
                   ratio("surface", "input", "svh", "knn1_ratio"), ratio("uniform", "spatial", "svh", "knn1_ratio"),
                   ratio("surface", "spatial", "svh", "radius_ratio"),
                   ratio("surface", "spatial", "vvh_r", "knn1_ratio"),
                   ratio("surface", "spatial", "vvh_r", "radius_ratio"));
      out["scenes"].push_back(js);
    }
    bench::write_json(args, out);
    return 0;
  });
}
