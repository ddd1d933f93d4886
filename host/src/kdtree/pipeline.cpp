// SPDX-License-Identifier: MIT
#include "nkd/kdtree/pipeline.h"

#include <algorithm>

#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/build_oracle.h"
#include "nkd/kdtree/build_svh.h"
#include "nkd/kdtree/check.h"
#include "nkd/kdtree/populate.h"

namespace nkd {

Task parse_task(const std::string& s) {
  if (s == "nn") return Task::kNn;
  if (s == "rt") return Task::kRt;
  throw InvalidArgument("unknown task '" + s + "' (expected nn or rt)");
}

const char* to_string(Task t) { return t == Task::kNn ? "nn" : "rt"; }

const char* to_string(CheckPricing p) { return p == CheckPricing::kSample ? "sample" : "expansion"; }

CheckPricing parse_check_pricing(const std::string& s) {
  if (s == "sample") return CheckPricing::kSample;
  if (s == "expansion") return CheckPricing::kExpansion;
  throw InvalidArgument("unknown check pricing '" + s + "' (sample or expansion)");
}

namespace {
constexpr Builder kAllBuilders[] = {Builder::kNeural, Builder::kGreedy, Builder::kBinned,
                                    Builder::kOracle, Builder::kFull,   Builder::kEmbree};
}  // namespace

const char* to_string(Builder b) {
  switch (b) {
    case Builder::kGreedy:
      return "greedy";
    case Builder::kBinned:
      return "binned";
    case Builder::kOracle:
      return "oracle";
    case Builder::kFull:
      return "full";
    case Builder::kNeural:
      return "neural";
    case Builder::kEmbree:
      return "embree";
  }
  return "?";
}

std::string builder_names(const std::vector<Builder>& allowed) {
  std::string out;
  for (size_t i = 0; i < allowed.size(); ++i)
    out += (i == 0 ? "" : i + 1 == allowed.size() ? " or " : ", ") + std::string(to_string(allowed[i]));
  return out;
}

Builder parse_builder(const std::string& s, const std::vector<Builder>& allowed) {
  const std::vector<Builder> all(std::begin(kAllBuilders), std::end(kAllBuilders));
  const std::vector<Builder>& ok = allowed.empty() ? all : allowed;
  for (Builder b : ok)
    if (s == to_string(b)) return b;
  throw InvalidArgument("unknown builder '" + s + "' (expected " + builder_names(ok) + ")");
}

CostParams default_cost(Task t) {
  CostParams c;
  c.kind = t == Task::kNn ? CostKind::kVvh : CostKind::kSah;
  return c;
}

BuildRequest make_request(Task task, Builder builder) {
  BuildRequest r;
  r.task = task;
  r.builder = builder;
  r.cost = default_cost(task);
  // rt: the check's trees priced as they stand; the expansion pricing is measured worse there
  // (docs/results/rt_check.md), where it is better for nn (check_density.md).
  if (task == Task::kRt) r.check_pricing = CheckPricing::kSample;
  return r;
}

TopBuilder top_builder(const BuildRequest& req) {
  if (req.builder == Builder::kGreedy || req.builder == Builder::kBinned) {
    bool binned = req.builder == Builder::kBinned;
    int bins = req.bins;
    bool complete = req.complete;
    return [binned, bins, complete](const std::vector<Vec3>& s, const Bounds& box, const CostModel& cm, int depth) {
      GreedyOptions o;
      o.search = binned ? SplitSearch::kBinned : SplitSearch::kExact;
      o.bins = bins;
      o.max_depth = depth;
      o.complete = complete;
      std::vector<uint32_t> ids(s.size());
      for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
      return build_greedy_points(s, ids, box, cm, o);
    };
  }
  if (req.builder == Builder::kOracle) {
    int bins = req.oracle_bins;
    bool complete = req.complete;
    return [bins, complete](const std::vector<Vec3>& s, const Bounds& box, const CostModel& cm, int depth) {
      OracleOptions o;
      o.depth = depth;
      o.bins = bins;
      o.complete = complete;
      return build_oracle(s, box, cm, o).tree;
    };
  }
  throw InvalidArgument(std::string("builder ") + to_string(req.builder) +
                        " has no top builder here (expected greedy, binned or oracle; neural needs a model)");
}

std::vector<Vec3> nn_primitives(const Scene& scene, const BuildRequest& req) {
  return sample_surface_area_weighted(scene.mesh, req.nn_points, req.seed);
}

std::vector<Vec3> top_samples(const Scene& scene, const std::vector<Vec3>& nn_prims, const BuildRequest& req) {
  // nn: M of the N points uniformly (§4.1); rt: a triangle uniformly, then a point on it (§6.1).
  if (req.task == Task::kNn) return subsample(nn_prims, req.samples, req.seed ^ 0x5eedull);
  return rt_top_samples(scene.mesh, req.samples, req.seed);
}

std::vector<Vec3> rt_top_samples(const Mesh& mesh, size_t samples, uint64_t seed) {
  return sample_triangles_uniform(mesh, samples, seed ^ 0x5eedull);
}

namespace {
// Shared by both entry points: nn trees over `points` (scene unused), rt trees over scene->mesh.
// The report's figures of the final tree (costs[i]: C(node i), for the split at the top).
void finish_report(BuildReport& rep, KdTree tree, const CostModel& cm, std::vector<double>* costs) {
  TreeCost tc = tree_cost(tree, cm, rep.primitives, costs);
  rep.final_cost = tc.normalised;
  rep.final_cost_abs = tc.cost;
  rep.references = tc.references;
  rep.nodes = tree.nodes.size();
  rep.leaves = tree.leaf_count();
  rep.depth = tree.depth();
  rep.tree = std::move(tree);
}

// The greedy builder on every primitive (to depth req.depth when given).
KdTree build_full(const Scene& scene, const std::vector<Vec3>& points, const Bounds& world, const BuildRequest& req,
                  const CostModel& cm, GreedyOptions expand) {
  if (req.depth >= 0) expand.max_depth = req.depth;
  const size_t n = req.task == Task::kNn ? points.size() : scene.mesh.triangle_count();
  std::vector<uint32_t> ids(n);
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  return req.task == Task::kNn ? build_greedy_points(points, ids, world, cm, expand)
                               : build_greedy_triangles(scene.mesh, ids, world, cm, expand);
}

// The check of the top tree on the cost it leads to (check.h): on a subset of the primitives,
// every split of the top is kept only where it costs less, expanded, than handing its node to the
// greedy builder. Returns the checked top; the report gets its figures.
KdTree check_top(KdTree top, const Scene& scene, const std::vector<Vec3>& points, const Bounds& world,
                 const BuildRequest& req, const CostModel& cm, GreedyOptions check, BuildReport& rep) {
  Timer t;
  check.profile = nullptr;  // the profile is of the final tree's build
  TopCheck pruned;
  // kExpansion: each checked primitive stands for all/checked of the set the top is built on (check.h).
  auto scale = [&](size_t all, size_t checked) {
    return req.check_pricing == CheckPricing::kExpansion ? double(all) / double(checked) : 1.0;
  };
  if (req.task == Task::kRt) {  // on req.check of the triangles
    const size_t n = scene.mesh.triangle_count();
    const std::vector<uint32_t> subset = subsample_indices(n, std::min(req.check, n), req.seed ^ 0xc4ecull);
    pruned = check_top_triangles(top, scene.mesh, subset, world, cm, check, scale(n, subset.size()));
  } else {
    std::vector<Vec3> subset = req.check >= points.size() ? points : subsample(points, req.check, req.seed ^ 0xc4ecull);
    pruned = check_top_points(top, subset, cm, check, scale(points.size(), subset.size()));
  }
  // What it priced by: every primitive checked, or (rt) a cost without an expansion term, is
  // priced as it stands whatever was asked.
  if (!(pruned.scale > 1)) rep.request.check_pricing = CheckPricing::kSample;
  rep.check_cost_top = pruned.cost_unpruned;
  rep.check_cost = pruned.cost;
  rep.check_cost_greedy = pruned.cost_greedy;
  rep.check_pruned = pruned.pruned;
  rep.check_replaced = pruned.top.nodes.size() == 1 && !top.nodes[0].is_leaf();
  rep.ms_check = t.ms();
  return std::move(pruned.top);
}

BuildReport build_impl(const Scene* scene_ptr, const std::vector<Vec3>& points, double ms_primitives,
                       const BuildRequest& req, const TopBuilder& top_override, const std::string& source) {
  static const Scene kNoScene;
  const Scene& scene = scene_ptr ? *scene_ptr : kNoScene;
  BuildReport rep;
  rep.request = req;
  int depth = req.depth >= 0 ? req.depth : (req.builder == Builder::kOracle ? 4 : (req.task == Task::kNn ? 5 : 6));
  rep.request.depth = req.builder == Builder::kFull ? req.depth : depth;  // full: -1 = no depth limit
  if (req.samples == 0) throw InvalidArgument("build: --samples must be positive");
  if (req.task == Task::kNn && points.empty()) throw InvalidArgument("build: no points");

  Timer t;
  rep.ms_primitives = ms_primitives;
  rep.primitives = req.task == Task::kNn ? points.size() : scene.mesh.triangle_count();
  Bounds world = req.task == Task::kNn ? bounds_of(points) : scene.mesh.bounds();
  if (req.task == Task::kNn) validate_point_extent(world, source);
  if (req.fingerprint)
    rep.fingerprint = req.task == Task::kNn ? fingerprint_points(points) : fingerprint_mesh(scene.mesh);
  CostModel cm(req.cost, world);
  GreedyOptions expand;
  const bool points_only = req.expansion == SplitSearch::kFast || req.expansion == SplitSearch::kSurface;
  expand.search = req.task == Task::kRt && points_only ? SplitSearch::kExact : req.expansion;
  // The surface VVH's radius once for the whole build (every leaf's expansion shares it).
  if (req.task == Task::kNn && expand.search == SplitSearch::kSurface)
    expand.surface_radius = estimate_query_radius(points);
  if (req.task == Task::kNn) expand.min_leaf = std::max<uint32_t>(1, req.bucket);
  expand.profile = req.profile;
  expand.bins = req.bins;
  std::vector<double> costs;

  if (req.builder == Builder::kFull) {
    t.reset();
    KdTree tree = build_full(scene, points, world, req, cm, expand);
    rep.ms_expand = t.ms();
    finish_report(rep, std::move(tree), cm, &costs);
    return rep;
  }

  // Samples and the top tree on them, in the samples' own box.
  t.reset();
  std::vector<Vec3> samples = top_samples(scene, points, req);
  rep.ms_samples = t.ms();
  Bounds sbox = bounds_of(samples);
  TopBuilder builder = top_override ? top_override : top_builder(req);
  t.reset();
  // A top leaf priced by the expansion term stands for N / M primitives per sample.
  CostModel top_cm = cm;
  top_cm.params.leaf.scale = double(rep.primitives) / double(std::max<size_t>(samples.size(), 1));
  KdTree top = builder(samples, sbox, top_cm, depth);
  rep.ms_top = t.ms();
  // On the samples themselves (a neural top arrives without primitive references).
  rep.top_cost_samples = tree_cost(populate_points(top, samples), cm, samples.size()).normalised;
  rep.top_nodes = top.nodes.size();
  rep.top_leaves = top.leaf_count();
  rep.top_depth = top.depth();
  if (req.check > 0) top = check_top(std::move(top), scene, points, world, req, cm, expand, rep);

  // Populate with every primitive (the root box grows to the full scene), then expand.
  t.reset();
  std::vector<Bounds> top_tight;  // nn: each top leaf's point bounds, for the report (split_at_top)
  PointRecords records;           // nn, fast expansion: the points in leaf order, from the same scatter
  const bool fast_nn = req.task == Task::kNn && req.expand && expand.search == SplitSearch::kFast;
  KdTree populated = req.task == Task::kNn ? populate_points(top, points, &top_tight, fast_nn ? &records : nullptr)
                                           : populate_triangles(top, scene.mesh);
  rep.ms_populate = t.ms();
  rep.top_cost_all = tree_cost(populated, cm, rep.primitives).normalised;
  rep.kept_top_nodes = populated.nodes.size();
  t.reset();
  KdTree tree = !req.expand             ? populated
                : req.task == Task::kNn ? expand_leaves_points(populated, points, cm, expand, &records)
                                        : expand_leaves_triangles(populated, scene.mesh, cm, expand);
  rep.ms_expand = t.ms();
  rep.top = std::move(populated);
  finish_report(rep, std::move(tree), cm, &costs);
  if (req.expand)
    rep.final_split = split_at_top(rep.tree, rep.top, cm, &costs, req.task == Task::kNn ? &points : nullptr,
                                   req.task == Task::kNn ? &top_tight : nullptr,
                                   req.task == Task::kRt && req.leaf_tight ? &scene.mesh : nullptr);
  return rep;
}
}  // namespace

BuildReport run_build(const Scene& scene, const BuildRequest& req, const TopBuilder& top_override) {
  Timer t;
  std::vector<Vec3> points;
  if (req.task == Task::kNn) points = nn_primitives(scene, req);
  return build_impl(&scene, points, t.ms(), req, top_override, scene.path);
}

BuildReport run_build_points(const std::vector<Vec3>& points, const BuildRequest& req, const TopBuilder& top_override,
                             const std::string& source) {
  if (req.task != Task::kNn) throw InvalidArgument("build: a point set builds nearest-neighbour (nn) trees only");
  validate_points(points, source);
  return build_impl(nullptr, points, 0.0, req, top_override, source);
}

}  // namespace nkd
