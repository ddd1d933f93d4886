// SPDX-License-Identifier: MIT
// The top-tree check (check.h, BuildRequest::check): pruning a top tree on the cost it leads to.
// The reported costs are those of the expanded trees, the kept top is the cheapest of all the
// prunings of the given one (checked by enumerating them), ties keep the split, and the pipeline's
// check on every point gives that minimum as the final tree.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <functional>

#include "nkd/core/error.h"
#include "nkd/core/rng.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/build_svh.h"
#include "nkd/kdtree/check.h"
#include "nkd/kdtree/pipeline.h"
#include "nkd/kdtree/populate.h"
#include "test_support.h"

using namespace nkd;

namespace {
// Every split at 1/64 of its node along x: a valid but poor top tree (pre-order layout).
KdTree skewed_top(const std::vector<Vec3>&, const Bounds& box, const CostModel&, int depth) {
  KdTree t;
  t.bounds = box;
  std::function<void(const Bounds&, int)> make = [&](const Bounds& b, int d) {
    size_t id = t.nodes.size();
    t.nodes.emplace_back();  // a leaf unless split below
    if (d == depth) return;
    float pos = b.lo.x + (b.hi.x - b.lo.x) / 64;
    Bounds lo = b, hi = b;
    lo.hi.x = pos;
    hi.lo.x = pos;
    make(lo, d + 1);
    t.nodes[id].axis = 0;
    t.nodes[id].split = pos;
    t.nodes[id].a = uint32_t(t.nodes.size());
    make(hi, d + 1);
  };
  make(box, 0);
  return t;
}
bool same_nodes(const KdTree& x, const KdTree& y) {
  if (x.nodes.size() != y.nodes.size()) return false;
  for (size_t i = 0; i < x.nodes.size(); ++i) {
    const KdNode &a = x.nodes[i], &b = y.nodes[i];
    if (a.axis != b.axis || a.split != b.split || a.a != b.a || a.b != b.b) return false;
  }
  return x.prim_indices == y.prim_indices;
}
std::vector<Vec3> cloud(size_t n = 30000) {
  return sample_surface_area_weighted(test::random_triangles(500, 5, 0.05f), n, 3);
}
CostModel vvh(const std::vector<Vec3>& pts) { return CostModel(default_cost(Task::kNn), bounds_of(pts)); }
// The normalised cost of `top` populated with `pts` and expanded, as the pipeline does it.
double expanded_cost(const KdTree& top, const std::vector<Vec3>& pts, const CostModel& cm) {
  KdTree t = expand_leaves_points(populate_points(top, pts), pts, cm, GreedyOptions{});
  return tree_cost(t, cm, pts.size()).normalised;
}
// The greedy top on a subsample of `pts` (what the pipeline's greedy builder makes of 2048 samples).
KdTree sample_top(const std::vector<Vec3>& pts, const CostModel& cm, int depth) {
  std::vector<Vec3> s = subsample(pts, 2048, 11);
  return top_builder(make_request(Task::kNn, Builder::kGreedy))(s, bounds_of(s), cm, depth);
}
// Every pruning of `top`: per inner node, a leaf or its split with any pruning of both children.
std::vector<std::vector<char>> all_prunings(const KdTree& top, uint32_t i = 0) {
  std::vector<char> none(top.nodes.size(), 0);
  if (top.nodes[i].is_leaf()) return {none};
  std::vector<char> here = none;
  here[i] = 1;
  std::vector<std::vector<char>> out{here};
  for (const auto& l : all_prunings(top, i + 1))
    for (const auto& r : all_prunings(top, top.nodes[i].right())) {
      std::vector<char> m(top.nodes.size());
      for (size_t k = 0; k < m.size(); ++k) m[k] = l[k] | r[k];
      out.push_back(m);
    }
  return out;
}
}  // namespace

