// SPDX-License-Identifier: MIT
// nkd_bench_paths: why two k-d trees of about the same VVH cost locate queries at different speeds.
// Per scene, for the hybrid tree (the neural top with nkd build's check, or the greedy top) and the
// greedy tree on all points, over Q surface queries: the mean depth of the leaf a query descends to
// (a point location visits that many inner nodes), and, with the queries in the batch searches'
// spatial (Morton) order, the mean length of the path a query shares with the one before it and
// the mean of the rest: the new nodes per query, the part of a descent that neither the cache nor
// the branch predictor has just seen. Deterministic; not a timing.
//
//   nkd_bench_paths [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--model nn.nkdm]
//                   [--json out.json]
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "args.h"
#include "bench_common.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

using namespace nkd;
using json = nlohmann::json;

namespace {

// The node indices from the root to the leaf holding q.
void descend(const KdTree& t, const Vec3& q, std::vector<uint32_t>& path) {
  path.clear();
  uint32_t i = 0;
  for (;;) {
    path.push_back(i);
    const KdNode& n = t.nodes[i];
    if (n.is_leaf()) return;
    i = q[int(n.axis)] < n.split ? i + 1 : n.right();
  }
}

json path_stats(const KdTree& t, const std::vector<Vec3>& qs, const std::vector<uint32_t>& order) {
  std::vector<uint32_t> prev, cur;
  double depth = 0, shared = 0;
  for (uint32_t j : order) {
    descend(t, qs[j], cur);
    size_t s = 0;
    while (s < cur.size() && s < prev.size() && cur[s] == prev[s]) ++s;
    depth += double(cur.size() - 1);
    shared += double(s);
    prev.swap(cur);
  }
  double n = double(qs.size());
  return {{"nodes", t.nodes.size()},
          {"mean_leaf_depth", depth / n},
          {"spatial_order_shared_path", shared / n},
          {"spatial_order_new_nodes", (depth + n - shared) / n}};
}

}  // namespace

int main(int argc, char** argv) {
  return bench::run_main("nkd_bench_paths", [&] {
    cli::Args args(argc, argv, 1, {"help"}, {"scenes", "scene", "points", "queries", "model", "inference", "json"});
    if (args.flag("help")) {
      std::puts("nkd_bench_paths [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--model nn.nkdm] "
                "[--json out.json]\nPer scene: mean leaf depth of surface queries and, in spatial order, the "
                "path each query shares\nwith the one before it, for the hybrid and the greedy tree.");
      return 0;
    }
    std::string dir = args.str("scenes", shared_scenes_dir());
    const auto [n_points, n_queries] = bench::nn_sizes(args);
    std::vector<SceneEntry> scenes = bench::selected_scenes(args, dir);
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "nn");
    json out;
    out["hybrid_top"] = args.has("model") ? "neural:" + args.str("model", "") : std::string("greedy");
    out["config"] = {{"points", n_points}, {"queries", n_queries}};
    for (const SceneEntry& e : scenes) {
      std::fprintf(stderr, "%s\n", e.file.c_str());
      Scene scene = load_gltf(e.path);
      BuildRequest req;
      req.task = Task::kNn;
      req.nn_points = n_points;
      req.depth = nb->top ? nb->depth : 5;
      req.builder = nb->top ? "neural" : "greedy";
      req.verify = nb->top ? kVerifyPointsNn : 0;  // as nkd build and nkd_bench_nn
      BuildReport hyb = run_build(scene, req, nb->top);
      BuildRequest full_req = req;
      full_req.builder = "full";
      full_req.depth = -1;
      full_req.verify = 0;
      BuildReport full = run_build(scene, full_req);
      std::vector<Vec3> qs = sample_surface_area_weighted(scene.mesh, n_queries, 1000);  // nkd_bench_nn's batch 0
      std::vector<uint32_t> order = spatial_order(qs, full.tree.bounds);
      json js{{"scene", e.file}, {"hybrid", path_stats(hyb.tree, qs, order)}, {"greedy", path_stats(full.tree, qs, order)},
              {"hybrid_top_replaced_by_check", hyb.verify_replaced}};
      out["scenes"].push_back(js);
    }
    bench::write_json(args, out);
    return 0;
  });
}
