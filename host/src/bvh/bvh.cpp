// SPDX-License-Identifier: MIT
#include "nkd/bvh/bvh.h"

#include <algorithm>
#include <sstream>

namespace nkd {

size_t Bvh::leaf_count() const {
  if (root.is_leaf()) return 1;
  size_t n = 0;
  for (const BvhNode& node : nodes)
    for (int c = 0; c < BvhNode::kWidth; ++c) n += node.count[c] > 0;
  return n;
}

int Bvh::depth() const {
  if (root.is_leaf() || nodes.empty()) return 0;
  // Parents come before children, so one forward pass sets every depth.
  std::vector<int> d(nodes.size(), 0);
  int deepest = 0;
  for (size_t i = 0; i < nodes.size(); ++i)
    for (int c = 0; c < BvhNode::kWidth; ++c) {
      BvhRef r = nodes[i].ref(c);
      if (r.is_leaf())
        deepest = std::max(deepest, d[i] + 1);
      else if (!r.is_empty())
        d[r.index] = d[i] + 1;
    }
  return deepest;
}

BvhCost bvh_cost(const Bvh& bvh, size_t triangles, double ct, double ci) {
  BvhCost c;
  double root_area = surface_area(bvh.bounds);
  if (bvh.root.is_leaf()) {
    c.references = bvh.root.count;
    c.cost = ci * double(bvh.root.count);
  } else {
    c.cost = ct;  // the root node itself
    for (const BvhNode& n : bvh.nodes)
      for (int k = 0; k < BvhNode::kWidth; ++k) {
        BvhRef r = n.ref(k);
        if (r.is_empty()) continue;
        double w = measure_ratio(surface_area(n.box(k)), root_area);
        if (r.is_leaf()) {
          c.cost += ci * w * r.count;
          c.references += r.count;
        } else {
          c.cost += ct * w;
        }
      }
  }
  c.normalised = triangles ? c.cost / (ci * double(triangles)) : 0.0;
  return c;
}

std::string check_structure(const Bvh& bvh, size_t triangles) {
  std::ostringstream err;
  auto bad_leaf = [&](BvhRef r) {
    if (size_t(r.index) + r.count > bvh.prim_indices.size()) return true;
    for (uint32_t k = 0; k < r.count; ++k)
      if (bvh.prim_indices[r.index + k] >= triangles) return true;
    return false;
  };
  if (bvh.root.is_leaf()) {
    if (!bvh.nodes.empty()) return "a leaf root with nodes";
    if (bad_leaf(bvh.root)) return "root leaf range out of bounds";
    return "";
  }
  if (bvh.nodes.empty() || bvh.root.index != 0) return "inner root is not node 0";
  if (!bvh.bounds.is_finite()) return "root box not finite";
  std::vector<int> seen(bvh.nodes.size(), 0);
  std::vector<Bounds> box(bvh.nodes.size());
  box[0] = bvh.bounds;
  seen[0] = 1;
  uint32_t kd = 0;
  for (size_t i = 0; i < bvh.nodes.size(); ++i) {
    const BvhNode& n = bvh.nodes[i];
    auto fail = [&](const std::string& what) {
      err << "node " << i << ": " << what;
      return err.str();
    };
    if (!seen[i]) return fail("unreachable, or reached from a later node");
    if (n.kind != BvhNode::kBvh && n.kind != BvhNode::kKd) return fail("bad kind");
    int used = 0;
    for (int c = 0; c < BvhNode::kWidth; ++c) {
      BvhRef r = n.ref(c);
      if (r.is_empty()) {
        bool inf_box = true;
        for (float v : {n.lo_x[c], n.lo_y[c], n.lo_z[c], n.hi_x[c], n.hi_y[c], n.hi_z[c]})
          inf_box = inf_box && v == std::numeric_limits<float>::infinity();
        if (!inf_box) return fail("empty slot " + std::to_string(c) + " without its +inf box");
        continue;
      }
      ++used;
      Bounds b = n.box(c);
      if (!b.is_finite() || b.is_empty() || !box[i].contains(b))
        return fail("slot " + std::to_string(c) + ": box empty, not finite or outside its parent");
      if (r.is_leaf()) {
        if (bad_leaf(r)) return fail("slot " + std::to_string(c) + ": leaf range or triangle id out of bounds");
        continue;
      }
      if (r.index <= i || r.index >= bvh.nodes.size() || seen[r.index])
        return fail("slot " + std::to_string(c) + ": child index " + std::to_string(r.index) + " invalid or shared");
      seen[r.index] = 1;
      box[r.index] = b;
    }
    if (used < 2 && !(i == 0 && used == 1)) return fail("fewer than two children");
    if (n.kind == BvhNode::kKd) {
      ++kd;
      if (n.kd_axis[0] > 2) return fail("k-d node without a split axis");
      for (int h = 0; h < 2; ++h) {
        bool split = n.kd_axis[1 + h] <= 2;
        if (n.kd_axis[1 + h] > BvhNode::kNoAxis) return fail("bad k-d axis");
        if (n.empty(2 * h) || split == n.empty(2 * h + 1)) return fail("k-d slots do not match their axes");
      }
    }
  }
  if (kd != bvh.kd_nodes) return "kd_nodes does not match the nodes' kinds";
  return "";
}

}  // namespace nkd
