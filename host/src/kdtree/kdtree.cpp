// SPDX-License-Identifier: MIT
#include "nkd/kdtree/kdtree.h"

#include <algorithm>
#include <cmath>
#include <sstream>

namespace nkd {

size_t KdTree::leaf_count() const {
  return size_t(std::count_if(nodes.begin(), nodes.end(), [](const KdNode& n) { return n.is_leaf(); }));
}

std::vector<int> KdTree::node_depths() const {
  std::vector<int> d(nodes.size(), 0);
  for (size_t i = 0; i < nodes.size(); ++i) {
    if (nodes[i].is_leaf()) continue;
    // Pre-order: both children come after their parent, so one forward pass suffices.
    d[i + 1] = d[i] + 1;
    d[nodes[i].right()] = d[i] + 1;
  }
  return d;
}

int KdTree::depth() const {
  auto d = node_depths();
  return d.empty() ? 0 : *std::max_element(d.begin(), d.end());
}

std::vector<Bounds> KdTree::node_bounds() const {
  std::vector<Bounds> b(nodes.size());
  if (nodes.empty()) return b;
  b[0] = bounds;
  for (size_t i = 0; i < nodes.size(); ++i) {
    const KdNode& n = nodes[i];
    if (n.is_leaf()) continue;
    b[i + 1] = b[i].left_of(int(n.axis), n.split);
    b[n.right()] = b[i].right_of(int(n.axis), n.split);
  }
  return b;
}

std::string check_structure(const KdTree& t) {
  std::ostringstream os;
  if (t.nodes.empty()) return "no nodes";
  std::vector<int> parents(t.nodes.size(), 0);
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    const KdNode& n = t.nodes[i];
    if (n.is_leaf()) {
      if (size_t(n.first()) + n.count() > t.prim_indices.size()) {
        os << "node " << i << ": leaf range [" << n.first() << ", +" << n.count() << ") past "
           << t.prim_indices.size() << " indices";
        return os.str();
      }
      continue;
    }
    if (n.axis > 2) return "node " + std::to_string(i) + ": bad axis " + std::to_string(n.axis);
    if (!std::isfinite(n.split)) return "node " + std::to_string(i) + ": non-finite split";
    if (i + 1 >= t.nodes.size() || n.right() <= i + 1 || n.right() >= t.nodes.size()) {
      os << "node " << i << ": children " << i + 1 << ", " << n.right() << " out of order or range";
      return os.str();
    }
    ++parents[i + 1];
    ++parents[n.right()];
  }
  for (size_t i = 1; i < t.nodes.size(); ++i)
    if (parents[i] != 1) return "node " + std::to_string(i) + " has " + std::to_string(parents[i]) + " parents";
  auto b = t.node_bounds();
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    const KdNode& n = t.nodes[i];
    if (!n.is_leaf() && !(n.split >= b[i].lo[n.axis] && n.split <= b[i].hi[n.axis])) {
      os << "node " << i << ": split " << n.split << " outside its box [" << b[i].lo[n.axis] << ", "
         << b[i].hi[n.axis] << "]";
      return os.str();
    }
  }
  return "";
}

KdTree single_leaf_tree(const Bounds& bounds, PrimKind kind, size_t n) {
  KdTree t;
  t.bounds = bounds;
  t.kind = kind;
  KdNode leaf;
  leaf.a = 0;
  leaf.b = uint32_t(n);
  t.nodes.push_back(leaf);
  t.prim_indices.resize(n);
  for (size_t i = 0; i < n; ++i) t.prim_indices[i] = uint32_t(i);
  return t;
}

}  // namespace nkd
