// SPDX-License-Identifier: MIT
// nkd_bench_paths: why two k-d trees of about the same VVH cost locate queries at different speeds.
// Per scene, for the hybrid tree (the neural top with nkd build's check, or the greedy top) and the
// greedy tree on all points, over Q surface queries: the mean depth of the leaf a query descends to
// (a point location visits that many inner nodes), and, with the queries in the batch searches'
// spatial (Morton) order, the mean length of the path a query shares with the one before it and
// the mean of the rest: the new nodes per query, the part of a descent that neither the cache nor
// the branch predictor has just seen. And the work of a search on each tree's own leaves, the
// tree's property that a time measures with noise: per query, the nodes an exact 1-NN search
// visits and the points it measures (depth-first, nearer child first, the far child skipped by
// the incremental box distance), and the same for a radius search at the VVH's r (a node is
// visited where its box is within r of the query: what the VVH counts, for queries uniform in
// volume rather than on the surfaces). Deterministic; not a timing.
//
//   nkd_bench_paths [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--model nn.nkdm]
//                   [--json out.json]
//   nkd_bench_paths --points-file P.npy --queries-file Q.npy [--queries Q] [--model nn.nkdm] [--json out.json]
#include <algorithm>
#include <cstdio>
#include <fstream>
#include <functional>
#include <limits>
#include <nlohmann/json.hpp>
#include <stdexcept>

#include "bench_common.h"
#include "nkd/app/args.h"
#include "nkd/core/error.h"
#include "nkd/core/rng.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/npy.h"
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

// Nodes visited and points in the leaves reached by searches on the tree's own leaves (no bucket
// collapse): depth first, nearer child first, the far child entered where reach(its squared box
// distance) holds; `off` is the query's offset from the node box per axis, `rd` its squared sum.
struct Work {
  const KdTree& t;
  double visits = 0, tests = 0;

  template <class Reach, class Leaf>
  void visit(uint32_t i, const Vec3& q, Vec3 off, float rd, const Reach& reach, const Leaf& leaf) {
    ++visits;
    const KdNode& n = t.nodes[i];
    if (n.is_leaf()) {
      tests += n.count();
      leaf(n);
      return;
    }
    int a = int(n.axis);
    float diff = q[a] - n.split;
    uint32_t near = diff < 0 ? i + 1 : n.right(), far = diff < 0 ? n.right() : i + 1;
    visit(near, q, off, rd, reach, leaf);
    float rd_far = rd - off[a] * off[a] + diff * diff;
    if (reach(rd_far)) {
      off[a] = diff;
      visit(far, q, off, rd_far, reach, leaf);
    }
  }
};

// Exact 1-NN (every point of a reached leaf measured) and radius search at r (every node whose
// box is within r), checked against nkd's own (PointIndex): the same 1-NN distance, and at least
// the points it counts within r reached.
json search_work(const KdTree& t, const std::vector<Vec3>& pts, const std::vector<Vec3>& qs, float r) {
  Work nn{t}, rad{t};
  PointIndex index(t, pts);
  const float r2 = r * r;
  for (const Vec3& q : qs) {
    float best = std::numeric_limits<float>::infinity();
    nn.visit(
        0, q, Vec3(0.0f), 0.0f, [&](float d) { return d < best; },
        [&](const KdNode& n) {
          for (uint32_t k = n.first(); k < n.first() + n.count(); ++k) {
            Vec3 d = pts[t.prim_indices[k]] - q;
            best = std::min(best, d.x * d.x + d.y * d.y + d.z * d.z);
          }
        });
    double before = rad.tests;
    rad.visit(
        0, q, Vec3(0.0f), 0.0f, [&](float d) { return d <= r2; }, [](const KdNode&) {});
    Neighbor want;
    index.knn(q, 1, &want);
    if (best != want.dist2 || rad.tests - before < double(index.radius_count(q, r)))
      throw std::runtime_error("nkd_bench_paths: a counting search disagrees with PointIndex");
  }
  double n = double(qs.size());
  return {{"knn1_nodes", nn.visits / n},
          {"knn1_points", nn.tests / n},
          {"radius_nodes", rad.visits / n},
          {"radius_points", rad.tests / n}};
}

