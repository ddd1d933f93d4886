// SPDX-License-Identifier: MIT
// The one flat BVH layout every ray-tracing builder writes (Embree's builders over the whole scene,
// and the hybrid: a k-d top tree converted to BVH nodes with Embree-built leaves), so traversal
// compares like with like. 4-wide nodes that hold their children's boxes, parents before
// children, leaves as ranges of triangle ids.
#pragma once
#include <cstdint>
#include <limits>
#include <string>
#include <vector>

#include "nkd/core/bbox.h"

namespace nkd {

/// A reference to a child: an inner node, a leaf range of prim_indices, or an empty slot.
struct BvhRef {
  static constexpr uint32_t kEmpty = 0xffffffffu;
  uint32_t index = kEmpty;  ///< inner: node index; leaf: first entry in prim_indices
  uint32_t count = 0;       ///< 0: inner node (or empty slot); > 0: leaf holding `count` triangle ids
  bool is_leaf() const { return count > 0; }
  bool is_empty() const { return count == 0 && index == kEmpty; }
};

/// 4-wide node, 128 bytes (two cache lines): the children's boxes as structure of arrays per
/// axis (one SSE load each), their references, and how the children relate. An empty slot has
/// an all +inf box (no ray enters it) and an empty reference.
/// kind kBvh: an ordinary BVH node, children visited by entry distance. kind kKd: two levels of
/// the converted k-d top: slots 0-1 are the cells left of the split on kd_axis[0], slots 2-3 the
/// cells right of it, each pair split again on kd_axis[1] / kd_axis[2] (or, when that half is not
/// split, the half itself in the pair's first slot and kd_axis 3). The cells do not overlap, so a
/// ray visiting them by entry distance (as every node) meets them in their order along it, and a
/// hit in a near cell culls the far ones.
struct alignas(64) BvhNode {
  static constexpr int kWidth = 4;
  static constexpr uint8_t kBvh = 0, kKd = 1, kNoAxis = 3;
  float lo_x[4], hi_x[4], lo_y[4], hi_y[4], lo_z[4], hi_z[4];
  uint32_t child[4];  ///< BvhRef::index of each slot
  uint16_t count[4];  ///< BvhRef::count of each slot (leaves hold at most 65535 ids)
  uint8_t kind = kBvh;
  uint8_t kd_axis[3] = {kNoAxis, kNoAxis, kNoAxis};
  uint32_t pad_ = 0;

  BvhNode() {
    for (int i = 0; i < kWidth; ++i) clear(i);
  }
  BvhRef ref(int i) const { return {child[i], count[i]}; }
  bool empty(int i) const { return ref(i).is_empty(); }
  Bounds box(int i) const {
    Bounds b;
    b.lo = Vec3(lo_x[i], lo_y[i], lo_z[i]);
    b.hi = Vec3(hi_x[i], hi_y[i], hi_z[i]);
    return b;
  }
  void set(int i, const Bounds& b, BvhRef r) {
    lo_x[i] = b.lo.x, lo_y[i] = b.lo.y, lo_z[i] = b.lo.z;
    hi_x[i] = b.hi.x, hi_y[i] = b.hi.y, hi_z[i] = b.hi.z;
    child[i] = r.index;
    count[i] = uint16_t(r.count);
  }
  void clear(int i) {
    lo_x[i] = lo_y[i] = lo_z[i] = hi_x[i] = hi_y[i] = hi_z[i] = std::numeric_limits<float>::infinity();
    child[i] = BvhRef::kEmpty;
    count[i] = 0;
  }
};
static_assert(sizeof(BvhNode) == 128, "BvhNode is two cache lines");

/// A BVH over a mesh's triangles. The root is a reference too, so a one-leaf tree needs no node.
struct Bvh {
  Bounds bounds;  ///< root box (tight)
  BvhRef root;
  std::vector<BvhNode> nodes;
  std::vector<uint32_t> prim_indices;  ///< triangle ids, referenced by leaves
  uint32_t kd_nodes = 0;               ///< nodes of kind kKd (the converted k-d top)

  size_t leaf_count() const;
  int depth() const;  ///< of the deepest leaf; a one-leaf tree is 0
};

/// SAH cost of a BVH (Eq. 4 in the BVH form): sum over inner nodes of ct SA(n) / SA(root) plus
/// over leaves ci SA(leaf) / SA(root) times its reference count, normalised like the k-d cost by
/// the cost of one leaf holding every triangle (ci N).
struct BvhCost {
  double cost = 0;
  double normalised = 0;
  size_t references = 0;
};
BvhCost bvh_cost(const Bvh& bvh, size_t triangles, double ct = 1.2, double ci = 1.0);

/// Structural checks: every node reached once from a parent with a smaller index, leaf ranges
/// inside prim_indices, ids below `triangles`, child boxes finite and inside their parent's box,
/// k-d nodes' slots consistent with their axes. Empty string if valid.
std::string check_structure(const Bvh& bvh, size_t triangles);

}  // namespace nkd
