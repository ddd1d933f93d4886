// SPDX-License-Identifier: MIT
// Nearest-neighbour bench (issue 5, paper §6.3 scaled to this machine). Per scene: N area-weighted
// surface samples, B batches of Q surface query points (other seeds). For the hybrid tree (top
// tree of depth D on M = 2048 samples, neural with --model, else greedy, populated and expanded by
// the exact greedy VVH builder) and the greedy tree on all points: build time in parts, VVH cost,
// and with one thread the times of point location, 1-NN and radius r = 1e-4 (normalised units), as
// hybrid/greedy ratios taken in the same run (both trees timed back to back on each batch, each
// after an untimed warm-up run on it; the median of the per-batch ratios), with the queries in
// spatial order (the batch API's default) and as generated (the paper's setting: the spatial
// order's coherence depends on how the planes sit on its grid, which is not the tree's cost);
// the radius sensitivity at 0.5/1/2/4 % of the diagonal (trees built for each radius, as the paper
// does, and the trees built for 1e-4); FLANN 1.9.2 (exact single kd-tree, and
// randomized kd-trees with checks 16..256: recall against queries/s) and nanoflann as anchors.
// Every 1-NN answer is checked against FLANN's exact one.
//
//   nkd_bench_nn [--scenes DIR] [--scene FILE]... [--points N] [--queries Q] [--batches B]
//                [--depth D] [--json out.json] [--csv out.csv]
#include <algorithm>
#include <cstdio>
#include <flann/flann.hpp>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "bench_common.h"
#include "nanoflann_cloud.h"
#include "nkd/app/args.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/model.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

using namespace nkd;
using json = nlohmann::json;

namespace {

using bench::NanoTree;
using bench::PointCloudAdaptor;

// Point location and radius r (world units) over every batch, the two trees timed back to back on
// each batch (start rotating), each in both query orders (spatial: the batch API's default, which
// sorts; input: as generated, the paper's setting): median ms per tree and order, and the medians
// of the per-batch hybrid/greedy ratios per order.
json tree_queries(const PointIndex& hyb, const PointIndex& greedy, const std::vector<std::vector<Vec3>>& batches,
                  float r_world) {
  json jh, jg, ratio, ratio_input;
  int rounds = int(batches.size());
  // One order at a time: mixing them in one rotation put an input-order run (which touches the
  // whole tree at random) before some spatial-order runs and not others, and moved the spatial
  // ratios by up to 8 % (a discarded run).
  auto both = [&](const char* name, auto query) {
    for (QueryOrder o : {QueryOrder::kSpatial, QueryOrder::kInput}) {
      auto ms = bench::time_interleaved(
          rounds,
          {[&](int b) { query(hyb, batches[size_t(b)], o); }, [&](int b) { query(greedy, batches[size_t(b)], o); }},
          true);
      std::string suffix = o == QueryOrder::kSpatial ? "_ms" : "_ms_input_order";
      jh[name + suffix] = bench::median(ms[0]);
      jg[name + suffix] = bench::median(ms[1]);
      (o == QueryOrder::kSpatial ? ratio : ratio_input)[name] = bench::median_ratio(ms[0], ms[1]);
    }
  };
  both("locate", [](const PointIndex& ix, const std::vector<Vec3>& q, QueryOrder o) { (void)ix.locate_batch(q, o); });
  both("radius", [&](const PointIndex& ix, const std::vector<Vec3>& q, QueryOrder o) {
    (void)ix.radius_count_batch(q, r_world, o);
  });
  return {{"hybrid", jh}, {"greedy", jg}, {"ratio", ratio}, {"ratio_input_order", ratio_input}};
}

// Times fn over each batch (ms), returns the median.
template <class Fn>
double time_batches(const std::vector<std::vector<Vec3>>& batches, Fn fn) {
  std::vector<double> ms;
  for (const auto& q : batches) {
    Timer t;
    fn(q);
    ms.push_back(t.ms());
  }
  return bench::median(ms);
}

}  // namespace

