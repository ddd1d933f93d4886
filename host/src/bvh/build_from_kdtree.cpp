// SPDX-License-Identifier: MIT
#include "nkd/bvh/build_from_kdtree.h"

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/core/timer.h"
#include "nkd/geometry/clip.h"
#include "nkd/kdtree/populate.h"

namespace nkd {
namespace {

struct Assembler {
  const KdTree& kd;
  const std::vector<Bvh>& leaf_bvh;  // [kd node] built for non-empty leaves
  const std::vector<size_t>& refs;   // [kd node] references in the subtree
  Bvh& out;

  // The k-d node that stands for subtree i once cells without triangles are dropped.
  uint32_t resolve(uint32_t i) const {
    while (!kd.nodes[i].is_leaf()) {
      uint32_t l = i + 1, r = kd.nodes[i].right();
      if (refs[l] == 0)
        i = r;
      else if (refs[r] == 0)
        i = l;
      else
        break;
    }
    return i;
  }

  // Splices the subtree at kd node i (refs[i] > 0); returns its reference and tight box. Two k-d
  // levels go into one 4-wide node (bvh.h): the halves of the split, each split once more or kept.
  std::pair<BvhRef, Bounds> convert(uint32_t i) {
    i = resolve(i);
    const KdNode& n = kd.nodes[i];
    if (n.is_leaf()) return splice(leaf_bvh[i]);
    uint32_t index = uint32_t(out.nodes.size());
    out.nodes.emplace_back();
    ++out.kd_nodes;
    std::pair<BvhRef, Bounds> slot[4];
    uint8_t axes[3] = {uint8_t(n.axis), BvhNode::kNoAxis, BvhNode::kNoAxis};
    uint32_t halves[2] = {resolve(i + 1), resolve(n.right())};
    for (int h = 0; h < 2; ++h) {
      const KdNode& m = kd.nodes[halves[h]];
      if (m.is_leaf()) {
        slot[2 * h] = convert(halves[h]);
      } else {
        axes[1 + h] = uint8_t(m.axis);
        slot[2 * h] = convert(halves[h] + 1);
        slot[2 * h + 1] = convert(m.right());
      }
    }
    BvhNode& node = out.nodes[index];  // after the recursion, which grows out.nodes
    node.kind = BvhNode::kKd;
    for (int a = 0; a < 3; ++a) node.kd_axis[a] = axes[a];
    Bounds b;
    for (int c = 0; c < 4; ++c) {
      if (slot[c].first.is_empty()) continue;
      node.set(c, slot[c].second, slot[c].first);
      b.grow(slot[c].second);  // the refit: tight union of the children
    }
    return {{index, 0}, b};
  }

  std::pair<BvhRef, Bounds> splice(const Bvh& f) {
    uint32_t node_base = uint32_t(out.nodes.size()), prim_base = uint32_t(out.prim_indices.size());
    out.prim_indices.insert(out.prim_indices.end(), f.prim_indices.begin(), f.prim_indices.end());
    auto shift = [&](BvhRef r) {
      return r.is_leaf() ? BvhRef{r.index + prim_base, r.count} : BvhRef{r.index + node_base, 0};
    };
    for (const BvhNode& src : f.nodes) {
      BvhNode n = src;
      for (int c = 0; c < BvhNode::kWidth; ++c)
        if (!src.empty(c)) n.set(c, src.box(c), shift(src.ref(c)));
      out.nodes.push_back(n);
    }
    return {shift(f.root), f.bounds};
  }
};

}  // namespace

Bvh bvh_from_kdtree(const KdTree& top, const Mesh& mesh, const BvhBuildOptions& o, HybridBvhReport* report) {
  if (mesh.triangle_count() == 0) throw InvalidArgument("bvh_from_kdtree: the mesh has no triangles");
  HybridBvhReport rep;
  rep.triangles = mesh.triangle_count();
  Timer t;
  // Distribution (the same rule as the k-d population), then each reference clipped to its cell.
  KdTree pop = populate_triangles(top, mesh);
  std::vector<Bounds> cells = pop.node_bounds();
  std::vector<uint32_t> leaves;
  for (uint32_t i = 0; i < pop.nodes.size(); ++i)
    if (pop.nodes[i].is_leaf()) leaves.push_back(i);
  std::vector<std::vector<BuildPrim>> prims(pop.nodes.size());
  parallel_for_dynamic(leaves.size(), 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      uint32_t i = leaves[k];
      const KdNode& n = pop.nodes[i];
      auto& list = prims[i];
      list.reserve(n.count());
      for (uint32_t j = 0; j < n.count(); ++j) {
        uint32_t tri = pop.prim_indices[n.first() + j];
        Bounds c = clip_triangle_bounds(mesh.vertex(tri, 0), mesh.vertex(tri, 1), mesh.vertex(tri, 2), cells[i]);
        if (!c.is_empty()) list.push_back({c, tri});
      }
    }
  });
  rep.ms_distribute = t.ms();
  rep.top_leaves = leaves.size();
  for (uint32_t i : leaves) rep.references += prims[i].size();

  // Per-leaf builds, independent and in parallel: threads take the next leaf as they free up.
  // (One leaf at a time measured the same: Embree's builder already uses every thread.)
  t.reset();
  std::vector<Bvh> leaf_bvh(pop.nodes.size());
  parallel_for_dynamic(leaves.size(), 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      uint32_t i = leaves[k];
      if (prims[i].empty()) continue;
      leaf_bvh[i] = build_bvh_embree(mesh, prims[i], o);
      std::vector<BuildPrim>().swap(prims[i]);
    }
  });
  rep.ms_leaves = t.ms();

  // Refit and splice, pre-order.
  t.reset();
  std::vector<size_t> refs(pop.nodes.size(), 0);
  for (size_t k = leaves.size(); k-- > 0;) {
    uint32_t i = leaves[k];
    refs[i] = leaf_bvh[i].prim_indices.size();
    rep.empty_leaves += refs[i] == 0;
  }
  for (uint32_t i = uint32_t(pop.nodes.size()); i-- > 0;)
    if (!pop.nodes[i].is_leaf()) refs[i] = refs[i + 1] + refs[pop.nodes[i].right()];
  Bvh out;
  Assembler a{pop, leaf_bvh, refs, out};
  auto root = a.convert(0);
  out.root = root.first;
  out.bounds = root.second;
  rep.ms_assemble = t.ms();
  rep.leaf_references = out.prim_indices.size();
  if (report) *report = rep;
  return out;
}

}  // namespace nkd