TEST(CheckTop, CostsAreThoseOfTheExpandedTrees) {
  std::vector<Vec3> pts = cloud(20000);
  CostModel cm = vvh(pts);
  KdTree top = sample_top(pts, cm, 4);
  TopCheck p = check_top_points(top, pts, cm, GreedyOptions{});
  EXPECT_NEAR(p.cost, expanded_cost(p.top, pts, cm), 1e-12 * p.cost);
  EXPECT_NEAR(p.cost_unpruned, expanded_cost(top, pts, cm), 1e-12 * p.cost);
  std::vector<uint32_t> ids(pts.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  KdTree greedy = build_greedy_points(pts, ids, bounds_of(pts), cm, GreedyOptions{});
  EXPECT_NEAR(p.cost_greedy, tree_cost(greedy, cm, pts.size()).normalised, 1e-12 * p.cost);
  EXPECT_LE(p.cost, p.cost_unpruned);
  EXPECT_LE(p.cost, p.cost_greedy);
  // The kept top is populated with the points and keeps the given top's splits from the root.
  EXPECT_EQ(check_structure(p.top), "");
  EXPECT_EQ(p.top.prim_indices.size(), pts.size());
  EXPECT_LE(p.top.nodes.size(), top.nodes.size());
}

TEST(CheckTop, KeepsTheCheapestOfAllPrunings) {
  std::vector<Vec3> pts = cloud(6000);
  CostModel cm = vvh(pts);
  for (int variant = 0; variant < 2; ++variant) {
    KdTree top = variant == 0 ? sample_top(pts, cm, 3) : skewed_top(pts, bounds_of(pts), cm, 3);
    TopCheck p = check_top_points(top, pts, cm, GreedyOptions{});
    std::vector<std::vector<char>> all = all_prunings(top);
    ASSERT_EQ(all.size(), 26u);  // a complete depth-3 top: 1 + (1 + (1 + 1)^2)^2
    std::vector<double> costs;
    for (const auto& m : all) costs.push_back(expanded_cost(prune_at(top, m), pts, cm));
    double best = *std::min_element(costs.begin(), costs.end());
    EXPECT_NEAR(p.cost, best, 1e-12 * best) << variant;
    // The kept top is one of the cheapest (several tie where a split equals the greedy one).
    bool found = false;
    for (size_t k = 0; k < all.size(); ++k)
      found |= costs[k] <= best * (1 + 1e-12) && same_nodes(p.top, populate_points(prune_at(top, all[k]), pts));
    EXPECT_TRUE(found) << variant;
    if (variant == 1) {  // the skewed splits pay nowhere
      EXPECT_GT(p.pruned, 0u);
      EXPECT_LT(p.cost, p.cost_unpruned);
    }
  }
}

TEST(CheckTop, UnderTheSurfaceCostKeepsTheCheapestPruningInThatCost) {
  // With the surface-VVH expansion the check scores every pruning by the surface cost of its
  // expanded tree, the points as the query sample (surface_node_costs): the kept top's cost is
  // the least of the 26 prunings' and that of its own expansion, and it differs from the VVH
  // check's choice at least in the figures.
  std::vector<Vec3> pts = cloud(6000);
  CostModel cm = vvh(pts);
  GreedyOptions surf;
  surf.search = SplitSearch::kSurface;
  surf.min_leaf = kDefaultBucket;
  surf.surface_radius = estimate_query_radius(pts);
  const float r = surf.surface_radius;
  auto surface_cost = [&](const KdTree& top) {
    KdTree t = expand_leaves_points(populate_points(top, pts), pts, cm, surf);
    return surface_node_costs(t, pts, r, cm.params.cost_traversal, cm.params.cost_intersect).cost[0] /
           (cm.params.cost_intersect * double(pts.size()));
  };
  for (int variant = 0; variant < 2; ++variant) {
    KdTree top = variant == 0 ? sample_top(pts, cm, 3) : skewed_top(pts, bounds_of(pts), cm, 3);
    TopCheck p = check_top_points(top, pts, cm, surf);
    std::vector<double> costs;
    for (const auto& m : all_prunings(top)) costs.push_back(surface_cost(prune_at(top, m)));
    const double best = *std::min_element(costs.begin(), costs.end());
    EXPECT_NEAR(p.cost, best, 1e-12 * best) << variant;
    EXPECT_NEAR(p.cost, surface_cost(p.top), 1e-12 * best) << variant;
    EXPECT_NEAR(p.cost_unpruned, surface_cost(top), 1e-12 * best) << variant;
    EXPECT_LE(p.cost, p.cost_greedy);
    EXPECT_NE(p.cost, check_top_points(top, pts, cm, GreedyOptions{}).cost);
  }
}

TEST(SurfaceCost, NodeCostsFollowTheirDefinition) {
  // hits: the queries whose r-ball meets the box, counted directly; C from them bottom-up.
  std::vector<Vec3> pts = cloud(3000);
  const float r = estimate_query_radius(pts);
  KdTree t = build_svh_points(pts, SvhOptions{});
  std::vector<Vec3> queries = subsample(pts, 700, 5);
  SurfaceCosts sc = surface_node_costs(t, queries, r, 1.2, 1.0);
  const auto boxes = t.node_bounds();
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    uint32_t h = 0;
    for (const Vec3& q : queries) h += ball_meets_box(q, r, boxes[i]);
    ASSERT_EQ(sc.hits[i], h) << i;
    const KdNode& nd = t.nodes[i];
    const double want = nd.is_leaf() ? double(nd.count())
                        : h == 0
                            ? 1.2
                            : 1.2 + (sc.hits[i + 1] * sc.cost[i + 1] + sc.hits[nd.right()] * sc.cost[nd.right()]) / h;
    ASSERT_DOUBLE_EQ(sc.cost[i], want) << i;
  }
  EXPECT_EQ(sc.hits[0], queries.size());
  // A ball touching a box at distance exactly r meets it; a hair further does not.
  Bounds b{Vec3(0.0f), Vec3(1.0f)};
  EXPECT_TRUE(ball_meets_box(Vec3(1.5f, 0.5f, 0.5f), 0.5f, b));
  EXPECT_FALSE(ball_meets_box(Vec3(1.5f, 0.5f, 0.5f), 0.49f, b));
  EXPECT_TRUE(ball_meets_box(Vec3(0.5f), 0.0f, b));
}

