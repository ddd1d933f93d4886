// SPDX-License-Identifier: MIT
// Build speed as users meet it: nkd's nearest-neighbour trees against the libraries a user would
// otherwise pick, on the same points and queries in one process, each tool timed back to back
// (rounds rotate the order, medians reported). Tools: nkd's default (neural hybrid with the
// check), its greedy hybrid, the greedy builder on all points (fast split search), the same with
// exact sweeps and with the binned search, FLANN's exact single k-d tree and nanoflann (both leaf
// size 10, their default). Per point set: build ms, 1-NN ms for each query count, build + queries,
// the VVH cost of nkd's trees, and every nkd answer checked against FLANN's exact one (distance
// equal; index equal or an equally distant point). Python's pykdtree and scipy join through
// bench/bench_peers.py, which gives this binary the same .npy files.
//
//   nkd_bench_peers (--points-file P.npy --queries-file Q.npy | --scene FILE.glb [--points N])
//                   [--name NAME] [--queries 100000,1000000] [--rounds R] [--model nn.nkdm]
//                   [--tools a,b,...] [--threads T] [--dump-dir DIR] [--json out.json]
#include <algorithm>
#include <cstdio>
#include <flann/flann.hpp>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "bench_common.h"
#include "nanoflann_cloud.h"
#include "nkd/app/args.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/npy.h"
#include "nkd/kdtree/check.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/model.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

using namespace nkd;
using json = nlohmann::json;

namespace {

bool neural_used_ = false;  // whether the policy let the default build use the model

using bench::NanoTree;
using bench::PointCloudAdaptor;
using FlannIndex = flann::Index<flann::L2_Simple<float>>;

// One tool: build() makes its index from the points, knn1() answers a batch into (index, dist2).
struct Tool {
  std::string name;
  std::function<void()> build;
  std::function<void(const std::vector<Vec3>&, std::vector<uint32_t>&, std::vector<float>&)> knn1;
  std::function<json()> info;  // cost, nodes, build parts (nkd tools)
};

std::vector<size_t> parse_sizes(const std::string& s) {
  std::vector<size_t> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(size_t(std::stoull(item)));
  return out;
}

std::vector<std::string> split_list(const std::string& s) {
  std::vector<std::string> out;
  std::stringstream ss(s);
  for (std::string item; std::getline(ss, item, ',');) out.push_back(item);
  return out;
}

}  // namespace

