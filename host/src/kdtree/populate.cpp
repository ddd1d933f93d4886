// SPDX-License-Identifier: MIT
#include "nkd/kdtree/populate.h"

#include <algorithm>

#include "nkd/core/buffer.h"
#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/clip.h"

namespace nkd {
namespace {

// The child a descent step takes, as a select by mask (which compilers keep as such): the side of
// a point is random to the branch predictor, and a mispredicted branch per level cost more than
// the whole step.
inline uint32_t pick_child(bool left, uint32_t l, uint32_t r) { return r ^ ((l ^ r) & (0u - uint32_t(left))); }
}  // namespace

uint32_t locate_leaf(const KdTree& tree, const Vec3& p) {
  // The coordinate as a load (glm's operator[] is a switch on the axis, a branch per level).
  static_assert(sizeof(Vec3) == 3 * sizeof(float), "Vec3 is three packed floats");
  const float* c = &p.x;
  const KdNode* nodes = tree.nodes.data();
  uint32_t i = 0;
  while (!nodes[i].is_leaf()) i = pick_child(c[nodes[i].axis] < nodes[i].split, i + 1, nodes[i].right());
  return i;
}

namespace {
// Steps of the descent as selects: per node its axis (0 for a leaf), plane (+inf for a leaf, so
// every point goes "left") and both children (a leaf's are itself), so a point that reached its
// leaf stays there and every point of a group takes the same number of steps.
struct Step {
  float split;
  uint32_t axis, left, right;
};

// leaf_of[i] for points [b, e): groups of kLanes points descend in lockstep, each level one
// independent select per lane, so the loads of the lanes overlap instead of forming one chain of
// dependent loads per point.
void locate_range(const std::vector<Step>& steps, int depth, const Vec3* pts, size_t b, size_t e, uint32_t* leaf_of) {
  constexpr size_t kLanes = 8;
  const Step* st = steps.data();
  auto step = [&](uint32_t at, const Vec3& p) {
    const Step& s = st[at];
    return pick_child((&p.x)[s.axis] < s.split, s.left, s.right);
  };
  size_t i = b;
  for (; i + kLanes <= e; i += kLanes) {
    uint32_t at[kLanes] = {};
    for (int d = 0; d < depth; ++d)
      for (size_t k = 0; k < kLanes; ++k) at[k] = step(at[k], pts[i + k]);
    for (size_t k = 0; k < kLanes; ++k) leaf_of[i + k] = at[k];
  }
  for (; i < e; ++i) {
    uint32_t at = 0;
    for (int d = 0; d < depth; ++d) at = step(at, pts[i]);
    leaf_of[i] = at;
  }
}
}  // namespace

KdTree populate_points(const KdTree& tree, const std::vector<Vec3>& points, std::vector<Bounds>* leaf_tight,
                       PointRecords* records) {
  // A stable counting sort by leaf in fixed chunks (stable_scatter), so every leaf lists its
  // points ascending whatever the thread count.
  static_assert(sizeof(Vec3) == 3 * sizeof(float), "Vec3 is three packed floats");
  const size_t n = points.size(), nodes = tree.nodes.size();
  const size_t chunks = std::max<size_t>(1, std::min<size_t>(64, n >> 15));
  std::vector<Step> steps(nodes);
  for (size_t i = 0; i < nodes; ++i) {
    const KdNode& nd = tree.nodes[i];
    steps[i] = nd.is_leaf() ? Step{INFINITY, 0, uint32_t(i), uint32_t(i)}
                            : Step{nd.split, nd.axis, uint32_t(i + 1), nd.right()};
  }
  const int depth = tree.depth();
  RawBuffer<uint32_t> leaf_of(n);  // every entry written by locate_range
  // Per chunk and node the bounds of its points: the leaves' tight bounds, and their union the
  // points' bounds (no second pass over the points for the root box).
  std::vector<std::vector<Bounds>> tight(chunks, std::vector<Bounds>(nodes));
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c) {
      const size_t b = n * c / chunks, e = n * (c + 1) / chunks;
      locate_range(steps, depth, points.data(), b, e, leaf_of.data());
      for (size_t i = b; i < e; ++i) tight[c][leaf_of[i]].grow(points[i]);
    }
  });
  std::vector<Bounds> merged(nodes);
  for (const auto& t : tight)
    for (size_t i = 0; i < nodes; ++i) merged[i].grow(t[i]);
  KdTree out = tree;
  resize_huge(out.prim_indices, n);
  if (records) *records = PointRecords(n);
  PointRecord* rec = records ? records->data() : nullptr;
  const std::vector<size_t> first = stable_scatter(
      n, nodes, chunks, [&](size_t i) { return leaf_of[i]; },
      [&](size_t i, size_t to) {
        out.prim_indices[to] = uint32_t(i);
        if (rec) rec[to] = {{points[i].x, points[i].y, points[i].z}, uint32_t(i)};
      });
  for (size_t i = 0; i < nodes; ++i)
    if (out.nodes[i].is_leaf()) out.nodes[i].a = uint32_t(first[i]), out.nodes[i].b = uint32_t(first[i + 1] - first[i]);
  // Points outside the original root box (a top tree built on samples) widen it.
  for (const Bounds& b : merged) out.bounds.grow(b);
  if (leaf_tight) *leaf_tight = std::move(merged);
  return out;
}

