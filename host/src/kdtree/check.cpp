// SPDX-License-Identifier: MIT
#include "nkd/kdtree/check.h"

#include <algorithm>
#include <cmath>
#include <functional>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/kdtree/build_svh.h"
#include "nkd/kdtree/populate.h"

namespace nkd {

KdTree prune_at(const KdTree& top, const std::vector<char>& leaf) {
  if (leaf.size() != top.nodes.size()) throw InvalidArgument("prune: one flag per node is needed");
  KdTree t;
  t.bounds = top.bounds;
  t.kind = top.kind;
  std::function<void(uint32_t)> emit = [&](uint32_t i) {
    const KdNode& nd = top.nodes[i];
    if (nd.is_leaf() || leaf[i]) {
      t.nodes.emplace_back();
      return;
    }
    size_t at = t.nodes.size();
    t.nodes.push_back(nd);
    emit(i + 1);
    t.nodes[at].a = uint32_t(t.nodes.size());
    emit(nd.right());
  };
  emit(0);
  return t;
}

namespace {
// How the check prices a node's greedy subtree: VVH (node_costs), or under the surface VVH
// (expand.search kSurface) the surface cost with the points themselves as the query sample, a
// node's weight then the share of them within r of its box instead of its measure.
struct CheckCost {
  bool surface = false;
  float r = 0;
  std::vector<uint32_t> hits;  // surface: per node of the populated top
  // A subsample's VVH leaves priced at their expansion at full density (check.h, `scale`).
  bool expanded_leaves = false;
  CostModel priced;
};

// Sorts node i's ids at `at` (a copy of its range of prim_indices) ascending, as populate lists a
// leaf's. The range is its leaves' ranges in pre-order, each ascending (populate's stable
// scatter), so merging the children's sorted halves bottom-up sorts it in O(n depth).
void sort_node_ids(const KdTree& pop, const std::vector<PrimRange>& range, uint32_t i, uint32_t* at) {
  const KdNode& nd = pop.nodes[i];
  if (nd.is_leaf()) return;
  uint32_t* mid = at + range[i + 1].size();
  sort_node_ids(pop, range, i + 1, at);
  sort_node_ids(pop, range, nd.right(), mid);
  std::inplace_merge(at, mid, at + range[i].size());
}

// C(node) of the greedy subtree from every node of `pop`, in the node's own units, built as
// expand_leaves_points builds a leaf: the node's ids ascending (populate's order), its box, max
// depth reduced by its depth. The biggest first, for the threads' balance.
std::vector<double> greedy_subtree_costs(const KdTree& pop, const std::vector<Vec3>& points, const CostModel& cm,
                                         const GreedyOptions& expand, const CheckCost& cc,
                                         const std::vector<PrimRange>& range) {
  const size_t n = pop.nodes.size();
  const auto boxes = pop.node_bounds();
  const auto depths = pop.node_depths();
  const double ct = cm.params.cost_traversal, ci = cm.params.cost_intersect;
  std::vector<size_t> order(n);
  for (size_t i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return range[a].size() > range[b].size(); });
  std::vector<double> greedy(n, 0.0);
  parallel_for_dynamic(n, 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      size_t i = order[k];
      std::vector<uint32_t> ids(pop.prim_indices.begin() + range[i].begin, pop.prim_indices.begin() + range[i].end);
      sort_node_ids(pop, range, uint32_t(i), ids.data());
      GreedyOptions o = expand;
      o.max_depth = std::max(0, expand.max_depth - depths[i]);
      o.surface_radius = cc.r;
      KdTree sub = build_greedy_points(points, ids, boxes[i], cm, o);
      if (!cc.surface) {
        greedy[i] = cc.expanded_leaves ? node_costs(sub, cc.priced, &points)[0] : node_costs(sub, cm)[0];
        continue;
      }
      std::vector<Vec3> near;  // the queries that reach node i
      for (const Vec3& q : points)
        if (ball_meets_box(q, cc.r, boxes[i])) near.push_back(q);
      greedy[i] = surface_node_costs(sub, near, cc.r, ct, ci).cost[0];
    }
  });
  return greedy;
}

