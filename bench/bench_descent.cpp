// SPDX-License-Identifier: MIT
// nkd_bench_descent: what the count gradient (config.h CountGradient) does to gradient descent
// on the split parameters themselves, with no encoder in between. Per scene and task, the M = 2048
// samples the top builders see, the expanded tree of depth d with every split a free parameter
// (lambda relative to its node box, 0.5 to start), Adam on the normalised tree cost through the
// CPU reference's backward pass, for the paper's count gradient and the marginal one. Printed: the
// greedy top tree's cost on the same samples and, per gradient, the best and the final cost over
// the run, as ratios to it (a final above the best is drift: the gradient's fixed point is not
// the cost's minimum). Deterministic; not a timing.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <nlohmann/json.hpp>

#include "bench_common.h"
#include "neural_ref.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/pipeline.h"

using namespace nkd;

namespace {

const char* kUsage =
    "usage: nkd_bench_descent [--scenes DIR] [--scene FILE] [--depth D] [--iters N] [--lr X] [--json FILE]\n"
    "Gradient descent on the split parameters of each scene's 2048 top samples (nn: VVH, rt: SAH),\n"
    "paper vs marginal count gradient, against the greedy top tree. Defaults: depth 4, 400 iterations,\n"
    "lr 1e-3.\n";

}  // namespace

int main(int argc, char** argv) {
  try {
    cli::Args args(argc, argv, 0, {"help"}, {"scenes", "scene", "depth", "iters", "lr", "json"});
    if (args.flag("help")) {
      std::fputs(kUsage, stdout);
      return 0;
    }
    const std::string dir = args.str("scenes", shared_scenes_dir());
    if (dir.empty()) throw cli::UsageError("no scene folder: pass --scenes or set NKD_SCENES");
    const int depth = int(args.integer("depth", 4, 1, 6));
    const int iters = int(args.integer("iters", 400, 1, 100000));
    const double lr = args.real("lr", 1e-3, 1e-9, 1.0);
    nlohmann::json rows = nlohmann::json::array();
    std::printf("| scene | task | greedy | paper best | paper final | marginal best | marginal final |\n");
    std::printf("|---|---|---:|---:|---:|---:|---:|\n");
    for (const SceneEntry& e : bench::selected_scenes(args, dir)) {
      Scene scene = load_gltf(e.path);
      for (const std::string task : {"nn", "rt"}) {
        BuildRequest req = make_request(parse_task(task), Builder::kGreedy);
        std::vector<Vec3> w = task == "rt" ? rt_top_samples(scene.mesh, 2048, req.seed)
                                           : top_samples(scene, nn_primitives(scene, req), req);
        Bounds b = bounds_of(w);
        RootTransform rt = RootTransform::fit(b);
        std::vector<std::array<double, 3>> pts;
        std::vector<Vec3> p;
        for (const Vec3& x : w) {
          Vec3 q = rt.to_root(x);
          pts.push_back({q.x, q.y, q.z});
          p.push_back(q);
        }
        Vec3 lo = rt.to_root(b.lo), hi = rt.to_root(b.hi);
        NeuralConfig cfg;
        cfg.depth = depth;
        cfg.cost.kind = task == "rt" ? CostKind::kSah : CostKind::kVvh;
        CostModel cm(cfg.cost, Bounds{Vec3(0.0f), Vec3(1.0f)});
        GreedyOptions g;
        g.max_depth = depth;
        g.complete = true;
        std::vector<uint32_t> ids(p.size());
        for (size_t j = 0; j < ids.size(); ++j) ids[j] = uint32_t(j);
        const double greedy = tree_cost(build_greedy_points(p, ids, Bounds{lo, hi}, cm, g), cm, p.size()).normalised;
        const ref::Box root{lo.x, lo.y, lo.z, hi.x, hi.y, hi.z};
        cfg.count_gradient = CountGradient::kPaper;
        ref::DescentResult paper = ref::descend_split_parameters(cfg, pts, root, iters, lr);
        cfg.count_gradient = CountGradient::kMarginal;
        ref::DescentResult marginal = ref::descend_split_parameters(cfg, pts, root, iters, lr);
        std::printf("| %s | %s | %.5f | %.3f | %.3f | %.3f | %.3f |\n", e.file.c_str(), task.c_str(), greedy,
                    paper.best / greedy, paper.last / greedy, marginal.best / greedy, marginal.last / greedy);
        std::fflush(stdout);
        rows.push_back({{"scene", e.file},
                        {"task", task},
                        {"greedy", greedy},
                        {"paper_best", paper.best},
                        {"paper_final", paper.last},
                        {"marginal_best", marginal.best},
                        {"marginal_final", marginal.last}});
      }
    }
    if (args.has("json")) {
      const std::string path = args.str("json", "");
      std::ofstream out(path);
      if (!out) throw InputError(path, "cannot open for writing");
      out << nlohmann::json({{"depth", depth}, {"iters", iters}, {"lr", lr}, {"samples", 2048}, {"rows", rows}}).dump(2)
          << "\n";
    }
    return 0;
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "nkd_bench_descent: error: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "nkd_bench_descent: error: %s\n", e.what());
    return 1;
  }
}
