// SPDX-License-Identifier: MIT
#include "nkd/kdtree/cost.h"

#include <functional>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/clip.h"
#include "nkd/kdtree/populate.h"

namespace nkd {

const char* to_string(CostKind k) { return k == CostKind::kSah ? "sah" : "vvh"; }

CostKind parse_cost_kind(const std::string& s) {
  if (s == "sah" || s == "SAH") return CostKind::kSah;
  if (s == "vvh" || s == "VVH") return CostKind::kVvh;
  throw InvalidArgument("cost: unknown cost kind '" + s + "' (expected sah or vvh)");
}

const char* to_string(LeafTermKind k) { return k == LeafTermKind::kLinear ? "linear" : "expansion"; }

LeafTermKind parse_leaf_term_kind(const std::string& s) {
  if (s == "linear") return LeafTermKind::kLinear;
  if (s == "expansion") return LeafTermKind::kExpansion;
  throw InvalidArgument("leaf term: unknown kind '" + s + "' (expected linear or expansion)");
}

LeafTerm LeafTerm::fitted_vvh() {
  // scripts/leaf_term_fit.py over the shared scenes' greedy, binned and neural tops (depth 3 and
  // 5, 200K and 1M points, fast expansion, bucket 16): docs/results/leaf_term.{md,json}.
  LeafTerm t;
  t.kind = LeafTermKind::kExpansion;
  t.a = 1.657;
  t.b = {3.706, 0.084, -0.301, -0.109, -0.033};
  return t;
}

LeafTerm LeafTerm::fitted_sah() {
  // scripts/leaf_term_fit.py --task rt over the shared scenes' rt tops (greedy at depth 3-5, binned
  // at 4, rt_sah_d4 and rt_sah_d6; exact SAH expansion): docs/results/leaf_term_rt.{md,json}.
  LeafTerm t;
  t.kind = LeafTermKind::kExpansion;
  t.area = true;
  t.a = 2.029;
  t.b = {1.412, 0.277, 0.0, 0.205, 0.253};
  return t;
}

CostModel::CostModel(const CostParams& p, const Bounds& root)
    : params(p), radius_world(p.radius * double(root.max_extent())) {
  if (!p.leaf.linear() && p.leaf.area != (p.kind == CostKind::kSah))
    throw InvalidArgument(std::string("cost: the expansion leaf term's measure is not the ") + to_string(p.kind) +
                          " cost's (the area term is for SAH, the volume term for VVH)");
}

double CostModel::top_normaliser(double n) const { return nkd::top_normaliser(params, n); }

double CostModel::top_leaf_cost(double n, const Bounds& cell, const Bounds& tight) const {
  if (params.leaf.linear()) return leaf_cost(n);
  const double b[6] = {cell.lo.x, cell.lo.y, cell.lo.z, cell.hi.x, cell.hi.y, cell.hi.z};
  const double t[6] = {tight.lo.x, tight.lo.y, tight.lo.z, tight.hi.x, tight.hi.y, tight.hi.z};
  return leaf_term_value(params.leaf, params.cost_traversal, params.cost_intersect, radius_world, n, b,
                         tight.is_empty() ? b : t)
      .cost;
}

AxisSplitCost::AxisSplitCost(const CostModel& cm, const Bounds& box, int axis)
    : ct_(cm.params.cost_traversal), ci_(cm.params.cost_intersect), lo_(box.lo[axis]), hi_(box.hi[axis]) {
  double m = cm.measure(box);
  if (!(m > kMeasureEpsilon)) {
    degenerate_ = true;
    return;
  }
  double eb = double(box.hi[(axis + 1) % 3]) - box.lo[(axis + 1) % 3];
  double ec = double(box.hi[(axis + 2) % 3]) - box.lo[(axis + 2) % 3];
  if (cm.params.kind == CostKind::kSah) {
    // SA = 2 (e_a eb + e_a ec + eb ec)
    k0_ = 2 * eb * ec;
    k1_ = 2 * (eb + ec);
  } else {
    // V = (e_a + 2r)(eb + 2r)(ec + 2r)
    double r2 = 2 * cm.radius_world, p = (eb + r2) * (ec + r2);
    k0_ = r2 * p;
    k1_ = p;
  }
  ci_over_m_ = ci_ / m;
}

namespace {
// Bounds of the points a leaf holds (its prim_indices range into `points`).
Bounds leaf_point_bounds(const KdTree& tree, const KdNode& leaf, const std::vector<Vec3>& points) {
  Bounds b;
  for (uint32_t j = 0; j < leaf.count(); ++j) b.grow(points[tree.prim_indices[leaf.first() + j]]);
  return b;
}

// The bounds of a triangle leaf's references clipped exactly to its cell.
Bounds leaf_clipped_bounds(const KdTree& tree, const KdNode& leaf, const Bounds& cell, const Mesh& mesh) {
  Bounds b;
  for (uint32_t j = 0; j < leaf.count(); ++j) {
    const size_t tri = tree.prim_indices[leaf.first() + j];
    b.grow(clip_triangle_bounds(mesh.vertex(tri, 0), mesh.vertex(tri, 1), mesh.vertex(tri, 2), cell));
  }
  return b;
}
}  // namespace

namespace {
// C(node) of every node, bottom-up, each leaf at leaf(node, cell).
template <class Leaf>
std::vector<double> node_costs_with(const KdTree& tree, const CostModel& cm, const Leaf& leaf) {
  auto boxes = tree.node_bounds();
  std::vector<double> c(tree.nodes.size(), 0.0);
  // Reverse pre-order visits children before parents.
  for (size_t k = tree.nodes.size(); k-- > 0;) {
    const KdNode& nd = tree.nodes[k];
    if (nd.is_leaf()) {
      c[k] = leaf(nd, boxes[k]);
      continue;
    }
    double m = cm.measure(boxes[k]);
    double wl = measure_ratio(cm.measure(boxes[k + 1]), m);
    double wr = measure_ratio(cm.measure(boxes[nd.right()]), m);
    c[k] = cm.params.cost_traversal + wl * c[k + 1] + wr * c[nd.right()];
  }
  return c;
}
}  // namespace

std::vector<double> node_costs(const KdTree& tree, const CostModel& cm, const std::vector<Vec3>* top_points) {
  return node_costs_with(tree, cm, [&](const KdNode& nd, const Bounds& cell) {
    if (!top_points || cm.params.leaf.linear()) return cm.leaf_cost(nd.count());
    return cm.top_leaf_cost(nd.count(), cell, leaf_point_bounds(tree, nd, *top_points));
  });
}

std::vector<double> node_costs(const KdTree& tree, const CostModel& cm, const Mesh& top_mesh) {
  return node_costs_with(tree, cm, [&](const KdNode& nd, const Bounds& cell) {
    if (cm.params.leaf.linear()) return cm.leaf_cost(nd.count());
    return cm.top_leaf_cost(nd.count(), cell, leaf_clipped_bounds(tree, nd, cell, top_mesh));
  });
}

TreeCost tree_cost(const KdTree& tree, const CostModel& cm, size_t n, std::vector<double>* node_costs_out) {
  TreeCost out;
  out.primitives = n;
  if (tree.nodes.empty()) return out;
  for (const KdNode& nd : tree.nodes)
    if (nd.is_leaf()) out.references += nd.count();
  std::vector<double> c = node_costs(tree, cm);
  out.cost = c[0];
  if (node_costs_out) *node_costs_out = std::move(c);
  double root_leaf = cm.leaf_cost(double(n));
  out.normalised = root_leaf > 0 ? out.cost / root_leaf : 0.0;
  return out;
}

TreeCost top_tree_cost(const KdTree& t, const CostModel& cm, const std::vector<Vec3>& points) {
  TreeCost out;
  out.primitives = out.references = points.size();
  if (t.nodes.empty()) return out;
  out.cost = node_costs(t, cm, &points)[0];
  const double norm = cm.top_normaliser(double(points.size()));
  out.normalised = norm > 0 ? out.cost / norm : 0.0;
  return out;
}

TreeCost tree_cost_with_points(const KdTree& tree, const CostModel& cm, const std::vector<Vec3>& points) {
  KdTree t = populate_points(tree, points);
  return tree_cost(t, cm, points.size());
}

TreeCost tree_cost_with_mesh(const KdTree& tree, const CostModel& cm, const Mesh& mesh) {
  KdTree t = populate_triangles(tree, mesh);
  return tree_cost(t, cm, mesh.triangle_count());
}

namespace {
// vvh_query_work below node i. The root's expanded box is taken as given (the caller's queries
// lie in it); a child's is its parent's cut at split + r (left) and split - r (right).
double query_work_below(const KdTree& t, const CostModel& cm, float r, const Vec3& q, uint32_t i) {
  const KdNode& n = t.nodes[i];
  if (n.is_leaf()) return cm.params.cost_intersect * n.count();
  const float x = q[int(n.axis)];
  double w = cm.params.cost_traversal;
  if (x < n.split + r) w += query_work_below(t, cm, r, q, i + 1);
  if (x >= n.split - r) w += query_work_below(t, cm, r, q, n.right());
  return w;
}
}  // namespace

double vvh_query_work(const KdTree& tree, const CostModel& cm, const Vec3& q) {
  if (cm.params.kind != CostKind::kVvh) throw InvalidArgument("vvh_query_work: a VVH cost model is needed");
  return tree.nodes.empty() ? 0.0 : query_work_below(tree, cm, float(cm.radius_world), q, 0);
}

TopCostSplit split_at_top(const KdTree& tree, const KdTree& top, const CostModel& cm, const std::vector<double>* costs,
                          const std::vector<Vec3>* points, const std::vector<Bounds>* top_tight, const Mesh* mesh) {
  if (tree.nodes.empty() || top.nodes.empty()) throw InvalidArgument("split_at_top: empty tree");
  if (top_tight && top_tight->size() != top.nodes.size())
    throw InvalidArgument("split_at_top: tight bounds of another top tree");
  if (costs && costs->size() != tree.nodes.size()) throw InvalidArgument("split_at_top: node costs of another tree");
  std::vector<double> own;
  if (!costs) own = node_costs(tree, cm);
  const std::vector<double>& c = costs ? *costs : own;
  std::vector<uint32_t> refs(tree.nodes.size(), 0);  // references under each node
  for (size_t k = tree.nodes.size(); k-- > 0;) {
    const KdNode& nd = tree.nodes[k];
    refs[k] = nd.is_leaf() ? nd.count() : refs[k + 1] + refs[nd.right()];
  }
  TopCostSplit out;
  std::vector<uint32_t> leaf_nodes;  // the top node of each out.leaves entry
  const double ci = cm.params.cost_intersect, ct = cm.params.cost_traversal;
  // Walk both in pre-order with the node boxes as node_bounds() derives them (only the top's
  // nodes are visited); the top is a few levels deep, so recursion is fine.
  std::function<void(uint32_t, uint32_t, const Bounds&, double)> walk = [&](uint32_t i, uint32_t j, const Bounds& box,
                                                                            double w) {
    const KdNode& t = top.nodes[i];
    const KdNode& e = tree.nodes[j];
    if (t.is_leaf()) {
      if (tree.kind == PrimKind::kPoints && refs[j] != t.count())
        throw InvalidArgument("split_at_top: a top leaf's count differs from its subtree's");
      out.expanded += w * c[j];
      out.as_leaves += w * ci * t.count();
      if (t.count() > 0 && ci > 0) out.per_primitive.push_back(c[j] / (ci * t.count()));
      out.leaves.push_back({t.count(), w, c[j], box, Bounds()});
      leaf_nodes.push_back(i);
      return;
    }
    if (e.is_leaf() || e.axis != t.axis || e.split != t.split)
      throw InvalidArgument("split_at_top: the tree does not start with the top tree's splits");
    out.inner += w * ct;
    const Bounds l = box.left_of(int(e.axis), e.split), r = box.right_of(int(e.axis), e.split);
    const double m = cm.measure(box);
    walk(i + 1, j + 1, l, w * measure_ratio(cm.measure(l), m));
    walk(t.right(), e.right(), r, w * measure_ratio(cm.measure(r), m));
  };
  walk(0, 0, tree.bounds, 1.0);
  // The leaves' tight boxes (a gather over every point, or a clip of every triangle) on all threads.
  if (top_tight)
    for (size_t k = 0; k < leaf_nodes.size(); ++k) out.leaves[k].tight = (*top_tight)[leaf_nodes[k]];
  else if (points)
    parallel_for_dynamic(leaf_nodes.size(), 1, [&](size_t b, size_t e) {
      for (size_t k = b; k < e; ++k) out.leaves[k].tight = leaf_point_bounds(top, top.nodes[leaf_nodes[k]], *points);
    });
  else if (mesh && top.kind == PrimKind::kTriangles)
    parallel_for_dynamic(leaf_nodes.size(), 1, [&](size_t b, size_t e) {
      for (size_t k = b; k < e; ++k)
        out.leaves[k].tight = leaf_clipped_bounds(top, top.nodes[leaf_nodes[k]], out.leaves[k].box, *mesh);
    });
  return out;
}

}  // namespace nkd