// Bottom-up over the populated top: best[i] = min(greedy from i, ct + wl best[l] + wr best[r])
// (ties keep the split), kept[i] the same without pruning, and the outermost pruned nodes.
struct Pruning {
  std::vector<double> best, kept;
  std::vector<char> prune;
  size_t pruned = 0;
};
Pruning prune_bottom_up(const KdTree& pop, const std::vector<double>& greedy, double ct,
                        const std::function<double(size_t, size_t)>& weight) {
  const size_t n = pop.nodes.size();
  Pruning p;
  p.best.resize(n), p.kept.resize(n), p.prune.assign(n, 0);
  for (size_t k = n; k-- > 0;) {
    const KdNode& nd = pop.nodes[k];
    if (nd.is_leaf()) {
      p.best[k] = p.kept[k] = greedy[k];
      continue;
    }
    const double wl = weight(k + 1, k), wr = weight(nd.right(), k);
    const double split = ct + wl * p.best[k + 1] + wr * p.best[nd.right()];
    p.kept[k] = ct + wl * p.kept[k + 1] + wr * p.kept[nd.right()];
    p.prune[k] = greedy[k] < split;
    p.best[k] = p.prune[k] ? greedy[k] : split;
  }
  std::function<void(uint32_t)> count_pruned = [&](uint32_t i) {
    const KdNode& nd = pop.nodes[i];
    if (nd.is_leaf()) return;
    if (p.prune[i]) {
      ++p.pruned;
      return;
    }
    count_pruned(i + 1);
    count_pruned(nd.right());
  };
  count_pruned(0);
  return p;
}
// The triangles `subset` of `mesh` as a mesh of their own: renumbered 0..m-1 over only the
// vertices they use (the same coordinates, so their clipped boxes are the full mesh's to the bit).
Mesh subset_mesh(const Mesh& mesh, const std::vector<uint32_t>& subset) {
  std::vector<uint32_t> used;
  used.reserve(3 * subset.size());
  for (uint32_t t : subset) {
    if (t >= mesh.triangle_count()) throw InvalidArgument("prune: a triangle id beyond the mesh");
    for (int c = 0; c < 3; ++c) used.push_back(mesh.triangles[t][c]);
  }
  std::sort(used.begin(), used.end());
  used.erase(std::unique(used.begin(), used.end()), used.end());
  Mesh sub;
  sub.positions.reserve(used.size());
  for (uint32_t v : used) sub.positions.push_back(mesh.positions[v]);
  sub.triangles.reserve(subset.size());
  auto local = [&](uint32_t v) { return uint32_t(std::lower_bound(used.begin(), used.end(), v) - used.begin()); };
  for (uint32_t t : subset) {
    const auto& tri = mesh.triangles[t];
    sub.triangles.push_back({local(tri[0]), local(tri[1]), local(tri[2])});
  }
  return sub;
}
}  // namespace

TopCheck check_top_points(const KdTree& top, const std::vector<Vec3>& points, const CostModel& cm,
                          const GreedyOptions& expand_full, double scale) {
  if (top.nodes.empty()) throw InvalidArgument("prune: empty top tree");
  if (!(scale >= 1) || !std::isfinite(scale)) throw InvalidArgument("prune: the subsample's scale must be at least 1");
  if (top.kind != PrimKind::kPoints) throw InvalidArgument("prune: a top tree over points is needed");
  const KdTree pop = populate_points(top, points);
  const auto boxes = pop.node_bounds();
  GreedyOptions expand = expand_full;
  expand.count_scale = scale;
  CheckCost cc;
  cc.surface = expand.search == SplitSearch::kSurface;
  if (scale > 1 && !cc.surface && cm.params.kind == CostKind::kVvh) {
    cc.expanded_leaves = true;
    cc.priced = cm;
    cc.priced.params.leaf = LeafTerm::fitted_vvh();
    cc.priced.params.leaf.scale = scale;
  }
  if (cc.surface) {
    cc.r = expand.surface_radius > 0 ? expand.surface_radius : estimate_query_radius(points);
    cc.hits = surface_node_costs(pop, points, cc.r, cm.params.cost_traversal, cm.params.cost_intersect).hits;
  }
  const std::vector<double> greedy = greedy_subtree_costs(pop, points, cm, expand, cc, node_prim_ranges(pop));
  auto weight = [&](size_t child, size_t parent) {
    if (cc.surface) return cc.hits[parent] > 0 ? double(cc.hits[child]) / double(cc.hits[parent]) : 0.0;
    return measure_ratio(cm.measure(boxes[child]), cm.measure(boxes[parent]));
  };
  const Pruning pr = prune_bottom_up(pop, greedy, cm.params.cost_traversal, weight);
  TopCheck out;
  out.top = populate_points(prune_at(top, pr.prune), points);
  out.pruned = pr.pruned;
  out.scale = scale;  // count_scale splits the subsample as the full set whatever the cost
  const double root_leaf = cm.leaf_cost(double(points.size()) * (cc.expanded_leaves ? scale : 1.0));
  auto normalised = [&](double c) { return root_leaf > 0 ? c / root_leaf : 0.0; };
  out.cost = normalised(pr.best[0]);
  out.cost_unpruned = normalised(pr.kept[0]);
  out.cost_greedy = normalised(greedy[0]);
  return out;
}

