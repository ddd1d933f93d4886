// SPDX-License-Identifier: MIT
// nkd: the command line. Subcommands: info, build, query, and with Embree render and trace
// (nkd_rt.cpp). Every figure printed is also available as JSON on stdout with --json.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <nlohmann/json.hpp>
#include <sstream>

#include "nkd/app/args.h"
#include "nkd/app/neural_flags.h"
#ifdef NKD_WITH_EMBREE
#include "nkd_rt.h"
#endif
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/file.h"
#include "nkd/io/gltf.h"
#include "nkd/io/npy.h"
#include "nkd/io/tree_file.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/neural/model.h"
#include "nkd/neural/policy.h"
#include "nkd/query/point_index.h"

using nlohmann::json;
using namespace nkd;

namespace {

const char* kUsage =
    "usage: nkd <command> [options]\n"
    "commands:\n"
    "  info SCENE [--json]                      triangles, bounds, dropped counts\n"
    "  build SCENE --task nn|rt --builder greedy|binned|oracle|full|neural [--model M.nkdm]\n"
    "        [--inference recursive|greedy] [--device SELECTOR] [--points-file pts.npy (nn, instead of SCENE)]\n"
    "        [--depth D] [--samples M] [--seed S] [--points N] [--bins K] [--oracle-bins K]\n"
    "        [--cost sah|vvh] [--ct X] [--ci X] [--radius R] [--leaf-term linear|expansion (oracle)] [--complete] "
    "[--expansion fast|exact|binned|surface] "
    "[--bucket B] "
    "[--profile]\n"
    "        [--top-only] [--check N|all] [--check-pricing sample|expansion] [--threads T] [--out tree.nkdt]\n"
    "        [--dump-json tree.json] [--json]\n"
    "  query SCENE | --points-file pts.npy [--tree tree.nkdt [--trust-tree]] [--builder neural|greedy|binned|full]\n"
    "        [--model M.nkdm] [--inference recursive|greedy] [--check N|all] [--check-pricing sample|expansion]\n"
    "        [--depth D] [--expansion fast|exact|binned|surface]\n"
    "        [--bucket B]\n"
    "        [--points N] [--seed S] [--queries q.npy | --num-queries Q] (--k K | --radius R | --locate)\n"
    "        [--out-indices i.npy] [--out-dists d.npy] [--out-counts c.npy] [--squared] [--threads T]\n"
    "        [--order spatial|input] [--json]\n"
    "  help                                      this text\n";

const char* kUsageNotes =
    "build: the top tree (depth D on M samples) is populated with every primitive and its leaves\n"
    "expanded by the greedy builder; nn primitives are N area-weighted surface samples (default 1e6),\n"
    "rt primitives the triangles. 'full' is the greedy builder on all primitives (the baseline).\n"
    "Costs are normalised: Eq. 4 divided by the cost of the root as one leaf. Exit codes: 0 ok,\n"
    "1 runtime error, 2 bad usage. --builder neural infers the top recursively by default (the\n"
    "expanded tree's minimum; better final trees, slower: docs/results/neural_nn.md);\n"
    "--inference greedy descends only the chosen nodes. An nn neural\n"
    "build checks its top on 8192 of the points: a split of the top is kept only where it costs\n"
    "less, expanded, than the greedy builder's subtree from its node, else the node becomes a leaf\n"
    "of the top (--check N: on N points, 0: off, all: on every point, the best pruning of the top at\n"
    "about 5x the default build's time, docs/results/draw_study.md; any nn top builder takes it; --verify N, its old\n"
    "name, is read too; --check-pricing: its subsample's trees priced as the full set's would be,\n"
    "'expansion', the default, or as they stand, 'sample'; docs/results/check_density.md).\n"
    "rt builds are not checked by default; --check N checks an rt top on N of the triangles,\n"
    "their trees priced as they stand ('sample', rt's default; 'expansion' is measured worse\n"
    "for rt: docs/results/rt_check.md).\n"
    "--expansion surface (nn): the leaves are expanded with the surface VVH,\n"
    "where a node's weight is the share of the points within r_q of it (r_q: their median\n"
    "nearest-neighbour distance), not its volume: for queries drawn like the points\n"
    "(docs/results/surface_cost.md); the costs reported stay VVH. Its model:\n"
    "--model models/nn_svh_d5.nkdm (trained on that weight: unchecked, --check 0, its trees cost\n"
    "the surface VVH's over all points; docs/results/surface_model.md).\n"
    "query: builds a VVH tree (default: the neural hybrid, as build does) or loads one with --tree\n"
    "(built over the same points: its fingerprint is checked) and answers the queries exactly:\n"
    "--k K nearest neighbours (1..64; ties by distance, then index), --radius R\n"
    "(world units, closed ball d <= R) counts and indices, or --locate (population of the query's\n"
    "leaf). Points: N area-weighted samples of SCENE (seed S) or an (N, 3) .npy file; queries: a\n"
    "(Q, 3) .npy file or Q surface samples (seed S + 1000); float64 and Fortran-order files are\n"
    "converted, with a note. Outputs (.npy; a name without .npy gets the extension):\n"
    "knn indices int64 (Q, k) and distances float32 (Q, k), plain unless --squared (rows padded\n"
    "with -1 / inf when N < k); radius: counts int64 (Q, 1) in --out-counts and the indices of all\n"
    "queries concatenated, each query's ascending by (distance, index), int64 (total, 1); locate:\n"
    "populations int64 (Q, 1). Batches of 4096 queries or more are searched in the queries' spatial\n"
    "(Morton) order, which does not change any answer and runs incoherent queries faster\n"
    "(docs/results/bench_nn.md);\n"
    "--order input searches them as given (for queries that are coherent already).\n";

void print_usage(FILE* f) {
  std::fputs(kUsage, f);
#ifdef NKD_WITH_EMBREE
  std::fputs(cli::kRtCommands, f);
#endif
  std::fputs(kUsageNotes, f);
#ifdef NKD_WITH_EMBREE
  std::fputs(cli::kRtNotes, f);
#endif
}

// `nkd COMMAND --help`: that command's usage lines (and the BVH options for render and trace),
// then its paragraph of the notes (a paragraph starts with "label:", label naming commands by /).
void print_command_usage(FILE* f, const std::string& cmd) {
  std::string commands = kUsage, notes = kUsageNotes;
#ifdef NKD_WITH_EMBREE
  commands += cli::kRtCommands;
  notes += cli::kRtNotes;
#endif
  auto lines = [](const std::string& text) {
    std::vector<std::string> out;
    std::istringstream in(text);
    for (std::string l; std::getline(in, l);) out.push_back(l);
    return out;
  };
  std::fprintf(f, "usage: nkd %s [options]\n", cmd.c_str());
  // A command's lines, and for render and trace the BVH options block: a first line and its
  // continuation lines (indented by 8).
  const bool rt = cmd == "render" || cmd == "trace";
  bool in_block = false;
  for (const std::string& l : lines(commands)) {
    if (l.rfind("  " + cmd + " ", 0) == 0 || (rt && l.rfind("BVH options", 0) == 0))
      in_block = true;
    else if (l.rfind("        ", 0) != 0)
      in_block = false;
    if (in_block) std::fprintf(f, "%s\n", l.c_str());
  }
  bool in_note = false;
  for (const std::string& l : lines(notes)) {
    const size_t colon = l.find(':');
    const std::string label = colon == std::string::npos ? "" : l.substr(0, colon);
    const bool starts = !label.empty() && label.find_first_not_of("abcdefghijklmnopqrstuvwxyz/") == std::string::npos;
    if (starts) {
      in_note = false;
      std::istringstream parts(label);
      for (std::string part; std::getline(parts, part, '/');) in_note = in_note || part == cmd;
    }
    if (in_note) std::fprintf(f, "%s\n", l.c_str());
  }
}

json bounds_json(const Bounds& b) { return {{"lo", {b.lo.x, b.lo.y, b.lo.z}}, {"hi", {b.hi.x, b.hi.y, b.hi.z}}}; }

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

// The BuildRequest of nkd build's flags (builder, depth, samples, seed, points, bins, expansion,
// bucket, cost); the neural top and the check are set after it.
BuildRequest request_from_flags(const cli::Args& args, Task task, Builder builder) {
  BuildRequest req = make_request(task, builder);
  req.depth = int(args.integer("depth", -1, -1, builder == Builder::kOracle ? 6 : 16));
  req.samples = size_t(args.integer("samples", 2048, 1, 1 << 24));
  req.seed = uint64_t(args.integer("seed", 1, 0, (1ll << 62)));
  req.nn_points = size_t(args.integer("points", 1000000, 1, 1ll << 31));
  req.bins = int(args.integer("bins", 32, 12, 256));
  req.oracle_bins = int(args.integer("oracle-bins", 16, 4, 64));
  req.complete = args.flag("complete");
  req.expansion = cli::parse_split_search(args.str("expansion", args.flag("binned-expansion") ? "binned" : "fast"));
  req.bucket = uint32_t(args.integer("bucket", kDefaultBucket, 1, 4096));
  req.expand = !args.flag("top-only");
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
  if (args.has("leaf-term")) {
    if (builder != Builder::kOracle)
      throw cli::UsageError("--leaf-term: for --builder oracle (a neural model carries its own leaf term)");
    try {
      if (parse_leaf_term_kind(args.str("leaf-term", "")) == LeafTermKind::kExpansion) {
        req.cost.leaf = fitted_leaf_term(req.cost.kind);
      }
    } catch (const InvalidArgument& e) {
      throw cli::UsageError(e.what());
    }
  }
  return req;
}

// The per-level profile of the fast expansion (--profile) as JSON rows.
json profile_json(const BuildProfile& profile) {
  json prof = json::array();
  for (int l = 0; l < BuildProfile::kLevels; ++l)
    if (profile.nodes[l])
      prof.push_back({{"level", l},
                      {"nodes", profile.nodes[l].load()},
                      {"points", profile.points[l].load()},
                      {"ms_search", double(profile.ns_search[l]) * 1e-6},
                      {"ms_partition", double(profile.ns_partition[l]) * 1e-6}});
  return prof;
}

// nkd build's text output (what --json prints as JSON, j).
void print_build(const json& j, const BuildReport& r, const BuildRequest& req, Builder builder, Task task,
                 double ms_setup) {
  if (j.contains("profile")) {
    std::printf(
        "profile (fast expansion, thread time summed per level)\n  level    nodes     points  search ms  partition "
        "ms\n");
    for (const json& l : j["profile"])
      std::printf("  %5d %8zu %10zu %10.2f %13.2f\n", l["level"].get<int>(), l["nodes"].get<size_t>(),
                  l["points"].get<size_t>(), l["ms_search"].get<double>(), l["ms_partition"].get<double>());
  }
  std::printf("scene             %s\n", j["scene"].get<std::string>().c_str());
  {
    const std::string shown = req.builder == builder ? std::string(to_string(builder))
                                                     : std::string(to_string(builder)) +
                                                           " (declined by the policy: " + to_string(req.builder) + ")";
    auto g = [](double v) {
      char buf[32];
      std::snprintf(buf, sizeof buf, "%.3g", v);
      return std::string(buf);
    };
    std::string cost = std::string(to_string(req.cost.kind)) + ", ct " + g(req.cost.cost_traversal) + ", ci " +
                       g(req.cost.cost_intersect);
    if (req.cost.kind == CostKind::kVvh) cost += ", r " + g(req.cost.radius) + " x the root box's largest extent";
    std::printf("task / builder    %s / %s (%s)\n", to_string(task), shown.c_str(), cost.c_str());
  }
  std::printf("primitives        %zu (references in leaves %zu)\n", r.primitives, r.references);
  if (req.builder != Builder::kFull) {
    std::printf("top tree          depth %d, %zu nodes, %zu leaves, M = %zu\n", r.top_depth, r.top_nodes, r.top_leaves,
                req.samples);
    if (req.check > 0)
      std::printf(
          "top check         on %zu %s, expanded: this top %.6g, pruned %.6g (%zu inner nodes to "
          "leaves%s, %zu nodes kept), greedy builder %.6g\n",
          std::min(req.check, r.primitives), req.task == Task::kRt ? "triangles" : "points", r.check_cost_top,
          r.check_cost, r.check_pruned, r.check_replaced ? ": the root, the greedy builder's tree" : "", r.kept_top_nodes, r.check_cost_greedy);
    std::printf("top cost          %.6g on samples, %.6g on all primitives%s (normalised)\n", r.top_cost_samples,
                r.top_cost_all, r.check_pruned > 0 ? " (the kept top)" : "");
  }
  std::printf("final cost        %.6g normalised (%.6g absolute)\n", r.final_cost, r.final_cost_abs);
  std::printf("final tree        %zu nodes, %zu leaves, depth %d\n", r.nodes, r.leaves, r.depth);
  if (req.builder != Builder::kFull && req.expand) {
    const json& fs = j["final_split"];
    std::printf(
        "final cost parts  top's inner nodes %.6g + expanded leaves %.6g (the top counts them as %.6g); "
        "per primitive %.3g-%.3g of ci over %zu leaves\n",
        fs["top_inner"].get<double>(), fs["expanded"].get<double>(), fs["top_leaves_as_leaves"].get<double>(),
        fs["per_primitive"]["min"].get<double>(), fs["per_primitive"]["max"].get<double>(),
        fs["per_primitive"]["leaves"].get<size_t>());
  }
  std::printf(
      "build ms          set-up %.2f + top %.2f + check %.2f + populate %.2f + expand %.2f = %.2f (sampling %.2f "
      "not included)\n",
      ms_setup, r.ms_top, r.ms_check, r.ms_populate, r.ms_expand, ms_setup + r.ms_build(),
      r.ms_primitives + r.ms_samples);
}

// nkd build's input: a scene, or (nn) the points of a .npy file. An nn build over a scene gets its
// points sampled here, while the OpenCL runtime still starts (as nkd query does), not inside the
// build after it; ms_sampling is that sampling's time (0 for a file).
struct BuildInput {
  Scene scene;
  std::vector<Vec3> points;
  double ms_sampling = 0;
};

BuildInput load_build_input(const cli::Args& args, Task task, BuildRequest& req) {
  BuildInput in;
  if (args.has("points-file")) {
    if (task != Task::kNn) throw cli::UsageError("build: --points-file builds nn trees only");
    std::string note;
    in.points = load_npy_points(args.str("points-file", ""), &note);
    cli::print_conversion(args.str("points-file", ""), note);
    in.scene.path = args.str("points-file", "");
    req.nn_points = in.points.size();
    return in;
  }
  in.scene = load_gltf(args.positional()[0]);
  if (task == Task::kNn) {
    Timer t;
    in.points = nn_primitives(in.scene, req);
    in.ms_sampling = t.ms();
  }
  return in;
}

int cmd_build(int argc, char** argv) {
  cli::Args args(argc, argv, 2, {"json", "complete", "binned-expansion", "top-only", "profile"},
                 {"expansion", "bucket",      "task",   "builder",     "depth", "samples", "seed",      "points",
                  "bins",      "oracle-bins", "cost",   "ct",          "ci",    "radius",  "out",       "dump-json",
                  "model",     "inference",   "device", "points-file", "check", "verify",  "leaf-term", "threads",
                  "check-pricing"});
  if (args.has("threads")) set_thread_count(int(args.integer("threads", 0, 1, 1024)));
  const bool from_points = args.has("points-file");
  if (args.positional().size() != (from_points ? 0u : 1u))
    throw cli::UsageError("build: expected one scene file, or --points-file pts.npy (nn) instead");
  {
    const std::vector<std::string> inputs = {from_points ? args.str("points-file", "") : args.positional()[0],
                                             args.str("model", "")};
    for (const char* flag : {"out", "dump-json"})
      if (args.has(flag)) check_not_an_input(args.str(flag, ""), inputs, std::string("--") + flag);
  }
  if (!args.has("task")) throw cli::UsageError("build: --task nn|rt is required");
  Task task;
  try {
    task = parse_task(args.str("task", ""));
  } catch (const InvalidArgument& e) {
    throw cli::UsageError(e.what());
  }
  const Builder builder = cli::builder_flag(args, "build", Builder::kGreedy, kTreeBuilders);
  BuildRequest req = request_from_flags(args, task, builder);

  Device device(args.str("device", ""));
  if (builder == Builder::kNeural) device.start();  // the OpenCL runtime starts while the input loads
  BuildInput in = load_build_input(args, task, req);
  const Scene& scene = in.scene;
  // The neural top: a trained model on the OpenCL device, depth by the policy unless --depth.
  std::unique_ptr<NeuralTop> neural;
  TopBuilder top;
  Timer setup;
  if (builder == Builder::kNeural) {
    size_t prims = task == Task::kNn ? req.nn_points : scene.mesh.triangle_count();
    neural = cli::make_neural_top(args, device, task, req.cost.kind, prims, req.depth, args.flag("json"));
    // The model's depth and (nn) the check of its top; where the policy declines the model, the
    // greedy builder on every primitive.
    top = apply_choice(*neural, req);
  }
  const long long check = cli::check_flag(args);
  if (check >= 0 && builder == Builder::kFull)
    throw cli::UsageError("build: --check checks a top tree (not with --builder full)");
  if (args.has("check-pricing") && (builder == Builder::kFull || (task == Task::kRt && check < 0)))
    throw cli::UsageError(
        "build: --check-pricing prices the top check (not with --builder full; rt builds are checked with --check N)");
  if (check >= 0 && req.builder != Builder::kFull)
    req.check = size_t(check);  // a declined model: the full build has no top to check
  req.check_pricing = cli::check_pricing_flag(args, req.check_pricing);  // the task's default (make_request)
  req.leaf_tight = args.flag("json");  // the fit's data (scripts/leaf_term_fit.py); text does not print it
  BuildProfile profile;
  if (args.flag("profile")) req.profile = &profile;
  req.fingerprint = args.has("out");
  const double ms_setup = setup.ms();  // OpenCL context, model, program build (from the cache when warm)
  BuildReport r = task == Task::kNn ? run_build_points(in.points, req, top, scene.path) : run_build(scene, req, top);
  if (task == Task::kNn) r.ms_primitives = in.ms_sampling;
  if (neural && neural->net && !device.context().profile().empty()) device.context().print_profile();
  if (args.has("out")) save_tree(r.tree, args.str("out", ""), r.fingerprint);
  if (args.has("dump-json")) write_file_atomic(args.str("dump-json", ""), tree_to_json(r.tree));
  json j = json::parse(build_report_json(r));
  j["scene"] = scene.path;
  // What a caller pays for the tree: the set-up (device, model, programs) and the build parts.
  j["ms"]["setup"] = ms_setup;
  j["ms"]["build_with_setup"] = ms_setup + r.ms_build();
  j["threads"] = thread_count();
  if (neural) j["neural"] = json::parse(neural->info_json());
  if (req.profile) j["profile"] = profile_json(profile);
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  print_build(j, r, req, builder, task, ms_setup);
  return 0;
}

// nkd query's tree: loaded (its fingerprint must be these points' unless --trust-tree), or built
// as nkd build does (the neural top by default: the model, the policy's depth, the check). `build`
// gets the JSON that describes it.
std::unique_ptr<PointTree> query_tree(const cli::Args& args, const std::vector<Vec3>& points, Builder builder,
                                      uint64_t seed, Device& device, const std::string& source, json& build) {
  std::unique_ptr<PointTree> ptree;
  if (args.has("tree")) {
    ptree = std::make_unique<PointTree>(PointTree::load(points, args.str("tree", ""), args.flag("trust-tree"), source));
    build["loaded"] = args.str("tree", "");
  } else {
    TreeOptions o;
    o.builder = builder;
    o.depth = int(args.integer("depth", -1, -1, 16));
    o.seed = seed;
    o.expansion = cli::parse_split_search(args.str("expansion", "fast"));
    o.bucket = uint32_t(args.integer("bucket", kDefaultBucket, 1, 4096));
    o.model = args.str("model", "");
    o.inference = cli::inference_flag(args);
    o.check = cli::check_flag(args);
    o.check_pricing = cli::check_pricing_flag(args);
    ptree = std::make_unique<PointTree>(points, o, &device, source);
    const json r = json::parse(ptree->report_json());
    build = {{"builder", to_string(builder)},
             {"cost", r["final"]["cost"]},
             {"nodes", r["final"]["nodes"]},
             {"leaves", r["final"]["leaves"]},
             {"depth", r["final"]["depth"]},
             {"ms",
              {{"setup", r["ms"]["setup"]},
               {"top", r["ms"]["top"]},
               {"check", r["ms"]["check"]},
               {"populate", r["ms"]["populate"]},
               {"expand", r["ms"]["expand"]}}}};
    if (r.contains("neural")) build["neural"] = r["neural"];
    if (r["check"]["points"].get<size_t>() > 0) build["check"] = r["check"];  // points, pricing, its costs
  }
  return ptree;
}

// Answers the queries in nkd query's mode (--locate, --radius or --k), writes the outputs asked
// for, and records the mode, its figures and its time in j.
void run_queries(const cli::Args& args, const PointIndex& index, const std::vector<Vec3>& queries, QueryOrder order,
                 int k, float radius, json& j) {
  const size_t nq = queries.size();
  Timer t;
  // As numpy's save does (and nkd trace --out), a name without .npy gets the extension.
  auto out_path = [&](const char* key) { return args.has(key) ? cli::with_npy(args.str(key, "")) : std::string(); };
  if (args.flag("locate")) {
    std::vector<uint32_t> pop = index.locate_batch(queries, order);
    double ms = t.ms();
    j["mode"] = "locate";
    double mean = 0;
    for (uint32_t p : pop) mean += p;
    j["mean_population"] = mean / double(nq);
    j["ms"] = ms;
    if (!out_path("out-counts").empty())
      save_npy_int64(out_path("out-counts"), std::vector<int64_t>(pop.begin(), pop.end()), nq, 1);
  } else if (args.has("radius")) {
    std::vector<uint32_t> counts = index.radius_count_batch(queries, radius, order);
    double ms = t.ms();
    j["mode"] = "radius";
    j["radius"] = radius;
    uint64_t total = 0;
    for (uint32_t c : counts) total += c;
    j["mean_count"] = double(total) / double(nq);
    j["ms"] = ms;
    if (!out_path("out-counts").empty())
      save_npy_int64(out_path("out-counts"), std::vector<int64_t>(counts.begin(), counts.end()), nq, 1);
    if (!out_path("out-indices").empty()) {
      std::vector<int64_t> all;
      all.reserve(total);
      std::vector<Neighbor> found;
      for (const Vec3& q : queries) {
        index.radius_search(q, radius, found);
        for (const Neighbor& n : found) all.push_back(int64_t(n.index));
      }
      save_npy_int64(out_path("out-indices"), all, all.size(), 1);
    }
  } else {
    std::vector<uint32_t> idx;
    std::vector<float> d2;
    index.knn_batch(queries, k, idx, d2, order);
    double ms = t.ms();
    j["mode"] = "knn";
    j["k"] = k;
    j["ms"] = ms;
    double mean_d = 0;
    for (size_t i = 0; i < nq; ++i) mean_d += std::sqrt(double(d2[i * size_t(k)]));
    j["mean_nearest_distance"] = mean_d / double(nq);
    if (!out_path("out-indices").empty()) {
      std::vector<int64_t> v(idx.size());
      for (size_t i = 0; i < idx.size(); ++i) v[i] = idx[i] == UINT32_MAX ? -1 : int64_t(idx[i]);
      save_npy_int64(out_path("out-indices"), v, nq, size_t(k));
    }
    if (!out_path("out-dists").empty()) {
      if (!args.flag("squared"))
        for (float& d : d2) d = std::sqrt(d);
      save_npy_float32(out_path("out-dists"), d2, nq, size_t(k));
    }
  }
}

// nkd query's text output (what --json prints as JSON, j).
void print_query(const json& j, size_t points, const std::string& source, const json& build) {
  std::printf("points            %zu from %s\n", points, source.c_str());
  std::printf("tree              %s\n", build.dump().c_str());
  std::printf("queries           %zu, mode %s, %d threads\n", j["queries"].get<size_t>(),
              j["mode"].get<std::string>().c_str(), thread_count());
  std::printf("query time        %.2f ms (%.3g queries/s)\n", j["ms"].get<double>(), j["queries_per_s"].get<double>());
  if (j.contains("mean_nearest_distance"))
    std::printf("mean nearest      %.6g\n", j["mean_nearest_distance"].get<double>());
  if (j.contains("mean_count")) std::printf("mean count        %.6g\n", j["mean_count"].get<double>());
  if (j.contains("mean_population")) std::printf("mean population   %.6g\n", j["mean_population"].get<double>());
}

// nkd query's points: the .npy file's, or samples of the scene (which `scene` then holds).
std::vector<Vec3> query_points(const cli::Args& args, const std::string& source, bool from_file, uint64_t seed,
                               Scene& scene) {
  if (from_file) {
    std::string note;
    std::vector<Vec3> points = load_npy_points(source, &note);
    cli::print_conversion(source, note);
    return points;
  }
  scene = load_gltf(source);
  return sample_surface_area_weighted(scene.mesh, size_t(args.integer("points", 1000000, 1, 1ll << 31)), seed);
}

// nkd query's queries: --queries' file, or --num-queries drawn like the points (a subset of a
// points file's, or other samples of the scene's surface).
std::vector<Vec3> query_queries(const cli::Args& args, const std::vector<Vec3>& points, const Scene& scene,
                                bool from_file, uint64_t seed) {
  if (args.has("queries")) {
    std::string note;
    std::vector<Vec3> queries = load_npy_points(args.str("queries", ""), &note);
    cli::print_conversion(args.str("queries", ""), note);
    return queries;
  }
  size_t q = size_t(args.integer("num-queries", 100000, 1, 1ll << 31));
  return from_file ? subsample(points, std::min(q, points.size()), seed + 1000)
                   : sample_surface_area_weighted(scene.mesh, q, seed + 1000);
}

int cmd_query(int argc, char** argv) {
  cli::Args args(
      argc, argv, 2, {"json", "squared", "locate", "trust-tree"},
      {"points-file", "tree",   "builder",     "depth",     "points",     "seed",    "queries", "num-queries",
       "k",           "radius", "out-indices", "out-dists", "out-counts", "threads", "order",   "expansion",
       "bucket",      "model",  "inference",   "device",    "check",      "verify", "check-pricing"});
  bool from_file = args.has("points-file");
  if (from_file == (args.positional().size() == 1) || args.positional().size() > 1)
    throw cli::UsageError("query: give one scene file or --points-file, not both");
  int modes = int(args.has("k")) + int(args.has("radius")) + int(args.flag("locate"));
  if (modes > 1) throw cli::UsageError("query: choose one of --k, --radius, --locate");
  int k = int(args.integer("k", 1, 1, kMaxK));
  float radius = float(args.real("radius", 0, 0, 1e30));
  const Builder builder = cli::builder_flag(args, "query", Builder::kNeural,
                                            {Builder::kNeural, Builder::kGreedy, Builder::kBinned, Builder::kFull});
  if (args.has("threads")) set_thread_count(int(args.integer("threads", 0, 1, 1024)));
  uint64_t seed = uint64_t(args.integer("seed", 1, 0, 1ll << 62));
  QueryOrder order;
  try {
    order = parse_query_order(args.str("order", "spatial"));
  } catch (const InvalidArgument& e) {
    throw cli::UsageError(std::string("query: --order: ") + e.what());
  }

  {
    const std::vector<std::string> inputs = {from_file ? args.str("points-file", "") : args.positional()[0],
                                             args.str("queries", ""), args.str("tree", ""), args.str("model", "")};
    for (const char* flag : {"out-indices", "out-dists", "out-counts"})
      if (args.has(flag)) check_not_an_input(cli::with_npy(args.str(flag, "")), inputs, std::string("--") + flag);
  }
  Timer t;
  // The OpenCL runtime starts while the points load (a neural build needs it; a declined model
  // leaves it unused).
  Device device(args.str("device", ""));
  if (builder == Builder::kNeural && !args.has("tree")) device.start();
  Scene scene;
  const std::string source = from_file ? args.str("points-file", "") : args.positional()[0];
  std::vector<Vec3> points = query_points(args, source, from_file, seed, scene);
  double ms_points = t.ms();
  t.reset();
  json build;
  std::unique_ptr<PointTree> ptree = query_tree(args, points, builder, seed, device, source, build);
  double ms_build = t.ms();
  const PointIndex& index = ptree->index();

  const std::vector<Vec3> queries = query_queries(args, points, scene, from_file, seed);
  size_t nq = queries.size();
  json j;
  j["points"] = {{"source", source}, {"count", points.size()}};
  j["queries"] = nq;
  j["threads"] = thread_count();
  j["order"] = to_string(order);
  j["build"] = build;
  run_queries(args, index, queries, order, k, radius, j);
  j["ms_points"] = ms_points;
  j["ms_build"] = ms_build;
  j["queries_per_s"] = double(nq) / (j["ms"].get<double>() / 1e3);
  if (args.flag("json")) {
    std::cout << j.dump(2) << "\n";
    return 0;
  }
  print_query(j, points.size(), source, build);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  try {
    if (argc < 2) {
      print_usage(stderr);
      return 2;
    }
    std::string cmd = argv[1];
    if (cmd == "help" || cmd == "--help" || cmd == "-h") {
      print_usage(stdout);
      return 0;
    }
    for (int i = 2; i < argc; ++i)
      if (std::string(argv[i]) == "--help" || std::string(argv[i]) == "-h") {
        const bool known = cmd == "info" || cmd == "build" || cmd == "query" || cmd == "render" || cmd == "trace";
        known ? print_command_usage(stdout, cmd) : print_usage(stdout);
        return 0;
      }
    if (cmd == "info") return cmd_info(argc, argv);
    if (cmd == "build") return cmd_build(argc, argv);
    if (cmd == "query") return cmd_query(argc, argv);
#ifdef NKD_WITH_EMBREE
    if (cmd == "render") return cli::cmd_render(argc, argv);
    if (cmd == "trace") return cli::cmd_trace(argc, argv);
#endif
    throw cli::UsageError("unknown command '" + cmd + "'");
  } catch (const cli::UsageError& e) {
    std::fprintf(stderr, "nkd: error: %s\n", e.what());
    print_usage(stderr);
    return 2;
  } catch (const InvalidArgument& e) {
    std::fprintf(stderr, "nkd: error: %s\n", e.what());
    return 2;
  } catch (const std::exception& e) {
    std::fprintf(stderr, "nkd: error: %s\n", e.what());
    return 1;
  }
}