// The hybrid and the greedy tree over `pts` (built by `build`, one request each), compared on the
// queries `qs`.
json compare_trees(const std::vector<Vec3>& pts, const std::vector<Vec3>& qs, const bench::NeuralBench& nb,
                   const std::function<BuildReport(const BuildRequest&, const TopBuilder&)>& build) {
  BuildRequest req;
  req.task = Task::kNn;
  req.nn_points = pts.size();
  req.depth = nb.top ? nb.depth : 5;
  req.builder = nb.top ? Builder::kNeural : Builder::kGreedy;
  req.check = nb.top ? kCheckPointsNn : 0;  // as nkd build and nkd_bench_nn
  BuildReport hyb = build(req, nb.top);
  BuildRequest full_req = req;
  full_req.builder = Builder::kFull;
  full_req.depth = -1;
  full_req.check = 0;
  BuildReport full = build(full_req, TopBuilder());
  std::vector<uint32_t> order = spatial_order(qs, full.tree.bounds);
  const CostModel cm(req.cost, full.tree.bounds);
  const float r = float(cm.radius_world);  // the VVH's r, world units
  json hj = path_stats(hyb.tree, qs, order), gj = path_stats(full.tree, qs, order);
  hj["work"] = search_work(hyb.tree, pts, qs, r);
  gj["work"] = search_work(full.tree, pts, qs, r);
  // The VVH's own model of a search (vvh_query_work), normalised like the cost: over queries
  // uniform in the root box expanded by r (its mean is the VVH cost) and over the given queries.
  std::vector<Vec3> uniform(qs.size());
  Rng rng(4242);
  const Vec3 lo = full.tree.bounds.lo - Vec3(r), ext = full.tree.bounds.hi - full.tree.bounds.lo + Vec3(2 * r);
  for (Vec3& u : uniform) u = lo + Vec3(float(rng.uniform()), float(rng.uniform()), float(rng.uniform())) * ext;
  for (auto [tree, j] : {std::pair<const KdTree*, json*>{&hyb.tree, &hj}, {&full.tree, &gj}}) {
    double su = 0, ss = 0;
    for (const Vec3& u : uniform) su += vvh_query_work(*tree, cm, u);
    for (const Vec3& q : qs) ss += vvh_query_work(*tree, cm, q);
    const double norm = cm.leaf_cost(double(pts.size())) * double(qs.size());
    (*j)["work"]["vvh_uniform"] = su / norm;
    (*j)["work"]["vvh_surface"] = ss / norm;
  }
  return json{{"hybrid", hj},
              {"greedy", gj},
              {"radius", r},
              {"hybrid_top_replaced_by_check", hyb.check_replaced},
              {"hybrid_top_pruned", hyb.check_pruned}};
}
}  // namespace

int main(int argc, char** argv) {
  return bench::run_main("nkd_bench_paths", [&] {
    cli::Args args(
        argc, argv, 1, {"help"},
        {"scenes", "scene", "points", "queries", "model", "inference", "json", "points-file", "queries-file"});
    if (args.flag("help")) {
      std::puts(
          "nkd_bench_paths [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--model nn.nkdm] "
          "[--json out.json]\n  or --points-file P.npy --queries-file Q.npy (a point set and its queries "
          "instead of scenes)\nPer scene: mean leaf depth of surface queries and, in spatial order, the "
          "path each query shares\nwith the one before it, for the hybrid and the greedy tree.");
      return 0;
    }
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "nn");
    json out;
    out["hybrid_top"] = args.has("model") ? "neural:" + args.str("model", "") : std::string("greedy");
    if (args.has("points-file")) {
      if (!args.has("queries-file")) throw InvalidArgument("--points-file needs --queries-file");
      const std::vector<Vec3> pts = load_npy_points(args.str("points-file", ""));
      std::vector<Vec3> qs = load_npy_points(args.str("queries-file", ""));
      if (args.has("queries")) qs.resize(std::min(qs.size(), size_t(args.integer("queries", 0, 1, 1LL << 32))));
      out["config"] = {{"points", pts.size()}, {"queries", qs.size()}};
      json js = compare_trees(pts, qs, *nb, [&](const BuildRequest& req, const TopBuilder& top) {
        return run_build_points(pts, req, top, args.str("points-file", ""));
      });
      js["scene"] = args.str("points-file", "");
      out["scenes"].push_back(js);
      bench::write_json(args, out);
      return 0;
    }
    std::string dir = args.str("scenes", shared_scenes_dir());
    const auto [n_points, n_queries] = bench::nn_sizes(args);
    std::vector<SceneEntry> scenes = bench::selected_scenes(args, dir);
    out["config"] = {{"points", n_points}, {"queries", n_queries}};
    for (const SceneEntry& e : scenes) {
      std::fprintf(stderr, "%s\n", e.file.c_str());
      Scene scene = load_gltf(e.path);
      const std::vector<Vec3> qs = sample_surface_area_weighted(scene.mesh, n_queries, 1000);  // nkd_bench_nn's batch 0
      const std::vector<Vec3> pts =
          sample_surface_area_weighted(scene.mesh, n_points, BuildRequest().seed);  // the trees' points
      json js = compare_trees(
          pts, qs, *nb, [&](const BuildRequest& req, const TopBuilder& top) { return run_build(scene, req, top); });
      js["scene"] = e.file;
      out["scenes"].push_back(js);
    }
    bench::write_json(args, out);
    return 0;
  });
}