int main(int argc, char** argv) {
  return bench::run_main("nkd_bench_nn", [&] {
    cli::Args args(argc, argv, 1, {"help"},
                   {"scenes", "scene", "points", "queries", "batches", "depth", "json", "csv", "model", "inference",
                    "check", "verify"});
    if (args.flag("help")) {
      std::puts(
          "nkd_bench_nn [--scenes DIR] [--scene FILE] [--points N] [--queries Q] [--batches B] [--depth D] "
          "[--model nn.nkdm] [--inference recursive|greedy] [--check N] [--json out.json] [--csv out.csv]\n"
          "The hybrid tree's top is the greedy top tree, or the neural one with --model, checked and\n"
          "pruned on N points as nkd build does (default 8192 with --model; 0: off).");
      return 0;
    }
    std::string dir = args.str("scenes", shared_scenes_dir());
    const auto [n_points, n_queries] = bench::nn_sizes(args);
    int batches = int(args.integer("batches", 10, 1, 100));
    int depth = int(args.integer("depth", 5, 1, 12));
    std::vector<SceneEntry> scenes = bench::selected_scenes(args, dir);
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "nn");
    TopBuilder neural = nb->top;
    double& ms_infer = nb->ms_infer;
    if (neural) depth = std::min(depth, nb->depth);
    const long long check_given = cli::check_flag(args);
    const size_t check = check_given >= 0 ? size_t(check_given) : neural ? kCheckPointsNn : 0;
    json out;
    out["hybrid_top"] = args.has("model") ? "neural:" + args.str("model", "") + " (" + nb->inference + " inference)"
                                          : std::string("greedy");
    out["machine"] = {{"threads_available", thread_count()}, {"note", "queries timed on one thread"}};
    out["config"] = {
        {"points", n_points}, {"queries", n_queries}, {"batches", batches}, {"depth", depth}, {"check", check}};
    std::ofstream csv;
    if (args.has("csv")) {
      csv.open(args.str("csv", ""));
      csv << "scene,tree,build_ms,cost,locate_ms,knn1_ms,radius_ms\n";
    }
    for (const SceneEntry& e : scenes) {
      std::fprintf(stderr, "%s: loading\n", e.file.c_str());
      Scene scene = load_gltf(e.path);
      json js;
      js["scene"] = e.file;
      js["triangles"] = e.triangles;
      BuildRequest req;
      req.task = Task::kNn;
      req.nn_points = n_points;
      req.depth = depth;
      req.builder = neural ? Builder::kNeural : Builder::kGreedy;
      req.check = check;
      BuildReport hyb = run_build(scene, req, neural);
      req.builder = Builder::kFull;
      req.check = 0;
      req.depth = -1;  // the greedy builder on all points, to full depth
      BuildRequest full_req = req;
      req.depth = depth;
      BuildReport full = run_build(scene, full_req);
      std::vector<Vec3> pts = sample_surface_area_weighted(scene.mesh, n_points, req.seed);  // the same points
      Bounds world = bounds_of(pts);
      float diag = glm::length(world.extent());
      float r_world = float(1e-4 * world.max_extent());
      std::vector<std::vector<Vec3>> qb;
      for (int b = 0; b < batches; ++b)
        qb.push_back(sample_surface_area_weighted(scene.mesh, n_queries, 1000 + uint64_t(b)));

      set_thread_count(1);
      PointIndex hix(hyb.tree, pts), fix(full.tree, pts);

      // FLANN exact single kd-tree and nanoflann, one thread, same points and queries.
      flann::Matrix<float> data(&pts[0].x, pts.size(), 3);
      Timer t;
      flann::Index<flann::L2_Simple<float>> fl(data, flann::KDTreeSingleIndexParams(10));
      fl.buildIndex();
      double fl_build = t.ms();
      std::vector<int> fi(n_queries);
      std::vector<float> fd(n_queries);
      auto flann_knn = [&](const std::vector<Vec3>& q, flann::Index<flann::L2_Simple<float>>& index, int checks) {
        flann::Matrix<float> mq(const_cast<float*>(&q[0].x), q.size(), 3);
        flann::Matrix<int> mi(fi.data(), q.size(), 1);
        flann::Matrix<float> md(fd.data(), q.size(), 1);
        flann::SearchParams sp(checks);
        sp.cores = 1;
        index.knnSearch(mq, mi, md, 1, sp);
      };
      PointCloudAdaptor cloud{&pts};
      t.reset();
      NanoTree nano(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10));
      nano.buildIndex();
      double nano_build = t.ms();

      // Point location and radius: hybrid and greedy back to back per batch, one order at a time;
      // 1-NN: both trees, FLANN and nanoflann, one order at a time (below).
      json tq = tree_queries(hix, fix, qb, r_world);
      json qh = tq["hybrid"], qf = tq["greedy"];
      std::vector<uint32_t> idx;
      std::vector<float> d2;
      // Our batches search in spatial (Morton) order, sorting inside the timed call; FLANN and
      // nanoflann are timed on the input order and, for a like-for-like comparison, on the batch
      // already in that order (their sort not timed).
      std::vector<std::vector<Vec3>> qs_sorted;
      for (const auto& q : qb) {
        std::vector<Vec3> s;
        for (uint32_t i : spatial_order(q, hyb.tree.bounds)) s.push_back(q[i]);
        qs_sorted.push_back(std::move(s));
      }
      auto nano_knn = [&](const std::vector<Vec3>& q) {
        for (size_t i = 0; i < q.size(); ++i) {
          uint32_t id;
          float d;
          nanoflann::KNNResultSet<float, uint32_t> rs(1);
          rs.init(&id, &d);
          nano.findNeighbors(rs, &q[i].x, nanoflann::SearchParams());
          fi[i] = int(id);
        }
      };
      // Two rotations, one per order, so that coherent and incoherent runs do not precede each
      // other: the trees (batch in spatial order, sorted inside the call), FLANN and nanoflann on
      // our order; then all four on the queries as given (ours with QueryOrder::kInput).
      auto coh =
          bench::time_interleaved(batches,
                                  {[&](int b) { hix.knn_batch(qb[size_t(b)], 1, idx, d2); },
                                   [&](int b) { fix.knn_batch(qb[size_t(b)], 1, idx, d2); },
                                   [&](int b) { flann_knn(qs_sorted[size_t(b)], fl, flann::FLANN_CHECKS_UNLIMITED); },
                                   [&](int b) { nano_knn(qs_sorted[size_t(b)]); }},
                                  true);
      auto inc = bench::time_interleaved(batches,
                                         {[&](int b) { hix.knn_batch(qb[size_t(b)], 1, idx, d2, QueryOrder::kInput); },
                                          [&](int b) { fix.knn_batch(qb[size_t(b)], 1, idx, d2, QueryOrder::kInput); },
                                          [&](int b) { flann_knn(qb[size_t(b)], fl, flann::FLANN_CHECKS_UNLIMITED); },
                                          [&](int b) { nano_knn(qb[size_t(b)]); }},
                                         true);
      qh["knn1_ms"] = bench::median(coh[0]);
      qf["knn1_ms"] = bench::median(coh[1]);
      qh["knn1_ms_input_order"] = bench::median(inc[0]);
      qf["knn1_ms_input_order"] = bench::median(inc[1]);
      tq["ratio"]["knn1"] = bench::median_ratio(coh[0], coh[1]);
      tq["ratio_input_order"]["knn1"] = bench::median_ratio(inc[0], inc[1]);
      double fl_ms = bench::median(inc[2]), nano_ms = bench::median(inc[3]);
      double fl_sorted_ms = bench::median(coh[2]), nano_sorted_ms = bench::median(coh[3]);
      js["hybrid"] = {{"build_ms",
                       {{"top", hyb.ms_top},
                        {"inference", neural ? ms_infer : 0.0},
                        {"check", hyb.ms_check},
                        {"populate", hyb.ms_populate},
                        {"expand", hyb.ms_expand}}},
                      {"check",
                       {{"points", check},
                        {"cost_top", hyb.check_cost_top},
                        {"cost_kept", hyb.check_cost},
                        {"cost_greedy", hyb.check_cost_greedy},
                        {"pruned", hyb.check_pruned},
                        {"replaced", hyb.check_replaced}}},
                      {"cost", hyb.final_cost},
                      {"nodes", hyb.nodes},
                      {"queries", qh}};
      js["greedy"] = {{"build_ms", full.ms_expand}, {"cost", full.final_cost}, {"nodes", full.nodes}, {"queries", qf}};
      js["ratio_hybrid_over_greedy"] = tq["ratio"];  // medians of per-batch ratios
      js["ratio_hybrid_over_greedy_input_order"] = tq["ratio_input_order"];
      // Per-batch time ratios of both trees against one anchor's times.
      auto trees_over = [](const std::vector<double>& h, const std::vector<double>& g,
                           const std::vector<double>& base) {
        return json{{"hybrid", bench::median_ratio(h, base)}, {"greedy", bench::median_ratio(g, base)}};
      };
      // Ours as the API runs it (sorting) against the others on the queries as given: the same
      // batch, timed in the two rotations.
      js["ratio_1nn_time_over_flann"] = trees_over(coh[0], coh[1], inc[2]);
      js["ratio_1nn_time_over_nanoflann"] = trees_over(coh[0], coh[1], inc[3]);
      // Neither side sorts: our search on the queries as given against FLANN and nanoflann on them.
      js["ratio_1nn_time_over_flann_input_order"] = trees_over(inc[0], inc[1], inc[2]);
      js["ratio_1nn_time_over_nanoflann_input_order"] = trees_over(inc[0], inc[1], inc[3]);
      // Like for like: FLANN and nanoflann given the queries in our order (their sort not timed).
      js["ratio_1nn_time_over_flann_same_order"] = trees_over(coh[0], coh[1], coh[2]);
      js["ratio_1nn_time_over_nanoflann_same_order"] = trees_over(coh[0], coh[1], coh[3]);
      // Radius sensitivity (paper §6.3) on the first 10K queries of batch 0 (counts grow fast with
      // r), 5 rounds: as the paper does it, the greedy tree and the hybrid's expansion are built for
      // the radius at hand while the model was trained at r = 1e-4. The hybrid here is the model's
      // top without the check (the question is how the model does at other radii); the trees
      // built for 1e-4 (the hybrid with its check) are timed beside them. All four trees must give
      // the same counts.
      std::vector<Vec3> small(qb[0].begin(), qb[0].begin() + std::min<size_t>(10000, n_queries));
      json sens = json::array();
      for (double pct : {0.5, 1.0, 2.0, 4.0}) {
        float r = float(pct / 100 * diag);
        BuildRequest rq = req;
        rq.builder = neural ? Builder::kNeural : Builder::kGreedy;
        rq.check = 0;
        rq.cost.radius = double(r) / double(world.max_extent());  // normalised root units
        BuildReport hyb_r = run_build(scene, rq, neural);
        rq.builder = Builder::kFull;
        rq.depth = -1;
        BuildReport full_r = run_build(scene, rq);
        PointIndex hix_r(hyb_r.tree, pts), fix_r(full_r.tree, pts);
        auto ms = bench::time_interleaved(5,
                                          {[&](int) { (void)hix_r.radius_count_batch(small, r); },
                                           [&](int) { (void)fix_r.radius_count_batch(small, r); },
                                           [&](int) { (void)hix.radius_count_batch(small, r); },
                                           [&](int) { (void)fix.radius_count_batch(small, r); }},
                                          true);
        std::vector<uint32_t> counts = fix.radius_count_batch(small, r);
        bool same = counts == hix.radius_count_batch(small, r) && counts == hix_r.radius_count_batch(small, r) &&
                    counts == fix_r.radius_count_batch(small, r);
        double mean_count = 0;
        for (uint32_t c : counts) mean_count += c;
        sens.push_back({{"radius_pct_diag", pct},
                        {"mean_count", mean_count / double(counts.size())},
                        {"counts_equal", same},
                        {"hybrid_ms", bench::median(ms[0])},
                        {"greedy_ms", bench::median(ms[1])},
                        {"ratio", bench::median_ratio(ms[0], ms[1])},
                        {"hybrid_cost", hyb_r.final_cost},
                        {"greedy_cost", full_r.final_cost},
                        {"trees_at_1e-4",
                         {{"hybrid_ms", bench::median(ms[2])},
                          {"greedy_ms", bench::median(ms[3])},
                          {"ratio", bench::median_ratio(ms[2], ms[3])}}}});
        if (!same)
          std::fprintf(stderr, "%s: radius counts differ between trees at %.1f %% of the diagonal\n", e.file.c_str(),
                       pct);
      }
      js["radius_sensitivity"] = sens;

      // Exactness: both trees' 1-NN distances equal FLANN's exact ones on every batch (a different
      // index at an equal distance is a tie); batch 0's answers are the recall reference below.
      size_t wrong = 0;
      for (int b = batches - 1; b >= 0; --b) {
        flann_knn(qb[size_t(b)], fl, flann::FLANN_CHECKS_UNLIMITED);
        for (const PointIndex* ix : {&fix, &hix}) {
          ix->knn_batch(qb[size_t(b)], 1, idx, d2);
          for (size_t i = 0; i < n_queries; ++i) wrong += std::abs(d2[i] - fd[i]) > 1e-6f * std::max(d2[i], fd[i]);
        }
      }
      std::vector<float> exact_d = d2;  // the hybrid's on batch 0

      js["flann_exact"] = {{"build_ms", fl_build}, {"knn1_ms", fl_ms}, {"knn1_ms_same_order", fl_sorted_ms}};
      js["nanoflann"] = {{"build_ms", nano_build}, {"knn1_ms", nano_ms}, {"knn1_ms_same_order", nano_sorted_ms}};
      js["ours_vs_flann_1nn_mismatches"] = wrong;  // over both trees and every batch
      js["ours_vs_flann_1nn_checked"] = 2 * size_t(batches) * n_queries;
      js["throughput_1nn_qps"] = {{"hybrid", n_queries / qh["knn1_ms"].get<double>() * 1e3},
                                  {"greedy", n_queries / qf["knn1_ms"].get<double>() * 1e3},
                                  {"hybrid_input_order", n_queries / qh["knn1_ms_input_order"].get<double>() * 1e3},
                                  {"greedy_input_order", n_queries / qf["knn1_ms_input_order"].get<double>() * 1e3},
                                  {"flann_exact", n_queries / fl_ms * 1e3},
                                  {"nanoflann", n_queries / nano_ms * 1e3},
                                  {"flann_exact_same_order", n_queries / fl_sorted_ms * 1e3},
                                  {"nanoflann_same_order", n_queries / nano_sorted_ms * 1e3}};
      // FLANN randomized kd-trees (4 trees): recall@1 against queries per second.
      t.reset();
      flann::Index<flann::L2_Simple<float>> rnd(data, flann::KDTreeIndexParams(4));
      rnd.buildIndex();
      json curve = json::array();
      curve.push_back({{"build_ms", t.ms()}});
      for (int checks : {16, 32, 64, 128, 256}) {
        double ms = time_batches({qb[0]}, [&](const std::vector<Vec3>& q) { flann_knn(q, rnd, checks); });
        size_t hit = 0;
        for (size_t i = 0; i < n_queries; ++i) hit += fd[i] <= exact_d[i];
        curve.push_back(
            {{"checks", checks}, {"recall", double(hit) / double(n_queries)}, {"qps", n_queries / ms * 1e3}});
      }
      js["flann_randomized_4trees"] = curve;
      set_thread_count(0);
      // Threaded 1-NN for the hybrid tree.
      js["hybrid"]["queries"]["knn1_ms_all_threads"] =
          time_batches(qb, [&](const std::vector<Vec3>& q) { hix.knn_batch(q, 1, idx, d2); });
      std::fprintf(stderr,
                   "%s: hybrid/greedy (input order) locate %.3f (%.3f) knn1 %.3f (%.3f) radius %.3f (%.3f); 1-NN q/s "
                   "hybrid %.3g flann %.3g (same order %.3g) nanoflann %.3g; mismatches %zu\n",
                   e.file.c_str(), js["ratio_hybrid_over_greedy"]["locate"].get<double>(),
                   js["ratio_hybrid_over_greedy_input_order"]["locate"].get<double>(),
                   js["ratio_hybrid_over_greedy"]["knn1"].get<double>(),
                   js["ratio_hybrid_over_greedy_input_order"]["knn1"].get<double>(),
                   js["ratio_hybrid_over_greedy"]["radius"].get<double>(),
                   js["ratio_hybrid_over_greedy_input_order"]["radius"].get<double>(),
                   js["throughput_1nn_qps"]["hybrid"].get<double>(),
                   js["throughput_1nn_qps"]["flann_exact"].get<double>(),
                   js["throughput_1nn_qps"]["flann_exact_same_order"].get<double>(),
                   js["throughput_1nn_qps"]["nanoflann"].get<double>(), wrong);
      if (csv.is_open()) {
        csv << e.file << ",hybrid," << hyb.ms_build() << "," << hyb.final_cost << "," << qh["locate_ms"] << ","
            << qh["knn1_ms"] << "," << qh["radius_ms"] << "\n";
        csv << e.file << ",greedy," << full.ms_expand << "," << full.final_cost << "," << qf["locate_ms"] << ","
            << qf["knn1_ms"] << "," << qf["radius_ms"] << "\n";
      }
      out["scenes"].push_back(js);
    }
    bench::write_json(args, out);
    return 0;
  });
}
