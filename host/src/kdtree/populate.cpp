// SPDX-License-Identifier: MIT
#include "nkd/kdtree/populate.h"

#include <algorithm>

#include "nkd/core/parallel.h"
#include "nkd/geometry/clip.h"

namespace nkd {
namespace {

// Rewrites leaf ranges from per-leaf lists, in node order.
KdTree with_leaf_lists(const KdTree& tree, const std::vector<std::vector<uint32_t>>& lists) {
  KdTree out = tree;
  out.prim_indices.clear();
  for (size_t i = 0; i < out.nodes.size(); ++i) {
    if (!out.nodes[i].is_leaf()) continue;
    out.nodes[i].a = uint32_t(out.prim_indices.size());
    out.nodes[i].b = uint32_t(lists[i].size());
    out.prim_indices.insert(out.prim_indices.end(), lists[i].begin(), lists[i].end());
  }
  return out;
}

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

KdTree populate_points(const KdTree& tree, const std::vector<Vec3>& points, std::vector<Bounds>* leaf_tight) {
  // A stable counting sort by leaf, in fixed chunks: per-chunk counts, then each chunk scatters
  // from its own offsets, so every leaf lists its points ascending whatever the thread count.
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
  std::vector<uint32_t> leaf_of(n);
  std::vector<std::vector<uint32_t>> count(chunks, std::vector<uint32_t>(nodes, 0));
  std::vector<std::vector<Bounds>> tight(leaf_tight ? chunks : 0);
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c) {
      const size_t b = n * c / chunks, e = n * (c + 1) / chunks;
      locate_range(steps, depth, points.data(), b, e, leaf_of.data());
      for (size_t i = b; i < e; ++i) ++count[c][leaf_of[i]];
      if (leaf_tight) {
        tight[c].assign(nodes, Bounds());
        for (size_t i = b; i < e; ++i) tight[c][leaf_of[i]].grow(points[i]);
      }
    }
  });
  if (leaf_tight) {
    leaf_tight->assign(nodes, Bounds());
    for (const auto& t : tight)
      for (size_t i = 0; i < nodes; ++i) (*leaf_tight)[i].grow(t[i]);
  }
  KdTree out = tree;
  out.prim_indices.resize(n);
  uint32_t at = 0;
  for (size_t i = 0; i < nodes; ++i) {
    if (!out.nodes[i].is_leaf()) continue;
    out.nodes[i].a = at;
    for (size_t c = 0; c < chunks; ++c) {
      const uint32_t k = count[c][i];
      count[c][i] = at;  // the chunk's first slot in this leaf
      at += k;
    }
    out.nodes[i].b = at - out.nodes[i].a;
  }
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c)
      for (size_t i = n * c / chunks, e = n * (c + 1) / chunks; i < e; ++i)
        out.prim_indices[count[c][leaf_of[i]]++] = uint32_t(i);
  });
  // Points outside the original root box (a top tree built on samples) widen it.
  out.bounds.grow(bounds_of(points));
  return out;
}

KdTree populate_triangles(const KdTree& tree, const Mesh& mesh) {
  KdTree grown = tree;
  grown.bounds.grow(mesh.bounds());
  auto boxes = grown.node_bounds();
  std::vector<std::vector<uint32_t>> lists(tree.nodes.size());
  // Walk each triangle down with its bounds clipped to each node it reaches (exact: a convex
  // polygon inside the node meets the half-space p[axis] < s iff its clipped min < s).
  std::vector<std::vector<std::pair<uint32_t, uint32_t>>> hits{size_t(thread_count())};
  size_t nt = mesh.triangle_count();
  size_t chunks = std::min<size_t>(hits.size(), std::max<size_t>(1, nt / 4096));
  parallel_for(chunks, 1, [&](size_t c0, size_t c1) {
    for (size_t c = c0; c < c1; ++c) {
      std::vector<uint32_t> stack;
      for (size_t t = nt * c / chunks; t < nt * (c + 1) / chunks; ++t) {
        Vec3 a = mesh.vertex(t, 0), b = mesh.vertex(t, 1), d = mesh.vertex(t, 2);
        stack.assign(1, 0);
        while (!stack.empty()) {
          uint32_t i = stack.back();
          stack.pop_back();
          const KdNode& n = grown.nodes[i];
          if (n.is_leaf()) {
            hits[c].emplace_back(i, uint32_t(t));
            continue;
          }
          Bounds cb = clip_triangle_bounds(a, b, d, boxes[i]);
          if (cb.is_empty()) continue;
          float lo = cb.lo[int(n.axis)], hi = cb.hi[int(n.axis)];
          bool left = lo < n.split;
          bool right = hi > n.split || (lo == n.split && hi == n.split);
          if (right) stack.push_back(n.right());
          if (left) stack.push_back(i + 1);
        }
      }
    }
  });
  for (auto& h : hits)
    for (auto [leaf, t] : h) lists[leaf].push_back(t);
  for (auto& l : lists) std::sort(l.begin(), l.end());
  KdTree out = with_leaf_lists(grown, lists);
  out.kind = PrimKind::kTriangles;
  return out;
}

}  // namespace nkd
