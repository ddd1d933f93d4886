// SPDX-License-Identifier: MIT
// The one flat k-d tree layout every builder writes (greedy, binned, oracle, neural, hybrid), so
// traversal compares like with like. Nodes are in pre-order: the left child of an inner node is
// the next node, the right child is stored. Leaves own a range of `prim_indices`.
// A point p goes left of a split (axis, pos) iff p[axis] < pos; a point on the plane goes right.
// A triangle goes left iff its (node-clipped) min < pos and right iff its max > pos, or it lies in
// the plane: a triangle straddling the plane is in both children.
#pragma once
#include <cstdint>
#include <string>
#include <vector>

#include "nkd/core/bbox.h"

namespace nkd {

/// 16-byte node. Inner: split plane and children. Leaf: a range of prim_indices.
struct KdNode {
  static constexpr uint32_t kLeaf = 3;
  float split = 0.0f;     ///< inner: plane position on `axis`, world space
  uint32_t axis = kLeaf;  ///< 0, 1, 2 for inner nodes, kLeaf for leaves
  uint32_t a = 0;         ///< inner: right child index; leaf: first index into prim_indices
  uint32_t b = 0;         ///< leaf: primitive count; inner: unused (0)

  bool is_leaf() const { return axis == kLeaf; }
  uint32_t right() const { return a; }
  uint32_t first() const { return a; }
  uint32_t count() const { return b; }
};
static_assert(sizeof(KdNode) == 16, "KdNode is 16 bytes");

/// What the primitives of a tree are.
enum class PrimKind : uint32_t { kPoints = 0, kTriangles = 1 };

/// A k-d tree over `bounds` (the root box). Empty input gives one empty leaf.
struct KdTree {
  Bounds bounds;
  PrimKind kind = PrimKind::kPoints;
  std::vector<KdNode> nodes;
  std::vector<uint32_t> prim_indices;

  size_t leaf_count() const;
  /// Depth of the deepest leaf (a single leaf is depth 0).
  int depth() const;
  /// Bounds of every node, derived from the root box and the splits (Eqs. 1-2).
  std::vector<Bounds> node_bounds() const;
  /// Depth of every node.
  std::vector<int> node_depths() const;
};

/// The primitives below a node: the range [begin, end) of prim_indices its leaves cover.
struct PrimRange {
  uint32_t begin = 0, end = 0;
  uint32_t size() const { return end - begin; }
};
/// Every node's range, for a tree whose non-empty leaves' ranges follow one another in pre-order
/// (every builder's and populate's layout). Empty leaves may hold any first index and are skipped.
/// Throws InvalidArgument where two non-empty siblings' ranges are not adjacent (a tree read from
/// elsewhere, or triangles listed out of order), rather than give a node another node's primitives.
std::vector<PrimRange> node_prim_ranges(const KdTree& tree);

/// Structural checks: pre-order layout, children in range, leaf ranges inside prim_indices,
/// finite splits inside their node boxes. Returns an empty string when valid, else the first problem.
std::string check_structure(const KdTree& tree);

/// What a tree was built over, recorded in .nkdt files so a tree is never used with other
/// primitives: their count, bounds and a 64-bit hash of their coordinates (points) or of the
/// vertex coordinates and indices (triangles). count = hash = 0: not recorded.
struct PrimFingerprint {
  uint64_t count = 0;
  float lo[3] = {0, 0, 0}, hi[3] = {0, 0, 0};
  uint64_t hash = 0;
  bool recorded() const { return count != 0 || hash != 0; }
  bool operator==(const PrimFingerprint& o) const;
  std::string describe() const;  ///< "N primitives in [lo, hi], hash H"
};
PrimFingerprint fingerprint_points(const std::vector<Vec3>& points);
struct Mesh;
PrimFingerprint fingerprint_mesh(const Mesh& mesh);

/// Checks a point tree against the point set it claims: every index exactly once (leaves
/// disjoint and complete) and n points. Returns the first problem, or an empty string.
std::string check_point_indices(const KdTree& tree, size_t n);

/// A single leaf holding primitives 0..n-1.
KdTree single_leaf_tree(const Bounds& bounds, PrimKind kind, size_t n);

}  // namespace nkd
