// SPDX-License-Identifier: MIT
// Greedy (locally optimal) k-d tree builders with the SAH or VVH cost (paper §2, §6.3 baseline):
//  - exact for points: every point coordinate on every axis is a candidate, on both sides of the
//    point (pos = v puts the point right, pos = nextafter(v) puts it left), found by presorting once
//    and sweeping, with stable partitions keeping the order: O(N log N) per level;
//  - exact for triangles: events at the node-clipped bounds ("perfect splits", Wald & Havran),
//    sorted per node;
//  - binned (12..256 bins per axis over the node box) for both.
// Termination by cost (a split must cost less than the leaf), maximum depth and minimum leaf size.
// A top-tree mode stops at a given depth and can force complete trees. Subtrees build in parallel;
// the result never depends on the thread count.
#pragma once
#include <atomic>
#include <cstdint>
#include <vector>

#include "nkd/kdtree/cost.h"
#include "nkd/kdtree/point_record.h"

namespace nkd {

/// kExact: every candidate (presorted sweeps); kBinned: `bins` bins over the node box; kFast (points
/// only; triangles fall back to kBinned): min(`bins`, n/2) bins over the tight bounds of the node's
/// points (all three axes above 64K points, the widest one below), every axis's two empty-space
/// cuts exactly, and a strided sample of the points in nodes above 32K points. kSurface (points
/// only; triangles fall back to kExact): the surface VVH (build_svh.h) at `surface_radius`, whatever
/// the cost model's measure.
enum class SplitSearch { kExact, kBinned, kFast, kSurface };
const char* to_string(SplitSearch s);
/// "fast", "exact", "binned" or "surface"; InvalidArgument naming them for anything else.
SplitSearch parse_split_search_name(const std::string& s);

/// The bucket size of nearest-neighbour trees: a node of at most this many points is a leaf, whose
/// points a query scans (chosen by measurement, docs/results/bucket_study.md).
constexpr uint32_t kDefaultBucket = 16;

/// Where a fast build spends its time, per level (SplitSearch::kFast only): nodes, points, and
/// the summed thread time of the split search (histograms and candidates) and of the partition
/// (with the children's tight bounds). Filled when GreedyOptions::profile points at one; adding
/// to it from several builds (the per-leaf expansion) sums them.
struct BuildProfile {
  static constexpr int kLevels = 64;
  std::atomic<uint64_t> nodes[kLevels] = {}, points[kLevels] = {}, ns_search[kLevels] = {}, ns_partition[kLevels] = {};
};

struct GreedyOptions {
  SplitSearch search = SplitSearch::kExact;
  BuildProfile* profile = nullptr;  ///< kFast: per-level time and counts, when set
  int bins = 32;                    ///< binned search: bins per axis (12..256)
  int max_depth = 48;               ///< no leaf below this depth
  uint32_t min_leaf = 1;            ///< a node with at most this many primitives is a leaf
  bool cost_termination = true;     ///< leaf when no split costs less than the leaf
  bool complete = false;            ///< split every non-empty node down to max_depth (top-tree mode)
  float surface_radius = 0;         ///< kSurface: the queries' radius, world units (0: estimated from the points)
  /// Primitives each given point stands for (the top check's subsample): kFast's choice of axes by
  /// node size compares count x this, so a subsample is split as the full set would be.
  double count_scale = 1;
  bool presorted =
      true;  ///< points: presorted exact / in-place binned builders; false: the generic list builder (slow twin)
};

/// One candidate split and its cost (Eq. 4 with leaf children).
struct SplitChoice {
  int axis = -1;  ///< -1: no valid candidate
  float pos = 0;
  double cost = 0;
  uint32_t nl = 0, nr = 0;
  bool valid() const { return axis >= 0; }
};

/// Exact tree over all `points` in their bounds.
KdTree build_greedy_points(const std::vector<Vec3>& points, const CostParams& cost, const GreedyOptions& opt);

/// Subtree over points[ids[i]] inside `box`, costs resolved by `cm` (r of the whole scene).
/// prim_indices hold the ids. Used to expand the leaves of a top tree.
KdTree build_greedy_points(const std::vector<Vec3>& points, const std::vector<uint32_t>& ids, const Bounds& box,
                           const CostModel& cm, const GreedyOptions& opt);

/// Tree over all triangles of `mesh` in its bounds.
KdTree build_greedy_triangles(const Mesh& mesh, const CostParams& cost, const GreedyOptions& opt);

/// Subtree over mesh triangles `ids` clipped to `box`.
KdTree build_greedy_triangles(const Mesh& mesh, const std::vector<uint32_t>& ids, const Bounds& box,
                              const CostModel& cm, const GreedyOptions& opt);

/// Best exact split of primitives with per-axis bounds lo[a][i], hi[a][i] inside `box`
/// (points: lo = hi). `axis_mask` bit a enables axis a. The sweep every exact builder uses.
SplitChoice best_split_exact(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                             const CostModel& cm, int axis_mask = 7);

/// Best binned split, same inputs; candidates are the K-1 inner bin boundaries of each axis.
SplitChoice best_split_binned(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                              const CostModel& cm, int bins, int axis_mask = 7);

/// Counts on each side of (axis, pos) by the layout's rule (kdtree.h), by plain loops.
void count_sides(const std::vector<float>& lo, const std::vector<float>& hi, float pos, uint32_t& nl, uint32_t& nr);

/// Brute force over the exact candidate set: every lo/hi value v and nextafter(v), counted by
/// count_sides. The slow twin of best_split_exact for tests.
SplitChoice best_split_brute_force(const std::vector<float> lo[3], const std::vector<float> hi[3], const Bounds& box,
                                   const CostModel& cm, int axis_mask = 7);

/// Replaces every leaf of `top` by a greedy subtree over its primitives, built in parallel, with
/// depth limits counted from the root. `top` must already be populated (populate.h). `records`
/// (optional): the top's points as records in its reference order, as populate_points writes
/// them; the fast search builds on them (and takes them over) instead of gathering the points.
KdTree expand_leaves_points(const KdTree& top, const std::vector<Vec3>& points, const CostModel& cm,
                            const GreedyOptions& opt, PointRecords* records = nullptr);
KdTree expand_leaves_triangles(const KdTree& top, const Mesh& mesh, const CostModel& cm, const GreedyOptions& opt);

}  // namespace nkd
