// SPDX-License-Identifier: MIT
// The recursive tree cost of paper Eq. 4 with the SAH (Eq. 5) or VVH (Eq. 6) weights:
//   C(leaf) = ci N,  C(inner) = ct + w_L C(L) + w_R C(R),  w = measure(child) / measure(node),
// measure = surface area (SAH) or volume of the box expanded by r on every side (VVH).
// r is given in normalised root units (the root's largest extent is 1) and resolved per scene.
#pragma once
#include <string>
#include <vector>

#include "nkd/geometry/mesh.h"
#include "nkd/kdtree/kdtree.h"
#include "nkd/kdtree/leaf_term.h"

namespace nkd {

enum class CostKind { kSah, kVvh };

/// Cost parameters; defaults are the paper's (§6.3, §6.4).
struct CostParams {
  CostKind kind = CostKind::kVvh;
  double cost_traversal = 1.2;  ///< ct
  double cost_intersect = 1.0;  ///< ci
  double radius = 1e-4;         ///< r of Eq. 6, in normalised root units (VVH only)
  /// The leaf term of a top tree's leaves (leaf_term.h): the top builders that take it (the oracle,
  /// the neural builder's training and inference) price their leaves with it; a tree's own cost
  /// (tree_cost) and every expansion keep ci N, the cost of a leaf that stays one.
  LeafTerm leaf;
};

const char* to_string(CostKind k);
CostKind parse_cost_kind(const std::string& s);

/// The committed expansion leaf term of a cost kind: LeafTerm::fitted_vvh or fitted_sah.
inline LeafTerm fitted_leaf_term(CostKind k) {
  return k == CostKind::kSah ? LeafTerm::fitted_sah() : LeafTerm::fitted_vvh();
}

struct CostModel;

/// What a top tree's cost is divided by to normalise it: ci n under the linear leaf term (the
/// root as one leaf, Eq. 8's normalisation) or ct under the expansion term (its costs are absolute,
/// a few ct, and ci n would make them 1e-5).
inline double top_normaliser(const CostParams& p, double n) {
  return p.leaf.linear() ? p.cost_intersect * n : p.cost_traversal;
}

/// Split cost along one axis of one box as a function of the plane: the child measures are linear
/// in the plane position, m(child) = k0 + k1 * (child extent on the axis), so a sweep costs a few
/// flops per candidate. Every builder scores candidates through this one function.
struct AxisSplitCost {
  AxisSplitCost(const CostModel& cm, const Bounds& box, int axis);
  double operator()(float pos, double nl, double nr) const {
    if (degenerate_) return ct_ + ci_ * (nl + nr);  // unit weights, see measure_ratio
    double ml = k0_ + k1_ * (double(pos) - lo_), mr = k0_ + k1_ * (hi_ - double(pos));
    return ct_ + ci_over_m_ * (nl * ml + nr * mr);
  }

 private:
  double ct_, ci_, ci_over_m_ = 0, lo_, hi_, k0_ = 0, k1_ = 0;
  bool degenerate_ = false;
};

/// CostParams resolved for one scene: r converted to world units of `root`.
struct CostModel {
  CostParams params;
  double radius_world = 0.0;

  CostModel() = default;
  /// Throws InvalidArgument for the expansion leaf term with the SAH (it is fitted for VVH only).
  CostModel(const CostParams& p, const Bounds& root);