KdTree populate_triangles(const KdTree& tree, const Mesh& mesh) {
  KdTree grown = tree;
  grown.bounds.grow(mesh.bounds());
  const std::vector<Bounds> boxes = grown.node_bounds();
  const size_t nodes = tree.nodes.size(), nt = mesh.triangle_count();
  // Fixed chunks of triangles, each with its (leaf, triangle) pairs in triangle order.
  const size_t chunks = std::min<size_t>(64, std::max<size_t>(1, nt / 16384));
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> hits(chunks);
  parallel_for_dynamic(chunks, 1, [&](size_t c0, size_t c1) {
    std::vector<uint32_t> stack;
    for (size_t c = c0; c < c1; ++c) {
      for (size_t t = nt * c / chunks, e = nt * (c + 1) / chunks; t < e; ++t) {
        // The vertices of a triangle a few ahead: their loads are most of the walk otherwise.
        if (t + 8 < e)
          for (int k = 0; k < 3; ++k) __builtin_prefetch(&mesh.positions[mesh.triangles[t + 8][k]]);
        const Vec3 a = mesh.vertex(t, 0), b = mesh.vertex(t, 1), d = mesh.vertex(t, 2);
        // Walk the triangle down with its bounds clipped to each node it reaches (exact: a convex
        // polygon inside the node meets the half-space p[axis] < s iff its clipped min < s).
        stack.assign(1, 0);
        while (!stack.empty()) {
          const uint32_t i = stack.back();
          stack.pop_back();
          const KdNode& n = grown.nodes[i];
          if (n.is_leaf()) {
            hits[c].emplace_back(i, uint32_t(t));
            continue;
          }
          const Bounds cb = clip_triangle_bounds(a, b, d, boxes[i]);
          if (cb.is_empty()) continue;
          const float lo = cb.lo[int(n.axis)], hi = cb.hi[int(n.axis)];
          const bool left = lo < n.split;
          const bool right = hi > n.split || (lo == n.split && hi == n.split);
          if (right) stack.push_back(n.right());
          if (left) stack.push_back(i + 1);
        }
      }
    }
  });
  // A counting sort by leaf, stable: the chunks in order, so every leaf's list is in triangle order.
  KdTree out = grown;
  std::vector<size_t> at(nodes, 0);
  for (const auto& h : hits)
    for (const auto& lt : h) ++at[lt.first];
  size_t total = 0;
  for (size_t i = 0; i < nodes; ++i) {
    if (!out.nodes[i].is_leaf()) continue;
    const size_t count = at[i];
    out.nodes[i].a = uint32_t(total), out.nodes[i].b = uint32_t(count);
    at[i] = total;  // the leaf's next free slot
    total += count;
  }
  NKD_CHECK(total < (size_t(1) << 32)) << "populate_triangles: more than 2^32 references";
  out.prim_indices.resize(total);
  for (const auto& h : hits)
    for (const auto& lt : h) out.prim_indices[at[lt.first]++] = lt.second;
  out.kind = PrimKind::kTriangles;
  return out;
}

}  // namespace nkd