int main(int argc, char** argv) {
  return bench::run_main("nkd_bench_peers", [&] {
    cli::Args args(argc, argv, 1, {"help"},
                   {"points-file", "queries-file", "scene", "points", "name", "queries", "rounds", "model", "tools",
                    "threads", "json", "inference", "dump-dir"});
    if (args.flag("help")) {
      std::puts(
          "nkd_bench_peers (--points-file P.npy --queries-file Q.npy | --scene FILE [--points N]) [--name NAME]\n"
          "  [--queries 100000,1000000] [--rounds R] [--model nn.nkdm] [--tools LIST] [--threads T] [--json F]\n"
          "tools: neural,greedy,full,full_exact,binned,flann,nanoflann (default all; neural needs --model)");
      return 0;
    }
    if (args.has("threads")) set_thread_count(int(args.integer("threads", 0, 1, 1024)));
    const int rounds = int(args.integer("rounds", 5, 1, 100));
    std::vector<size_t> sizes = parse_sizes(args.str("queries", "100000,1000000"));
    std::vector<Vec3> pts, queries;
    std::string name;
    if (args.has("points-file")) {
      pts = load_npy_points(args.str("points-file", ""));
      queries = load_npy_points(args.str("queries-file", ""));
      name = args.str("name", args.str("points-file", ""));
    } else {
      Scene scene = load_gltf(args.str("scene", ""));
      pts = sample_surface_area_weighted(scene.mesh, size_t(args.integer("points", 1000000, 1, 1ll << 31)), 1);
      queries = sample_surface_area_weighted(scene.mesh, *std::max_element(sizes.begin(), sizes.end()), 1000);
      name = args.str("name", args.str("scene", ""));
    }
    if (args.has("dump-dir")) {
      // The same points and queries for the Python peers (bench/bench_peers.py).
      auto flat = [](const std::vector<Vec3>& v) { return std::vector<float>(&v[0].x, &v[0].x + 3 * v.size()); };
      save_npy_float32(args.str("dump-dir", "") + "/points.npy", flat(pts), pts.size(), 3);
      save_npy_float32(args.str("dump-dir", "") + "/queries.npy", flat(queries), queries.size(), 3);
    }
    for (size_t q : sizes)
      if (q > queries.size())
        throw InvalidArgument("--queries " + std::to_string(q) + ": the query file has " +
                              std::to_string(queries.size()));
    std::unique_ptr<bench::NeuralBench> nb = bench::neural_from_args(args, "nn");
    const std::string tool_list = args.str("tools", nb->top ? "neural,greedy,full,full_exact,binned,flann,nanoflann"
                                                            : "greedy,full,full_exact,binned,flann,nanoflann");

    // nkd tools: one pipeline request each; the index is the tree plus its point copy.
    std::vector<Tool> tools;
    std::map<std::string, std::unique_ptr<PointIndex>> index;
    std::map<std::string, BuildReport> report;
    std::map<std::string, double> ms_index;  // the PointIndex's construction, last round
    auto nkd_tool = [&](const std::string& tname, const std::string& builder, SplitSearch search, bool neural) {
      Tool t;
      t.name = "nkd_" + tname;
      t.build = [&, tname, builder, search, neural] {
        // The default as nkd runs it: the policy's choice of depth and of a neural top at all (the
        // greedy builder on every point where it declines).
        const NeuralChoice choice = neural ? choose_neural(Task::kNn, pts.size(), nb->depth, -1) : NeuralChoice();
        const bool use_model = neural && choice.neural;
        BuildRequest req = make_request(Task::kNn, neural && !use_model ? Builder::kFull : parse_builder(builder));
        req.expansion = search;
        if (use_model) req.depth = choice.depth;
        if (use_model) req.check = kCheckPointsNn;
        BuildReport r = run_build_points(pts, req, use_model ? nb->top : TopBuilder());
        neural_used_ = neural ? use_model : neural_used_;
        Timer ti;
        index[tname] = std::make_unique<PointIndex>(std::move(r.tree), pts);
        ms_index[tname] = ti.ms();
        r.tree = KdTree();
        report[tname] = std::move(r);
      };
      t.knn1 = [&, tname](const std::vector<Vec3>& q, std::vector<uint32_t>& i, std::vector<float>& d) {
        index[tname]->knn_batch(q, 1, i, d);
      };
      t.info = [&, tname] {
        const BuildReport& r = report[tname];
        return json{{"cost", r.final_cost},
                    {"nodes", r.nodes},
                    {"leaves", r.leaves},
                    {"ms_parts",
                     {{"top", r.ms_top},
                      {"check", r.ms_check},
                      {"populate", r.ms_populate},
                      {"expand", r.ms_expand},
                      {"index", ms_index[tname]}}},
                    {"top_depth", r.top_depth},
                    {"neural_used", tname == "neural" ? json(neural_used_) : json()}};
      };
      tools.push_back(t);
    };
    std::unique_ptr<FlannIndex> fl;
    std::unique_ptr<NanoTree> nano;
    PointCloudAdaptor cloud{&pts};
    flann::Matrix<float> data(&pts[0].x, pts.size(), 3);
    for (const std::string& t : split_list(tool_list)) {
      if (t == "neural") {
        if (!nb->top) throw cli::UsageError("tool neural needs --model");
        nkd_tool("neural", "greedy", SplitSearch::kFast, true);
      } else if (t == "greedy") {
        nkd_tool("greedy", "greedy", SplitSearch::kFast, false);
      } else if (t == "full") {
        nkd_tool("full", "full", SplitSearch::kFast, false);
      } else if (t == "full_exact") {
        nkd_tool("full_exact", "full", SplitSearch::kExact, false);
      } else if (t == "binned") {
        nkd_tool("binned", "full", SplitSearch::kBinned, false);
      } else if (t == "flann") {
        // FLANN's exact single k-d tree; its batch search on all threads.
        tools.push_back({"flann",
                         [&] {
                           fl = std::make_unique<FlannIndex>(data, flann::KDTreeSingleIndexParams(10));
                           fl->buildIndex();
                         },
                         [&](const std::vector<Vec3>& q, std::vector<uint32_t>& i, std::vector<float>& d) {
                           std::vector<int> fi(q.size());
                           d.resize(q.size());
                           flann::Matrix<float> mq(const_cast<float*>(&q[0].x), q.size(), 3);
                           flann::Matrix<int> mi(fi.data(), q.size(), 1);
                           flann::Matrix<float> md(d.data(), q.size(), 1);
                           flann::SearchParams sp(flann::FLANN_CHECKS_UNLIMITED);
                           sp.cores = thread_count();
                           fl->knnSearch(mq, mi, md, 1, sp);
                           i.assign(fi.begin(), fi.end());
                         },
                         [] { return json::object(); }});
      } else if (t == "nanoflann") {
        // nanoflann has no batch call: queries split over the same threads as ours.
        tools.push_back(
            {"nanoflann",
             [&] { nano = std::make_unique<NanoTree>(3, cloud, nanoflann::KDTreeSingleIndexAdaptorParams(10)); },
             [&](const std::vector<Vec3>& q, std::vector<uint32_t>& i, std::vector<float>& d) {
               i.resize(q.size());
               d.resize(q.size());
               parallel_for(q.size(), 4096, [&](size_t b, size_t e) {
                 for (size_t k = b; k < e; ++k) {
                   nanoflann::KNNResultSet<float, uint32_t> rs(1);
                   rs.init(&i[k], &d[k]);
                   nano->findNeighbors(rs, &q[k].x, nanoflann::SearchParams());
                 }
               });
             },
             [] { return json::object(); }});
      } else {
        throw cli::UsageError("unknown tool '" + t + "'");
      }
    }

    std::fprintf(stderr, "%s: %zu points, %zu tools, %d rounds, %d threads\n", name.c_str(), pts.size(), tools.size(),
                 rounds, thread_count());
    std::vector<std::function<void(int)>> builds;
    for (Tool& t : tools) builds.push_back([&t](int) { t.build(); });
    auto build_ms = bench::time_interleaved(rounds, builds);
    json out;
    out["name"] = name;
    out["points"] = pts.size();
    out["threads"] = thread_count();
    out["rounds"] = rounds;
    out["machine"] = "this machine: 2-core shared VM unless stated";
    json jt;
    for (size_t k = 0; k < tools.size(); ++k) {
      jt[tools[k].name] = tools[k].info();
      jt[tools[k].name]["build_ms"] = bench::median(build_ms[k]);
    }
    // Queries per size, tools rotated; every nkd answer checked against FLANN's (or brute force).
    for (size_t qn : sizes) {
      std::vector<Vec3> q(queries.begin(), queries.begin() + long(qn));
      std::vector<std::vector<uint32_t>> ids(tools.size());
      std::vector<std::vector<float>> d2(tools.size());
      std::vector<std::function<void(int)>> fns;
      for (size_t k = 0; k < tools.size(); ++k) fns.push_back([&, k](int) { tools[k].knn1(q, ids[k], d2[k]); });
      auto ms = bench::time_interleaved(rounds, fns);
      // The reference: FLANN's exact answer where it ran, else brute force on a subset.
      size_t ref = tools.size();
      for (size_t k = 0; k < tools.size(); ++k)
        if (tools[k].name == "flann") ref = k;
      for (size_t k = 0; k < tools.size(); ++k) {
        const std::string key = std::to_string(qn);
        jt[tools[k].name]["knn1_ms"][key] = bench::median(ms[k]);
        jt[tools[k].name]["build_plus_knn1_ms"][key] =
            jt[tools[k].name]["build_ms"].get<double>() + bench::median(ms[k]);
        size_t checked = 0, mismatches = 0;
        for (size_t i = 0; i < qn; ++i) {
          float want;
          if (ref < tools.size()) {
            want = d2[ref][i];
          } else {
            if (i % 97) continue;  // brute force on about 1 % of the queries
            Neighbor nbr;
            brute_force_knn(pts, q[i], 1, &nbr);
            want = nbr.dist2;
          }
          ++checked;
          const bool ok = d2[k][i] == want && ids[k][i] < pts.size() && distance2(q[i], pts[ids[k][i]]) == want;
          mismatches += !ok;
        }
        jt[tools[k].name]["checked"][key] = checked;
        jt[tools[k].name]["mismatches"][key] = mismatches;
      }
    }
    out["tools"] = jt;
    if (nb->top) out["neural_ms_program_build"] = nb->net->ms_setup;
    for (auto& [tname, tv] : jt.items()) {
      std::fprintf(stderr, "  %-16s build %8.1f ms", tname.c_str(), tv["build_ms"].get<double>());
      for (auto& [qk, qv] : tv["knn1_ms"].items())
        std::fprintf(stderr, "  %s q %7.1f ms", qk.c_str(), qv.get<double>());
      if (tv.contains("cost")) std::fprintf(stderr, "  cost %.4g", tv["cost"].get<double>());
      size_t mm = 0;
      for (auto& [qk, qv] : tv["mismatches"].items()) mm += qv.get<size_t>();
      std::fprintf(stderr, "  mismatches %zu\n", mm);
    }
    bench::write_json(args, out);
    return 0;
  });
}