  double measure(const Bounds& b) const {
    return params.kind == CostKind::kSah ? surface_area(b) : expanded_volume(b, radius_world);
  }
  double leaf_cost(double n) const { return params.cost_intersect * n; }
  /// The top-tree leaf term of params.leaf for n primitives in `cell` with tight box `tight`.
  double top_leaf_cost(double n, const Bounds& cell, const Bounds& tight) const;
  /// What a top tree's cost is divided by to normalise it: ci n (linear; the root as one leaf)
  /// or ct (expansion: its costs are absolute, a few ct).
  double top_normaliser(double n) const;
  /// Cost of splitting `box` at (axis, pos) into leaves of nl and nr primitives.
  double split_cost(const Bounds& box, double /*box_measure*/, int axis, float pos, double nl, double nr) const {
    return AxisSplitCost(*this, box, axis)(pos, nl, nr);
  }
};

/// Eq. 4 of a tree as it stands, leaves costing ci * (their primitive count).
struct TreeCost {
  double cost = 0;        ///< C(root)
  double normalised = 0;  ///< C(root) / (ci N): cost relative to the root as a single leaf
  size_t primitives = 0;  ///< N, distinct primitives
  size_t references = 0;  ///< primitive references in leaves (> N when triangles straddle)
};

/// Cost of `tree` from its own leaf counts; `n` is the number of distinct primitives. With
/// `node_costs_out`, also C(node) of every node (what node_costs() returns), for split_at_top.
TreeCost tree_cost(const KdTree& tree, const CostModel& cm, size_t n, std::vector<double>* node_costs_out = nullptr);

/// Cost of the structure of `tree` with `points` distributed through it (they need not be the
/// points it was built on: this is how a top tree built on samples is scored on every point).
TreeCost tree_cost_with_points(const KdTree& tree, const CostModel& cm, const std::vector<Vec3>& points);

/// Same for triangles, each counted in every leaf its node-clipped bounds reach.
TreeCost tree_cost_with_mesh(const KdTree& tree, const CostModel& cm, const Mesh& mesh);

/// C(node) of Eq. 4 for every node of `tree` from its own leaf counts (C[0] = tree_cost's cost).
/// With `top_points` (the points its prim_indices index), leaves are priced by the top leaf term
/// of cm.params.leaf (top_leaf_cost): the tree is a top tree whose leaves will be expanded.
std::vector<double> node_costs(const KdTree& tree, const CostModel& cm, const std::vector<Vec3>* top_points = nullptr);
/// The same for a triangle tree whose leaves are priced at cm.params.leaf with tight boxes their
/// triangles (of `top_mesh`, which prim_indices index) clipped to the cell.
std::vector<double> node_costs(const KdTree& tree, const CostModel& cm, const Mesh& top_mesh);

/// A top tree populated with `points` (its prim_indices index them) priced as the neural builder's
/// training prices it: its leaves at the top leaf term of cm.params.leaf, normalised by
/// top_normaliser (tree_cost's under the linear term).
TreeCost top_tree_cost(const KdTree& tree, const CostModel& cm, const std::vector<Vec3>& points);

/// Work of one query at q under the VVH's model of a search (Eq. 6, kind kVvh): ct for every inner
/// node and ci per primitive for every leaf whose box, expanded by r on every side, contains q.
/// The VVH cost C(root) is its mean over q uniform in the root box expanded by r (tested by
/// sampling), so its mean over other queries says what the cost predicts for them (nkd_bench_paths).
double vvh_query_work(const KdTree& tree, const CostModel& cm, const Vec3& q);

/// Eq. 4 of an expanded tree split where its top tree ends, every term weighted by the product of
/// the measure ratios on its path from the root: the top's inner nodes (ct each) and, per top leaf,
/// the cost of the subtree that replaced it, beside what the top tree's own cost counts for that
/// leaf (ci n, the leaf cost of Eq. 5-6). So inner + expanded is the expanded tree's cost and
/// inner + as_leaves the populated top's: the top-tree objective and the final cost share the first
/// term and differ in the second.
struct TopCostSplit {
  double inner = 0;      ///< sum over the top's inner nodes of w * ct
  double expanded = 0;   ///< sum over the top's leaves of w * C(subtree)
  double as_leaves = 0;  ///< sum over the top's leaves of w * ci * n
  /// Per non-empty top leaf in pre-order: C(subtree) / (ci n), the expanded cost per primitive
  /// relative to the leaf cost the top tree counts (1: the leaf was not split; empty if ci = 0).
  std::vector<double> per_primitive;
  /// Per top leaf in pre-order (empty ones too): what an expansion-aware leaf term is fitted on.
  struct Leaf {
    uint32_t count = 0;  ///< primitives in the top leaf
    double weight = 0;   ///< product of the measure ratios from the root (w above)
    double cost = 0;     ///< C(subtree), relative to the leaf's own measure
    Bounds box;          ///< the leaf's cell (node_bounds)
    Bounds tight;        ///< bounds of its points, or of its triangles clipped to `box` (empty without them)
  };
  std::vector<Leaf> leaves;
};

/// `tree` must be `top` (populated) with leaves replaced by subtrees, as expand_leaves_* returns:
/// the same splits at the top's inner nodes and, for points, a top leaf's count equal to its
/// subtree's references (triangles may straddle further down). Throws InvalidArgument otherwise.
/// `costs`: the tree's node_costs() where the caller has them already (tree_cost can return them),
/// so the bottom-up pass over a large tree runs once.
/// `points`: the nn tree's points (top's prim_indices index them), for each leaf's tight bounds;
/// `top_tight`: those bounds per top node where the caller has them (populate_points finds them
/// in its pass), used instead of gathering the points again; `mesh`: the rt tree's triangles, for
/// each leaf's tight bounds as the union of its triangles clipped exactly to its cell.
TopCostSplit split_at_top(const KdTree& tree, const KdTree& top, const CostModel& cm,
                          const std::vector<double>* costs = nullptr, const std::vector<Vec3>* points = nullptr,
                          const std::vector<Bounds>* top_tight = nullptr, const Mesh* mesh = nullptr);

}  // namespace nkd