TEST(CheckTop, TheGreedyBuildersOwnTopIsKeptWhole) {
  // The top four levels of the greedy builder's tree on the same points: below every node the
  // greedy subtree starts with the same split, so each comparison is a tie and the split stays.
  std::vector<Vec3> pts = cloud(20000);
  CostModel cm = vvh(pts);
  std::vector<uint32_t> ids(pts.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  GreedyOptions o;
  o.max_depth = 4;
  KdTree top = build_greedy_points(pts, ids, bounds_of(pts), cm, o);
  TopCheck p = check_top_points(top, pts, cm, GreedyOptions{});
  EXPECT_EQ(p.pruned, 0u);
  EXPECT_EQ(p.top.nodes.size(), top.nodes.size());
  EXPECT_NEAR(p.cost, p.cost_greedy, 1e-12 * p.cost);
  EXPECT_NEAR(p.cost, p.cost_unpruned, 1e-12 * p.cost);
}

TEST(CheckTop, ASubsamplesLeavesArePricedAtTheirExpansion) {
  // scale > 1: the greedy tree of the root, split as the full set would be (count_scale), with its
  // leaves at the fitted expansion cost of scale times their count, normalised by ci scale n.
  std::vector<Vec3> pts = cloud(8000);
  CostModel cm = vvh(pts);
  GreedyOptions fast;
  fast.search = SplitSearch::kFast;
  fast.min_leaf = 16;
  const double scale = 125;
  KdTree top = skewed_top(pts, bounds_of(pts), cm, 3);
  TopCheck p = check_top_points(top, pts, cm, fast, scale);
  std::vector<uint32_t> ids(pts.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  GreedyOptions as_full = fast;
  as_full.count_scale = scale;
  KdTree g = build_greedy_points(pts, ids, bounds_of(pts), cm, as_full);
  CostModel priced = cm;
  priced.params.leaf = LeafTerm::fitted_vvh();
  priced.params.leaf.scale = scale;
  const double want = node_costs(g, priced, &pts)[0] / (cm.params.cost_intersect * double(pts.size()) * scale);
  EXPECT_NEAR(p.cost_greedy, want, 1e-12 * want);
  // A subtree of leaves of 16 points each priced as ci n at scale would cost far more: the
  // expansion term prices what those leaves become, a few ct each.
  EXPECT_LT(p.cost_greedy, node_costs(g, cm)[0] / (cm.params.cost_intersect * double(pts.size())));
  EXPECT_LE(p.cost, p.cost_greedy);
  EXPECT_LE(p.cost, p.cost_unpruned);
  EXPECT_THROW(check_top_points(top, pts, cm, fast, 0.5), InvalidArgument);
  EXPECT_THROW(check_top_points(top, pts, cm, fast, std::nan("")), InvalidArgument);
}

TEST(CheckTop, CountScaleSplitsASubsampleAsTheFullSet) {
  // Points wide in x with an empty slab across the middle of y: binning x alone (a small node's
  // widest axis) cannot see the slab; a node standing for 64K or more points bins every axis.
  std::vector<Vec3> pts;
  Rng rng(5);
  for (int i = 0; i < 4000; ++i) {
    const double y = rng.uniform() < 0.5 ? 0.2 * rng.uniform() : 0.8 + 0.2 * rng.uniform();
    pts.emplace_back(float(4.0 * rng.uniform()), float(y), float(rng.uniform()));
  }
  CostModel cm = vvh(pts);
  std::vector<uint32_t> ids(pts.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  GreedyOptions fast;
  fast.search = SplitSearch::kFast;
  fast.min_leaf = 16;
  EXPECT_EQ(build_greedy_points(pts, ids, bounds_of(pts), cm, fast).nodes[0].axis, 0);
  fast.count_scale = 64;
  EXPECT_EQ(build_greedy_points(pts, ids, bounds_of(pts), cm, fast).nodes[0].axis, 1);
}

TEST(CheckTop, RefusesBadInput) {
  std::vector<Vec3> pts = cloud(1000);
  CostModel cm = vvh(pts);
  EXPECT_THROW(check_top_points(KdTree{}, pts, cm, GreedyOptions{}), InvalidArgument);
  KdTree tri = single_leaf_tree(bounds_of(pts), PrimKind::kTriangles, 0);
  EXPECT_THROW(check_top_points(tri, pts, cm, GreedyOptions{}), InvalidArgument);
  EXPECT_THROW(prune_at(tri, {}), InvalidArgument);
}

TEST(CheckedBuild, ACheckedBuildPrunesAPoorTop) {
  BuildRequest r = make_request(Task::kNn, Builder::kGreedy);
  r.depth = 4;
  r.check = 8000;
  BuildReport checked = run_build_points(cloud(), r, skewed_top);
  EXPECT_GT(checked.check_pruned, 0u);
  EXPECT_LT(checked.check_cost, checked.check_cost_top);
  EXPECT_LE(checked.check_cost, checked.check_cost_greedy);
  r.check = 0;
  BuildReport unchecked = run_build_points(cloud(), r, skewed_top);
  EXPECT_EQ(unchecked.check_pruned, 0u);
  EXPECT_GT(unchecked.final_cost, checked.final_cost);
}

TEST(CheckedBuild, TheCheckOnEveryPointIsTheFinalCost) {
  BuildRequest r = make_request(Task::kNn, Builder::kGreedy);
  r.depth = 4;
  r.check = 1u << 30;  // more than there are points: all of them
  BuildReport all = run_build_points(cloud(), r);
  EXPECT_NEAR(all.check_cost, all.final_cost, 1e-12 * all.final_cost);
  // Nothing to rescale on every point: reported as priced as they stand, though nn asks 'expansion'.
  EXPECT_EQ(r.check_pricing, CheckPricing::kExpansion);
  EXPECT_EQ(all.request.check_pricing, CheckPricing::kSample);
  r.check = 0;
  BuildReport plain = run_build_points(cloud(), r);
  EXPECT_NEAR(all.check_cost_top, plain.final_cost, 1e-12 * plain.final_cost);
  EXPECT_LE(all.final_cost, plain.final_cost);
  BuildReport full = run_build_points(cloud(), make_request(Task::kNn, Builder::kFull));
  EXPECT_NEAR(all.check_cost_greedy, full.final_cost, 1e-12 * full.final_cost);
  EXPECT_LE(all.final_cost, full.final_cost);
}

TEST(CheckedBuild, ARootPrunedIsTheGreedyBuildersTree) {
  // A one-split top at 1/64 of x: the greedy builder alone is cheaper, so the root is pruned and
  // the pipeline builds the greedy builder's tree on all points, bit for bit.
  BuildRequest r = make_request(Task::kNn, Builder::kGreedy);
  r.depth = 1;
  r.check = 1u << 30;
  BuildReport checked = run_build_points(cloud(), r, skewed_top);
  ASSERT_TRUE(checked.check_replaced);
  EXPECT_EQ(checked.check_pruned, 1u);
  BuildReport full = run_build_points(cloud(), make_request(Task::kNn, Builder::kFull));
  EXPECT_TRUE(same_nodes(checked.tree, full.tree));
  EXPECT_EQ(checked.final_cost, full.final_cost);
}

// The rt check (check_top_triangles): on every triangle, the kept top is the cheapest of all the
// prunings of the given one, each priced by its expansion over the triangles, and its costs are
// those of the expanded trees; the pipeline's check on every triangle ends at that minimum.
namespace {
Mesh rt_mesh() { return test::random_triangles(1500, 7, 0.08f); }
double expanded_rt_cost(const KdTree& top, const Mesh& m, const CostModel& cm) {
  KdTree framed = top;
  framed.bounds = m.bounds();
  KdTree t = expand_leaves_triangles(populate_triangles(framed, m), m, cm, GreedyOptions{});
  return tree_cost(t, cm, m.triangle_count()).normalised;
}
}  // namespace

TEST(CheckTopTriangles, KeepsTheCheapestOfAllPruningsAndReportsTheExpandedCosts) {
  const Mesh m = rt_mesh();
  const CostModel cm(default_cost(Task::kRt), m.bounds());
  std::vector<uint32_t> all(m.triangle_count());
  for (size_t i = 0; i < all.size(); ++i) all[i] = uint32_t(i);
  for (int variant = 0; variant < 2; ++variant) {
    std::vector<Vec3> s = rt_top_samples(m, 2048, 3);
    KdTree top = variant == 0 ? top_builder(make_request(Task::kRt, Builder::kGreedy))(s, bounds_of(s), cm, 3)
                              : skewed_top(s, m.bounds(), cm, 3);
    TopCheck p = check_top_triangles(top, m, all, m.bounds(), cm, GreedyOptions{});
    std::vector<double> costs;
    for (const auto& pr : all_prunings(top)) costs.push_back(expanded_rt_cost(prune_at(top, pr), m, cm));
    const double best = *std::min_element(costs.begin(), costs.end());
    EXPECT_NEAR(p.cost, best, 1e-12 * best) << variant;
    EXPECT_NEAR(p.cost, expanded_rt_cost(p.top, m, cm), 1e-12 * best) << variant;
    EXPECT_NEAR(p.cost_unpruned, expanded_rt_cost(top, m, cm), 1e-12 * best) << variant;
    KdTree greedy = build_greedy_triangles(m, all, m.bounds(), cm, GreedyOptions{});
    EXPECT_NEAR(p.cost_greedy, tree_cost(greedy, cm, m.triangle_count()).normalised, 1e-12 * best);
    EXPECT_EQ(p.top.kind, PrimKind::kTriangles);
    if (variant == 1) {  // the skewed splits pay nowhere
      EXPECT_GT(p.pruned, 0u);
      EXPECT_LT(p.cost, p.cost_unpruned);
    }
  }
  EXPECT_THROW(check_top_triangles(KdTree{}, m, all, m.bounds(), cm, GreedyOptions{}), InvalidArgument);
  EXPECT_THROW(check_top_triangles(build_greedy_triangles(m, all, m.bounds(), cm, GreedyOptions{}), m, {}, m.bounds(),
                                   cm, GreedyOptions{}),
               InvalidArgument);
  EXPECT_THROW(check_top_triangles(build_greedy_triangles(m, all, m.bounds(), cm, GreedyOptions{}), m,
                                   {uint32_t(m.triangle_count())}, m.bounds(), cm, GreedyOptions{}),
               InvalidArgument);
}

// scale > 1: the subset's greedy tree from the root stops at buckets of 16 triangles and each of
// its leaves costs the fitted SAH expansion of scale times its triangles (tight box: the leaf's
// triangles clipped to its cell), normalised by ci scale n; the pipeline passes triangles/subset.
TEST(CheckTopTriangles, ASubsetsLeavesArePricedAtTheirExpansion) {
  const Mesh m = rt_mesh();
  const CostModel cm(default_cost(Task::kRt), m.bounds());
  std::vector<uint32_t> all(m.triangle_count());
  for (size_t i = 0; i < all.size(); ++i) all[i] = uint32_t(i);
  std::vector<Vec3> s = rt_top_samples(m, 2048, 3);
  const KdTree top = skewed_top(s, m.bounds(), cm, 3);
  const double scale = 200;
  TopCheck p = check_top_triangles(top, m, all, m.bounds(), cm, GreedyOptions{}, scale);
  GreedyOptions bucketed;
  bucketed.min_leaf = kDefaultBucket;
  const KdTree g = build_greedy_triangles(m, all, m.bounds(), cm, bucketed);
  CostModel priced = cm;
  priced.params.leaf = LeafTerm::fitted_sah();
  priced.params.leaf.scale = scale;
  const double norm = cm.params.cost_intersect * double(m.triangle_count()) * scale;
  const double want = node_costs(g, priced, m)[0] / norm;
  EXPECT_NEAR(p.cost_greedy, want, 1e-12 * want);
  // Priced as they stand the same leaves would cost ci n each at scale: far more.
  EXPECT_LT(p.cost_greedy, node_costs(g, cm)[0] / (cm.params.cost_intersect * double(m.triangle_count())));
  EXPECT_LE(p.cost, p.cost_greedy);
  EXPECT_LE(p.cost, p.cost_unpruned);
  EXPECT_THROW(check_top_triangles(top, m, all, m.bounds(), cm, GreedyOptions{}, 0.5), InvalidArgument);
  // Through the pipeline: a subset of a quarter of the triangles is priced at scale 4 and says so;
  // the check on every triangle has nothing to rescale and is priced as it stands.
  Scene sc;
  sc.mesh = m;
  BuildRequest r = make_request(Task::kRt, Builder::kGreedy);
  EXPECT_EQ(r.check_pricing, CheckPricing::kSample);  // rt's default: measured better (rt_check.md)
  EXPECT_EQ(make_request(Task::kNn, Builder::kGreedy).check_pricing, CheckPricing::kExpansion);
  r.depth = 3;
  r.check = m.triangle_count() / 4;
  r.check_pricing = CheckPricing::kExpansion;
  BuildReport q = run_build(sc, r);
  EXPECT_EQ(q.request.check_pricing, CheckPricing::kExpansion);
  r.check_pricing = CheckPricing::kSample;
  BuildReport qs = run_build(sc, r);
  EXPECT_EQ(qs.request.check_pricing, CheckPricing::kSample);
  EXPECT_NE(q.check_cost_greedy, qs.check_cost_greedy);
  // Under the VVH there is no term for triangles: priced as they stand, and reported so.
  r.cost.kind = CostKind::kVvh;
  r.check_pricing = CheckPricing::kExpansion;
  BuildReport qv = run_build(sc, r);
  EXPECT_EQ(qv.request.check_pricing, CheckPricing::kSample);
  r.check_pricing = CheckPricing::kSample;
  EXPECT_EQ(run_build(sc, r).check_cost_greedy, qv.check_cost_greedy);
}

TEST(CheckedBuild, AnRtCheckOnEveryTriangleIsTheFinalCostAndNeverAboveTheFullBuild) {
  Scene sc;
  sc.mesh = rt_mesh();
  BuildRequest r = make_request(Task::kRt, Builder::kGreedy);
  r.depth = 4;
  r.check = 1u << 30;  // more than there are triangles: all of them
  BuildReport all = run_build(sc, r);
  EXPECT_NEAR(all.check_cost, all.final_cost, 1e-12 * all.final_cost);
  EXPECT_EQ(all.request.check_pricing, CheckPricing::kSample);  // every triangle: priced as they stand
  r.check = 0;
  BuildReport plain = run_build(sc, r);
  EXPECT_NEAR(all.check_cost_top, plain.final_cost, 1e-12 * plain.final_cost);
  EXPECT_LE(all.final_cost, plain.final_cost);
  BuildReport full = run_build(sc, make_request(Task::kRt, Builder::kFull));
  EXPECT_NEAR(all.check_cost_greedy, full.final_cost, 1e-12 * full.final_cost);
  EXPECT_LE(all.final_cost, full.final_cost * (1 + 1e-12));
  // A skewed one-split top: the root is pruned and the tree is the full build's, bit for bit.
  r.depth = 1;
  r.check = 1u << 30;
  BuildReport replaced = run_build(sc, r, skewed_top);
  ASSERT_TRUE(replaced.check_replaced);
  EXPECT_TRUE(same_nodes(replaced.tree, full.tree));
  EXPECT_EQ(replaced.final_cost, full.final_cost);
}

TEST(Populate, EveryPointLandsInTheLeafPointLocationFinds) {
  // populate_points descends groups of points in lockstep, leaves stepping onto themselves; on a
  // pruned top (leaves at depths 0-5) and a count that is no multiple of the group size, every
  // point must land where the one-point descent puts it, in ascending order within its leaf.
  std::vector<Vec3> pts = test::clustered_points(100003, 5);
  BuildRequest req = make_request(Task::kNn, Builder::kGreedy);
  req.depth = 5;
  BuildReport r = run_build_points(pts, req);
  std::vector<char> prune(r.top.nodes.size(), 0);
  for (size_t i = 0; i < prune.size(); i += 5) prune[i] = i > 0 && !r.top.nodes[i].is_leaf();
  const KdTree uneven = prune_at(r.top, prune);
  ASSERT_LT(uneven.leaf_count(), r.top.leaf_count());
  // Whole trees too, whose leaves take the wider ranks (more than 256, more than 65,536 leaves).
  GreedyOptions o;
  o.search = SplitSearch::kFast;
  o.min_leaf = 64;
  const KdTree buckets = build_greedy_points(pts, req.cost, o);
  o.min_leaf = 1;
  const KdTree singles = build_greedy_points(pts, req.cost, o);
  ASSERT_GT(buckets.leaf_count(), 256u);
  ASSERT_LE(buckets.leaf_count(), 65536u);
  ASSERT_GT(singles.leaf_count(), 65536u);
  for (const KdTree* t : std::vector<const KdTree*>{&r.top, &uneven, &buckets, &singles}) {
    std::vector<Bounds> tight;
    const KdTree pop = populate_points(*t, pts, &tight);
    std::vector<uint32_t> seen(pts.size(), 0);
    for (size_t i = 0; i < pop.nodes.size(); ++i) {
      const KdNode& nd = pop.nodes[i];
      if (!nd.is_leaf()) continue;
      Bounds b;
      for (uint32_t j = 0; j < nd.count(); ++j) {
        const uint32_t p = pop.prim_indices[nd.first() + j];
        ASSERT_EQ(locate_leaf(pop, pts[p]), i);
        if (j > 0) {
          ASSERT_LT(pop.prim_indices[nd.first() + j - 1], p);
        }
        ++seen[p];
        b.grow(pts[p]);
      }
      for (int a = 0; a < 3; ++a) EXPECT_TRUE(b.lo[a] == tight[i].lo[a] && b.hi[a] == tight[i].hi[a]);
    }
    EXPECT_TRUE(std::all_of(seen.begin(), seen.end(), [](uint32_t c) { return c == 1; }));
  }
}
