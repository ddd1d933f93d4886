// SPDX-License-Identifier: MIT
#include "nkd/kdtree/cost.h"

#include "nkd/core/error.h"
#include "nkd/kdtree/populate.h"

namespace nkd {

const char* to_string(CostKind k) { return k == CostKind::kSah ? "sah" : "vvh"; }

CostKind parse_cost_kind(const std::string& s) {
  if (s == "sah" || s == "SAH") return CostKind::kSah;
  if (s == "vvh" || s == "VVH") return CostKind::kVvh;
  throw InvalidArgument("cost: unknown cost kind '" + s + "' (expected sah or vvh)");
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

TreeCost tree_cost(const KdTree& tree, const CostModel& cm, size_t n) {
  TreeCost out;
  out.primitives = n;
  if (tree.nodes.empty()) return out;
  auto boxes = tree.node_bounds();
  std::vector<double> c(tree.nodes.size(), 0.0);
  // Reverse pre-order visits children before parents.
  for (size_t k = tree.nodes.size(); k-- > 0;) {
    const KdNode& nd = tree.nodes[k];
    if (nd.is_leaf()) {
      c[k] = cm.leaf_cost(nd.count());
      out.references += nd.count();
      continue;
    }
    double m = cm.measure(boxes[k]);
    double wl = measure_ratio(cm.measure(boxes[k + 1]), m);
    double wr = measure_ratio(cm.measure(boxes[nd.right()]), m);
    c[k] = cm.params.cost_traversal + wl * c[k + 1] + wr * c[nd.right()];
  }
  out.cost = c[0];
  double root_leaf = cm.leaf_cost(double(n));
  out.normalised = root_leaf > 0 ? out.cost / root_leaf : 0.0;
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

}  // namespace nkd
