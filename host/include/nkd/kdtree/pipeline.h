// SPDX-License-Identifier: MIT
// The hybrid build of the paper end to end, for any top-tree builder: samples -> top tree of depth
// d on the samples -> populated with every primitive (§4.4) -> each leaf expanded by the greedy
// builder (§4.5), with the cost and the time of every part. The baseline ("full") is the greedy
// builder on all primitives.
#pragma once
#include <cstdint>
#include <functional>
#include <string>
#include <vector>

#include "nkd/io/gltf.h"
#include "nkd/kdtree/build_greedy.h"

namespace nkd {

enum class Task { kNn, kRt };
Task parse_task(const std::string& s);
const char* to_string(Task t);

/// The builders of a tree. kGreedy, kBinned, kOracle and kNeural build a top tree on samples that
/// the greedy builder expands; kFull is the greedy builder on every primitive; kEmbree (rays only) is
/// Embree's own build of the whole scene.
enum class Builder { kGreedy, kBinned, kOracle, kFull, kNeural, kEmbree };
const char* to_string(Builder b);
/// The builder named `s` among `allowed` (every builder when empty); InvalidArgument naming the
/// accepted ones otherwise.
Builder parse_builder(const std::string& s, const std::vector<Builder>& allowed = {});
/// The names of `allowed`, as "neural, greedy, binned or full".
std::string builder_names(const std::vector<Builder>& allowed);

/// The default cost of a task: VVH (r = 1e-4) for nearest neighbours, SAH for ray tracing.
CostParams default_cost(Task t);

/// Builds a top tree from samples in their own box. Signature shared by every top-tree builder
/// (greedy, binned, oracle, neural), so the pipeline treats them alike.
using TopBuilder =
    std::function<KdTree(const std::vector<Vec3>& samples, const Bounds& box, const CostModel& cm, int depth)>;

enum class CheckPricing { kSample, kExpansion };
const char* to_string(CheckPricing p);
/// InvalidArgument naming the accepted names for any other.
CheckPricing parse_check_pricing(const std::string& s);

struct BuildRequest {
  Task task = Task::kNn;
  Builder builder = Builder::kGreedy;  ///< kNeural needs a TopBuilder (run_build's top_override)
  int depth = -1;                      ///< top-tree depth; -1: task default (nn 5, rt 6; oracle 4)
  size_t samples = 2048;               ///< M
  uint64_t seed = 1;
  size_t nn_points = 1000000;  ///< nn task: area-weighted surface samples that are the primitives
  int bins = 32;               ///< binned top builder
  int oracle_bins = 16;
  bool complete = false;  ///< force complete top trees
  /// How the greedy builder expands the top's leaves (and builds "full"): kFast by default for
  /// points; triangles use the exact events unless kBinned is asked for.
  SplitSearch expansion = SplitSearch::kFast;
  /// nn task: nodes of at most this many points are leaves (bucket scan); rt leaves are split to 1.
  uint32_t bucket = kDefaultBucket;
  BuildProfile* profile = nullptr;  ///< fast expansion: per-level time (build_greedy.h)
  bool fingerprint = false;         ///< fill BuildReport::fingerprint (for a .nkdt file)
  bool expand = true;               ///< false: stop after populating the top tree (studies)
  /// rt: give each top leaf of final_split its tight box, a clip of its triangles to the cell
  /// (a pass over every reference, after the timed build; nn leaves get theirs free from populate).
  /// For the leaf-term fit's data (nkd build --json sets it); off, `tight` stays empty.
  bool leaf_tight = false;
  /// > 0 (nn only): check the top tree on this many of the primitives and prune it where its
  /// splits cost more, expanded, than the greedy builder's subtree from the same node (check.h).
  size_t check = 0;
  /// How the check prices its subsample's greedy trees (check.h): kExpansion (nn's default) as the
  /// full set's would be (split as full-size nodes, leaves at their fitted expansion cost);
  /// kSample as they stand (ci n per leaf; its estimate is biased low by 0.08 on hard cases).
  /// docs/results/check_density.md measures the two for nn, rt_check.md for rt, where kSample
  /// is better and make_request's default.
  CheckPricing check_pricing = CheckPricing::kExpansion;
  CostParams cost;  ///< set from the task by make_request
};

struct BuildReport {
  BuildRequest request;
  size_t primitives = 0;
  double top_cost_samples = 0;  ///< normalised cost of the top tree on the M samples
  double top_cost_all = 0;  ///< normalised cost of the top tree kept (after the check) populated with all primitives
  double final_cost = 0;    ///< normalised cost of the expanded tree
  double final_cost_abs = 0;
  size_t references = 0;
  size_t top_nodes = 0, top_leaves = 0, nodes = 0, leaves = 0;  ///< top_*: the top tree as built, before the check
  size_t kept_top_nodes = 0;  ///< nodes of the top tree kept (fewer where the check pruned it)
  int top_depth = 0, depth = 0;
  /// With request.check, normalised costs on the verification subset, expanded: of the top as
  /// built, of the pruned top that is kept, of the greedy builder alone (the root pruned); the
  /// number of inner nodes pruned into leaves, and whether that was the root (the greedy tree).
  double check_cost_top = 0, check_cost = 0, check_cost_greedy = 0;
  size_t check_pruned = 0;
  bool check_replaced = false;
  /// The final cost split where the top ends (cost.h; absolute, divide by ci N to normalise),
  /// for hybrid builds that expand.
  TopCostSplit final_split;
  PrimFingerprint fingerprint;  ///< with request.fingerprint: what the tree is built over
  double ms_primitives = 0, ms_samples = 0, ms_top = 0, ms_check = 0, ms_populate = 0, ms_expand = 0;
  double ms_build() const { return ms_top + ms_check + ms_populate + ms_expand; }  ///< excluding sampling
  KdTree tree;
  KdTree top;
};

BuildRequest make_request(Task task, Builder builder);

/// Top builder by name (greedy, binned, oracle). Throws InvalidArgument for an unknown name.
TopBuilder top_builder(const BuildRequest& req);

/// Runs the pipeline on a loaded scene. `top` overrides the named builder when set.
BuildReport run_build(const Scene& scene, const BuildRequest& req, const TopBuilder& top = nullptr);
/// The nn pipeline over a given point set instead of scene samples (nkd query --points). The
/// points are validated (validate_points, validate_point_extent); errors name `source`.
BuildReport run_build_points(const std::vector<Vec3>& points, const BuildRequest& req,
                             const TopBuilder& top_override = {}, const std::string& source = "<points>");

/// Primitives of the nn task: the scene's area-weighted surface samples (deterministic in seed).
std::vector<Vec3> nn_primitives(const Scene& scene, const BuildRequest& req);
/// The M samples a top builder sees.
std::vector<Vec3> top_samples(const Scene& scene, const std::vector<Vec3>& nn_prims, const BuildRequest& req);
/// The rt task's M samples: a triangle uniformly, then a point on it (§6.1); what top_samples
/// gives for rt, shared with the BVH pipeline.
std::vector<Vec3> rt_top_samples(const Mesh& mesh, size_t samples, uint64_t seed);

}  // namespace nkd
