// SPDX-License-Identifier: MIT
// nkd: the command line. Subcommands: info, build (query, render and trace come with their
// applications). Every figure printed is also available as JSON on stdout with --json.
#include <cstdio>
#include <iostream>
#include <nlohmann/json.hpp>

#include "args.h"
#include "nkd/core/error.h"
#include "nkd/io/gltf.h"
#include "nkd/io/tree_file.h"
#include "nkd/kdtree/pipeline.h"

using nlohmann::json;
using namespace nkd;

namespace {

const char* kUsage =
    "usage: nkd <command> [options]\n"
    "commands:\n"
    "  info SCENE [--json]                      triangles, bounds, dropped counts\n"
    "  build SCENE --task nn|rt --builder greedy|binned|oracle|full\n"
    "        [--depth D] [--samples M] [--seed S] [--points N] [--bins K] [--oracle-bins K]\n"
    "        [--cost sah|vvh] [--ct X] [--ci X] [--radius R] [--complete] [--binned-expansion]\n"
    "        [--out tree.nkdt] [--dump-json tree.json] [--json]\n"
    "  help                                      this text\n"
    "build: the top tree (depth D on M samples) is populated with every primitive and its leaves\n"
    "expanded by the greedy builder; nn primitives are N area-weighted surface samples (default 1e6),\n"
    "rt primitives the triangles. 'full' is the greedy builder on all primitives (the baseline).\n"
    "Costs are normalised: Eq. 4 divided by the cost of the root as one leaf. Exit codes: 0 ok,\n"
    "1 runtime error, 2 bad usage.\n";

json bounds_json(const Bounds& b) {
  return {{"lo", {b.lo.x, b.lo.y, b.lo.z}}, {"hi", {b.hi.x, b.hi.y, b.hi.z}}};
}

int cmd_info(int argc, char** argv) {
  cli::Args args(argc, argv, 2, {"json"}, {});
  if (args.positional().size() != 1) throw cli::UsageError("info: expected one scene file");
  Scene s = load_gltf(args.positional()[0]);
  Bounds b = s.mesh.bounds();
  double area = 0;
  for (size_t t = 0; t < s.mesh.triangle_count(); ++t) area += 0.5 * s.mesh.double_area(t);
  json j = {{"scene", s.path},
            {"triangles", s.mesh.triangle_count()},
            {"vertices", s.mesh.positions.size()},
            {"mesh_instances", s.mesh_instances},
            {"input_triangles", s.report.input_triangles},
            {"zero_area_dropped", s.report.zero_area_dropped},
            {"non_triangle_primitives_skipped", s.report.non_triangle_skipped},
            {"surface_area", area},
            {"bounds", bounds_json(b)}};
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene            %s\n", s.path.c_str());
  std::printf("triangles        %zu (read %zu, zero-area dropped %zu)\n", s.mesh.triangle_count(),
              s.report.input_triangles, s.report.zero_area_dropped);
  std::printf("vertices         %zu\n", s.mesh.positions.size());
  std::printf("mesh instances   %zu (non-triangle primitives skipped: %zu)\n", s.mesh_instances,
              s.report.non_triangle_skipped);
  std::printf("surface area     %.6g\n", area);
  std::printf("bounds           [%g, %g, %g] - [%g, %g, %g]\n", b.lo.x, b.lo.y, b.lo.z, b.hi.x, b.hi.y, b.hi.z);
  return 0;
}

json report_json(const BuildReport& r) {
  const BuildRequest& q = r.request;
  return {{"task", to_string(q.task)},
          {"builder", q.builder},
          {"cost", {{"kind", to_string(q.cost.kind)}, {"ct", q.cost.cost_traversal}, {"ci", q.cost.cost_intersect},
                    {"radius", q.cost.radius}}},
          {"depth", q.depth},
          {"samples", q.samples},
          {"seed", q.seed},
          {"primitives", r.primitives},
          {"references", r.references},
          {"top", {{"cost_samples", r.top_cost_samples}, {"cost_all", r.top_cost_all}, {"nodes", r.top_nodes},
                   {"leaves", r.top_leaves}, {"depth", r.top_depth}}},
          {"final", {{"cost", r.final_cost}, {"cost_abs", r.final_cost_abs}, {"nodes", r.nodes}, {"leaves", r.leaves},
                     {"depth", r.depth}}},
          {"ms", {{"primitives", r.ms_primitives}, {"samples", r.ms_samples}, {"top", r.ms_top},
                  {"populate", r.ms_populate}, {"expand", r.ms_expand}, {"build", r.ms_build()}}}};
}

int cmd_build(int argc, char** argv) {
  cli::Args args(argc, argv, 2, {"json", "complete", "binned-expansion"},
                 {"task", "builder", "depth", "samples", "seed", "points", "bins", "oracle-bins", "cost", "ct", "ci",
                  "radius", "out", "dump-json"});
  if (args.positional().size() != 1) throw cli::UsageError("build: expected one scene file");
  if (!args.has("task")) throw cli::UsageError("build: --task nn|rt is required");
  Task task;
  try {
    task = parse_task(args.str("task", ""));
  } catch (const InvalidArgument& e) {
    throw cli::UsageError(e.what());
  }
  std::string builder = args.str("builder", "greedy");
  if (builder != "greedy" && builder != "binned" && builder != "oracle" && builder != "full")
    throw cli::UsageError("build: unknown builder '" + builder + "' (expected greedy, binned, oracle or full)");
  BuildRequest req = make_request(task, builder);
  req.depth = int(args.integer("depth", -1, -1, builder == "oracle" ? 6 : 16));
  req.samples = size_t(args.integer("samples", 2048, 1, 1 << 24));
  req.seed = uint64_t(args.integer("seed", 1, 0, (1ll << 62)));
  req.nn_points = size_t(args.integer("points", 1000000, 1, 1ll << 31));
  req.bins = int(args.integer("bins", 32, 12, 256));
  req.oracle_bins = int(args.integer("oracle-bins", 16, 4, 64));
  req.complete = args.flag("complete");
  req.exact_expansion = !args.flag("binned-expansion");
  if (args.has("cost")) {
    try {
      req.cost.kind = parse_cost_kind(args.str("cost", ""));
    } catch (const InvalidArgument& e) {
      throw cli::UsageError(e.what());
    }
  }
  req.cost.cost_traversal = args.real("ct", req.cost.cost_traversal, 0, 1e6);
  req.cost.cost_intersect = args.real("ci", req.cost.cost_intersect, 1e-9, 1e6);
  req.cost.radius = args.real("radius", req.cost.radius, 0, 1);

  Scene scene = load_gltf(args.positional()[0]);
  BuildReport r = run_build(scene, req);
  if (args.has("out")) save_tree(r.tree, args.str("out", ""));
  if (args.has("dump-json")) {
    FILE* f = std::fopen(args.str("dump-json", "").c_str(), "w");
    if (!f) throw InputError(args.str("dump-json", ""), "cannot open for writing");
    std::string text = tree_to_json(r.tree);
    std::fwrite(text.data(), 1, text.size(), f);
    std::fclose(f);
  }
  json j = report_json(r);
  j["scene"] = scene.path;
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  std::printf("scene             %s\n", scene.path.c_str());
  std::printf("task / builder    %s / %s (%s, ct %.3g, ci %.3g, r %.3g)\n", to_string(task), builder.c_str(),
              to_string(req.cost.kind), req.cost.cost_traversal, req.cost.cost_intersect, req.cost.radius);
  std::printf("primitives        %zu (references in leaves %zu)\n", r.primitives, r.references);
  if (builder != "full") {
    std::printf("top tree          depth %d, %zu nodes, %zu leaves, M = %zu\n", r.top_depth, r.top_nodes, r.top_leaves,
                req.samples);
    std::printf("top cost          %.6g on samples, %.6g on all primitives (normalised)\n", r.top_cost_samples,
                r.top_cost_all);
  }
  std::printf("final cost        %.6g normalised (%.6g absolute)\n", r.final_cost, r.final_cost_abs);
  std::printf("final tree        %zu nodes, %zu leaves, depth %d\n", r.nodes, r.leaves, r.depth);
  std::printf("build ms          top %.2f + populate %.2f + expand %.2f = %.2f (sampling %.2f not included)\n",
              r.ms_top, r.ms_populate, r.ms_expand, r.ms_build(), r.ms_primitives + r.ms_samples);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) {
      std::fputs(kUsage, stderr);
      return 2;
    }
    std::string cmd = argv[1];
    if (cmd == "help" || cmd == "--help" || cmd == "-h") {
      std::fputs(kUsage, stdout);
      return 0;
    }
    for (int i = 2; i < argc; ++i)
      if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
        std::fputs(kUsage, stdout);
        return 0;
      }
    if (cmd == "info") return cmd_info(argc, argv);
    if (cmd == "build") return cmd_build(argc, argv);
    throw cli::UsageError("unknown command '" + cmd + "'");
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "nkd: error: %s\n%s", e.what(), kUsage);
    return 2;
  } catch (const InvalidArgument& e) {
    std::fprintf(stderr, "nkd: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "nkd: error: %s\n", e.what());
    return 1;
  }
}
