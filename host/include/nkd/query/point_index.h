// SPDX-License-Identifier: MIT
// Nearest-neighbour queries over a point k-d tree in the shared layout (kdtree.h): point location,
// k nearest neighbours (k <= 64, backtracking with incremental box distances, Arya & Mount) and
// radius search. The same traversal serves every tree (greedy, hybrid), so timings compare trees,
// not code.
//
// Distances are squared Euclidean, computed in float as ((dx*dx + dy*dy) + dz*dz), the order FLANN's
// L2 uses. Results are ordered by (distance, point index): ties go to the lower index, so answers
// are deterministic and independent of the tree. Radius search is the closed ball: d^2 <= r^2.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/core/bbox.h"
#include "nkd/core/buffer.h"
#include "nkd/kdtree/kdtree.h"

namespace nkd {

struct Neighbor {
  float dist2 = 0;
  uint32_t index = 0;
  bool operator<(const Neighbor& o) const { return dist2 < o.dist2 || (dist2 == o.dist2 && index < o.index); }
  bool operator==(const Neighbor& o) const { return dist2 == o.dist2 && index == o.index; }
};

constexpr int kMaxK = 64;

/// Order in which a batch is searched (answers never depend on it). kSpatial: batches of 4096
/// queries or more in the Morton order of the queries (sorted inside the call), faster for
/// incoherent queries (docs/results/bench_nn.md); kInput: as given, for callers whose
/// queries are coherent already (or who sort them themselves).
enum class QueryOrder { kSpatial, kInput };
QueryOrder parse_query_order(const std::string& s);
const char* to_string(QueryOrder o);

class PointIndex {
 public:
  /// Keeps a copy of the points in leaf order for locality. Throws InvalidArgument when the tree is
  /// not a point tree over exactly these points (each index < points.size()).
  PointIndex(const KdTree& tree, const std::vector<Vec3>& points);
  /// The same, taking the tree over instead of copying it.
  PointIndex(KdTree&& tree, const std::vector<Vec3>& points);

  /// Population of the leaf holding q (points on a plane belong to the right side).
  uint32_t locate(const Vec3& q) const;
  /// The min(k, N) nearest points, ascending by (dist2, index); returns how many. 1 <= k <= 64.
  size_t knn(const Vec3& q, int k, Neighbor* out) const;
  /// Number of points with dist2 <= r^2.
  size_t radius_count(const Vec3& q, float r) const;
  /// Those points, ascending by (dist2, index).
  void radius_search(const Vec3& q, float r, std::vector<Neighbor>& out) const;

  // Batches, threaded over queries (NKD_THREADS); results in query order. By default batches of
  // 4096 queries or more are searched in spatial (Morton) order (QueryOrder); the answers do not
  // depend on the order.
  std::vector<uint32_t> locate_batch(const std::vector<Vec3>& qs, QueryOrder order = QueryOrder::kSpatial) const;
  /// Row-major qs.size() x k; rows with fewer than k points (N < k) are padded with index
  /// UINT32_MAX and dist2 +inf.
  void knn_batch(const std::vector<Vec3>& qs, int k, std::vector<uint32_t>& index, std::vector<float>& dist2,
                 QueryOrder order = QueryOrder::kSpatial) const;
  std::vector<uint32_t> radius_count_batch(const std::vector<Vec3>& qs, float r,
                                           QueryOrder order = QueryOrder::kSpatial) const;

  size_t size() const { return pts_.size(); }
  /// The points in their original order (point i at i): what the index was built over.
  std::vector<Vec3> points() const;
  const KdTree& tree() const { return tree_; }

 private:
  template <class Bound, class Leaf>
  void traverse(const Vec3& q, Bound&& bound, Leaf&& leaf) const;
  template <class Visit>
  void radius_visit(const Vec3& q, float r2, Visit&& visit) const;

  static constexpr uint32_t kBucket = 16;  // search-tree leaves hold up to this many points (measured 6-24)
  KdTree tree_;                            // leaf ranges index pts_ and tree_.prim_indices directly
  std::vector<KdNode> search_;             // tree_ with small subtrees collapsed into leaves (knn, radius)
  RawBuffer<Vec3> pts_;                    // points in leaf order: point tree_.prim_indices[i] at i
};

/// The queries' indices in Morton order of their position in `box` (10 bits per axis; ties by
/// index): the order the batch searches use, for giving another library the same order. At most
/// 2^32 - 1 queries (InvalidArgument beyond).
std::vector<uint32_t> spatial_order(const std::vector<Vec3>& qs, const Bounds& box);

/// Brute-force references (tests, checks): same distance formula and ordering.
size_t brute_force_knn(const std::vector<Vec3>& points, const Vec3& q, int k, Neighbor* out);
size_t brute_force_radius_count(const std::vector<Vec3>& points, const Vec3& q, float r);

/// Squared distance in the documented float order.
inline float distance2(const Vec3& a, const Vec3& b) {
  float dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
  return dx * dx + dy * dy + dz * dz;
}

}  // namespace nkd