TopCheck check_top_triangles(const KdTree& top, const Mesh& mesh, const std::vector<uint32_t>& subset,
                             const Bounds& world, const CostModel& cm, const GreedyOptions& expand, double scale) {
  if (top.nodes.empty()) throw InvalidArgument("prune: empty top tree");
  if (subset.empty()) throw InvalidArgument("prune: no triangles to check the top on");
  if (!(scale >= 1) || !std::isfinite(scale)) throw InvalidArgument("prune: the subsample's scale must be at least 1");
  // scale > 1 under the SAH: the subset's trees stop at buckets and their leaves cost the fitted
  // expansion of scale times their triangles (check.h).
  const bool expanded = scale > 1 && cm.params.kind == CostKind::kSah;
  CostModel priced = cm;
  GreedyOptions sub_expand = expand;
  if (expanded) {
    priced.params.leaf = LeafTerm::fitted_sah();
    priced.params.leaf.scale = scale;
    sub_expand.min_leaf = std::max(sub_expand.min_leaf, kDefaultBucket);
  }
  const Mesh sub = subset_mesh(mesh, subset);
  KdTree framed = top;
  framed.bounds = world;  // the final tree's root box, so the top's measures are the final tree's
  const KdTree pop = populate_triangles(framed, sub);
  const size_t n = pop.nodes.size();
  const auto boxes = pop.node_bounds();
  const auto depths = pop.node_depths();
  // A node's triangles: the union of its leaves' lists (a triangle across a plane is in both).
  std::vector<std::vector<uint32_t>> ids(n);
  for (size_t k = n; k-- > 0;) {
    const KdNode& nd = pop.nodes[k];
    if (nd.is_leaf()) {
      ids[k].assign(pop.prim_indices.begin() + nd.first(), pop.prim_indices.begin() + nd.first() + nd.count());
      continue;
    }
    ids[k].resize(ids[k + 1].size() + ids[nd.right()].size());
    auto end = std::set_union(ids[k + 1].begin(), ids[k + 1].end(), ids[nd.right()].begin(), ids[nd.right()].end(),
                              ids[k].begin());
    ids[k].resize(size_t(end - ids[k].begin()));
  }
  std::vector<size_t> order(n);  // the biggest first, for the threads' balance
  for (size_t i = 0; i < n; ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return ids[a].size() > ids[b].size(); });
  std::vector<double> greedy(n, 0.0);
  parallel_for_dynamic(n, 1, [&](size_t b, size_t e) {
    for (size_t k = b; k < e; ++k) {
      const size_t i = order[k];
      GreedyOptions o = sub_expand;
      o.max_depth = std::max(0, expand.max_depth - depths[i]);
      const KdTree t = build_greedy_triangles(sub, ids[i], boxes[i], cm, o);
      greedy[i] = expanded ? node_costs(t, priced, sub)[0] : node_costs(t, cm)[0];
    }
  });
  auto weight = [&](size_t child, size_t parent) {
    return measure_ratio(cm.measure(boxes[child]), cm.measure(boxes[parent]));
  };
  const Pruning pr = prune_bottom_up(pop, greedy, cm.params.cost_traversal, weight);
  TopCheck out;
  out.top = populate_triangles(prune_at(framed, pr.prune), sub);
  out.pruned = pr.pruned;
  out.scale = expanded ? scale : 1.0;
  const double root_leaf = cm.leaf_cost(out.scale * double(subset.size()));
  auto normalised = [&](double c) { return root_leaf > 0 ? c / root_leaf : 0.0; };
  out.cost = normalised(pr.best[0]);
  out.cost_unpruned = normalised(pr.kept[0]);
  out.cost_greedy = normalised(greedy[0]);
  return out;
}

}  // namespace nkd
