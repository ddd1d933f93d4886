// SPDX-License-Identifier: MIT
#include "nkd/kdtree/kdtree.h"

#include <cstdio>
#include <cstring>

#include <algorithm>
#include <cmath>
#include <sstream>

#include "nkd/core/error.h"
#include "nkd/core/hash.h"
#include "nkd/geometry/mesh.h"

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

std::vector<PrimRange> node_prim_ranges(const KdTree& t) {
  std::vector<PrimRange> r(t.nodes.size());
  for (size_t k = t.nodes.size(); k-- > 0;) {  // children after their parent in pre-order
    const KdNode& nd = t.nodes[k];
    if (nd.is_leaf()) {
      r[k] = {nd.first(), nd.first() + nd.count()};
      continue;
    }
    const PrimRange& lo = r[k + 1];
    const PrimRange& hi = r[nd.right()];
    if (lo.size() == 0 || hi.size() == 0) {
      r[k] = lo.size() == 0 ? hi : lo;
      continue;
    }
    if (lo.end != hi.begin)
      throw InvalidArgument("node " + std::to_string(k) + ": its children's primitives [" + std::to_string(lo.begin) +
                            ", " + std::to_string(lo.end) + ") and [" + std::to_string(hi.begin) + ", " +
                            std::to_string(hi.end) + ") are not adjacent in pre-order");
    r[k] = {lo.begin, hi.end};
  }
  return r;
}

std::string check_structure(const KdTree& t) {
  std::ostringstream os;
  if (t.nodes.empty()) return "no nodes";
  std::vector<int> parents(t.nodes.size(), 0);
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    const KdNode& n = t.nodes[i];
    if (n.is_leaf()) {
      if (size_t(n.first()) + n.count() > t.prim_indices.size()) {
        os << "node " << i << ": leaf range [" << n.first() << ", +" << n.count() << ") past " << t.prim_indices.size()
           << " indices";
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
      os << "node " << i << ": split " << n.split << " outside its box [" << b[i].lo[n.axis] << ", " << b[i].hi[n.axis]
         << "]";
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

namespace nkd {

bool PrimFingerprint::operator==(const PrimFingerprint& o) const {
  return count == o.count && hash == o.hash && std::memcmp(lo, o.lo, sizeof lo) == 0 &&
         std::memcmp(hi, o.hi, sizeof hi) == 0;
}

std::string PrimFingerprint::describe() const {
  char b[200];
  std::snprintf(b, sizeof b, "%llu primitives in [%g %g %g, %g %g %g], hash %016llx",
                static_cast<unsigned long long>(count), double(lo[0]), double(lo[1]), double(lo[2]), double(hi[0]),
                double(hi[1]), double(hi[2]), static_cast<unsigned long long>(hash));
  return b;
}

PrimFingerprint fingerprint_points(const std::vector<Vec3>& points) {
  PrimFingerprint f;
  f.count = points.size();
  Bounds b = bounds_of(points);
  for (int a = 0; a < 3; ++a) f.lo[a] = points.empty() ? 0 : b.lo[a], f.hi[a] = points.empty() ? 0 : b.hi[a];
  f.hash = hash_bytes(points.data(), points.size() * sizeof(Vec3), 0xcbf29ce484222325ull ^ points.size());
  if (f.hash == 0) f.hash = 1;  // 0 means "not recorded"
  return f;
}

PrimFingerprint fingerprint_mesh(const Mesh& mesh) {
  PrimFingerprint f;
  f.count = mesh.triangle_count();
  Bounds b = mesh.bounds();
  for (int a = 0; a < 3; ++a) f.lo[a] = f.count ? b.lo[a] : 0, f.hi[a] = f.count ? b.hi[a] : 0;
  uint64_t h = hash_bytes(mesh.positions.data(), mesh.positions.size() * sizeof(Vec3), 0x84222325cbf29ce4ull ^ f.count);
  f.hash = hash_bytes(mesh.triangles.data(), mesh.triangles.size() * sizeof(mesh.triangles[0]), h);
  if (f.hash == 0) f.hash = 1;
  return f;
}

std::string check_point_indices(const KdTree& tree, size_t n) {
  if (tree.prim_indices.size() != n)
    return "the tree holds " + std::to_string(tree.prim_indices.size()) + " point references, the point set has " +
           std::to_string(n);
  std::vector<uint8_t> seen(n, 0);
  for (size_t i = 0; i < tree.nodes.size(); ++i) {
    const KdNode& l = tree.nodes[i];
    if (!l.is_leaf()) continue;
    for (uint32_t k = l.first(); k < l.first() + l.count(); ++k) {
      const uint32_t id = tree.prim_indices[k];
      if (id >= n)
        return "leaf " + std::to_string(i) + " references point " + std::to_string(id) + " of " + std::to_string(n);
      if (seen[id]++) return "point " + std::to_string(id) + " is referenced twice (leaf " + std::to_string(i) + ")";
    }
  }
  for (size_t id = 0; id < n; ++id)
    if (!seen[id]) return "point " + std::to_string(id) + " is in no leaf (leaves overlap or leave gaps)";
  return {};
}

}  // namespace nkd
