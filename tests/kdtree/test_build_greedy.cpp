// SPDX-License-Identifier: MIT
// Greedy builders: every split equals brute force over all candidates; the presorted fast path
// equals the per-node-sort twin; every tree is valid; binned search never beats exact.
#include <gtest/gtest.h>

#include <algorithm>
#include <functional>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/populate.h"
#include "test_support.h"

using namespace nkd;
using nkd::test::check_point_tree;

namespace {
void to_bounds(const std::vector<Vec3>& p, std::vector<float> lo[3], std::vector<float> hi[3]) {
  for (int a = 0; a < 3; ++a) {
    lo[a].clear();
    for (const Vec3& v : p) lo[a].push_back(v[a]);
    hi[a] = lo[a];
  }
}
CostParams cost_of(CostKind k) {
  CostParams c;
  c.kind = k;
  c.radius = 1e-2;
  return c;
}
// A top tree: the greedy tree over pts split completely to `depth`.
KdTree complete_top(const std::vector<Vec3>& pts, const CostParams& c, int depth,
                    SplitSearch search = SplitSearch::kExact) {
  GreedyOptions o;
  o.search = search;
  o.max_depth = depth;
  o.complete = true;
  return build_greedy_points(pts, c, o);
}
void expect_same_tree(const KdTree& a, const KdTree& b) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].axis, b.nodes[i].axis) << "node " << i;
    EXPECT_EQ(a.nodes[i].split, b.nodes[i].split) << "node " << i;
    EXPECT_EQ(a.nodes[i].count(), b.nodes[i].count()) << "node " << i;
  }
}
}  // namespace

class GreedySplit : public ::testing::TestWithParam<CostKind> {};

TEST_P(GreedySplit, SweepEqualsBruteForceOnPointsPerAxis) {
  for (uint64_t seed = 1; seed <= 40; ++seed) {
    auto pts = seed % 2 ? test::random_points(1 + seed * 3, seed) : test::clustered_points(1 + seed * 3, seed);
    // Quantise some coordinates so ties and duplicates occur.
    if (seed % 3 == 0)
      for (auto& p : pts) p.y = float(int(p.y * 4)) / 4;
    std::vector<float> lo[3], hi[3];
    to_bounds(pts, lo, hi);
    Bounds box = bounds_of(pts);
    box.lo -= Vec3(0.05f);  // some empty space to cut off
    CostModel cm(cost_of(GetParam()), box);
    for (int mask : {1, 2, 4, 7}) {
      SplitChoice s = best_split_exact(lo, hi, box, cm, mask);
      SplitChoice b = best_split_brute_force(lo, hi, box, cm, mask);
      ASSERT_EQ(s.valid(), b.valid()) << "seed " << seed;
      if (!s.valid()) continue;
      EXPECT_EQ(s.axis, b.axis) << "seed " << seed << " mask " << mask;
      EXPECT_EQ(s.pos, b.pos) << "seed " << seed << " mask " << mask;
      EXPECT_EQ(s.cost, b.cost) << "seed " << seed << " mask " << mask;
      EXPECT_EQ(s.nl, b.nl);
      EXPECT_EQ(s.nr, b.nr);
    }
  }
}

TEST_P(GreedySplit, SweepEqualsBruteForceOnTriangles) {
  for (uint64_t seed = 1; seed <= 30; ++seed) {
    Mesh m = test::random_triangles(2 + seed, seed, 0.3f);
    Bounds box{Vec3(0.2f), Vec3(0.8f)};  // triangles cross the box: clipped bounds
    std::vector<float> lo[3], hi[3];
    for (size_t t = 0; t < m.triangle_count(); ++t) {
      Bounds b = m.triangle_bounds(t);
      b.lo = glm::max(b.lo, box.lo);
      b.hi = glm::min(b.hi, box.hi);
      if (b.is_empty()) continue;
      for (int a = 0; a < 3; ++a) lo[a].push_back(b.lo[a]), hi[a].push_back(b.hi[a]);
    }
    CostModel cm(cost_of(GetParam()), box);
    for (int mask : {1, 2, 4, 7}) {
      SplitChoice s = best_split_exact(lo, hi, box, cm, mask);
      SplitChoice b = best_split_brute_force(lo, hi, box, cm, mask);
      ASSERT_EQ(s.valid(), b.valid());
      if (!s.valid()) continue;
      EXPECT_EQ(s.pos, b.pos) << "seed " << seed;
      EXPECT_EQ(s.cost, b.cost) << "seed " << seed;
    }
  }
}

// Bounds on a coarse grid: many equal mins and maxs, planar primitives (lo == hi) on the same
// values, the box's own faces among them. The sweep's counts are brute force's, candidate by
// candidate (the best's position, cost and both counts).
TEST_P(GreedySplit, SweepEqualsBruteForceWithTiesAndPlanarPrimitives) {
  const Bounds box{Vec3(0.0f), Vec3(1.0f)};
  CostModel cm(cost_of(GetParam()), box);
  for (uint64_t seed = 1; seed <= 60; ++seed) {
    Rng rng(seed);
    std::vector<float> lo[3], hi[3];
    const size_t n = 1 + seed % 40;
    for (size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) {
        float u = float(rng.next_u64() % 9) / 8.0f, v = float(rng.next_u64() % 9) / 8.0f;
        if (rng.next_u64() % 3 == 0) v = u;  // planar on this axis
        lo[a].push_back(std::min(u, v));
        hi[a].push_back(std::max(u, v));
      }
    for (int mask : {1, 2, 4, 7}) {
      SplitChoice s = best_split_exact(lo, hi, box, cm, mask);
      SplitChoice b = best_split_brute_force(lo, hi, box, cm, mask);
      ASSERT_EQ(s.valid(), b.valid()) << "seed " << seed;
      if (!s.valid()) continue;
      EXPECT_EQ(s.axis, b.axis) << "seed " << seed;
      EXPECT_EQ(s.pos, b.pos) << "seed " << seed;
      EXPECT_EQ(s.cost, b.cost) << "seed " << seed;
      EXPECT_EQ(s.nl, b.nl) << "seed " << seed;
      EXPECT_EQ(s.nr, b.nr) << "seed " << seed;
    }
  }
}

// The sizes at which the sweep's sorts are radix sorts (64-4,095 values: 8-bit digits; from 4,096:
// 11-bit), over negative and positive values, both zeros, ties on a grid and planar primitives:
// still brute force's candidate, cost and counts.
TEST_P(GreedySplit, SweepEqualsBruteForceAtRadixSortSizes) {
  const Bounds box{Vec3(-1.0f), Vec3(1.0f)};
  CostModel cm(cost_of(GetParam()), box);
  for (size_t n : {size_t(64), size_t(300), size_t(4150)}) {
    Rng rng(n);
    std::vector<float> lo[3], hi[3];
    for (size_t i = 0; i < n; ++i)
      for (int a = 0; a < 3; ++a) {
        auto value = [&] {
          const uint64_t r = rng.next_u64() % 4;
          if (r == 0) return (rng.next_u64() % 2) ? 0.0f : -0.0f;
          if (r == 1) return float(int(rng.next_u64() % 17) - 8) / 8.0f;  // ties on a grid
          return float(rng.uniform() * 2.0 - 1.0);
        };
        float u = value(), v = rng.next_u64() % 5 == 0 ? u : value();
        lo[a].push_back(std::min(u, v));
        hi[a].push_back(std::max(u, v));
      }
    SplitChoice s = best_split_exact(lo, hi, box, cm);
    SplitChoice b = best_split_brute_force(lo, hi, box, cm);
    ASSERT_TRUE(s.valid() && b.valid()) << n;
    EXPECT_EQ(s.axis, b.axis) << n;
    EXPECT_EQ(s.pos, b.pos) << n;
    EXPECT_EQ(s.cost, b.cost) << n;
    EXPECT_EQ(s.nl, b.nl) << n;
    EXPECT_EQ(s.nr, b.nr) << n;
  }
}

// A cluster of equal points at v with empty space above it: the best cut is the float just above
// v (every point of the cluster left), for v negative, zero (either sign) and positive, as
// std::nextafter gives it, the denormal above zero included.
TEST_P(GreedySplit, BestCutIsTheFloatJustAboveACluster) {
  for (float v : {-0.5f, -1e-30f, -0.0f, 0.0f, 1e-30f, 0.25f}) {
    // One point a little below the cluster, the box reaching far above it.
    const Bounds box{Vec3(v - 0.002f, -1.0f, -1.0f), Vec3(v + 1.0f, 1.0f, 1.0f)};
    CostModel cm(cost_of(GetParam()), box);
    std::vector<float> lo[3], hi[3];
    for (int i = 0; i < 200; ++i)
      for (int a = 0; a < 3; ++a) {
        const float x = a == 0 ? (i < 199 ? v : v - 0.001f) : 0.1f * float(i % 7) - 0.3f;
        lo[a].push_back(x), hi[a].push_back(x);
      }
    SplitChoice s = best_split_exact(lo, hi, box, cm, 1);
    SplitChoice b = best_split_brute_force(lo, hi, box, cm, 1);
    ASSERT_TRUE(s.valid()) << v;
    EXPECT_EQ(s.pos, std::nextafter(v, INFINITY)) << v;
    EXPECT_EQ(s.pos, b.pos) << v;
    EXPECT_EQ(s.nl, 200u) << v;
    EXPECT_EQ(s.nr, 0u) << v;
  }
}

TEST_P(GreedySplit, BinnedNeverBeatsExact) {
  for (uint64_t seed = 1; seed <= 20; ++seed) {
    auto pts = test::clustered_points(200, seed);
    std::vector<float> lo[3], hi[3];
    to_bounds(pts, lo, hi);
    Bounds box = bounds_of(pts);
    CostModel cm(cost_of(GetParam()), box);
    SplitChoice e = best_split_exact(lo, hi, box, cm);
    for (int bins : {12, 32, 256}) {
      SplitChoice b = best_split_binned(lo, hi, box, cm, bins);
      ASSERT_TRUE(b.valid());
      EXPECT_GE(b.cost, e.cost);
      uint32_t nl, nr;
      count_sides(lo[b.axis], hi[b.axis], b.pos, nl, nr);
      EXPECT_EQ(nl, b.nl) << "binned counts must follow the layout rule";
      EXPECT_EQ(nr, b.nr);
    }
  }
}

INSTANTIATE_TEST_SUITE_P(Costs, GreedySplit, ::testing::Values(CostKind::kSah, CostKind::kVvh),
                         [](const auto& i) { return std::string(to_string(i.param)); });

TEST(GreedyBuilder, FastPointBuildersEqualListBuilder) {
  for (SplitSearch search : {SplitSearch::kExact, SplitSearch::kBinned})
    for (CostKind k : {CostKind::kSah, CostKind::kVvh}) {
      for (uint64_t seed = 1; seed <= 4; ++seed) {
        auto pts = test::clustered_points(3000, seed);
        GreedyOptions fast, slow;
        fast.search = slow.search = search;
        fast.bins = slow.bins = int(12 + 40 * seed);
        slow.presorted = false;
        KdTree a = build_greedy_points(pts, cost_of(k), fast);
        KdTree b = build_greedy_points(pts, cost_of(k), slow);
        expect_same_tree(a, b);
        EXPECT_EQ(check_point_tree(a, pts), "");
      }
    }
}

TEST(GreedyBuilder, EveryTreeIsValid) {
  for (CostKind k : {CostKind::kSah, CostKind::kVvh})
    for (SplitSearch s : {SplitSearch::kExact, SplitSearch::kBinned, SplitSearch::kFast}) {
      auto pts = test::clustered_points(5000, 7);
      GreedyOptions o;
      o.search = s;
      KdTree t = build_greedy_points(pts, cost_of(k), o);
      EXPECT_EQ(check_point_tree(t, pts), "");
      EXPECT_GT(t.leaf_count(), 1u);
    }
}

// node_prim_ranges: every node's range is exactly the indices of its leaves (checked as sets
// against a walk), empty leaves anywhere are skipped, and a tree whose leaves are out of pre-order
// is refused rather than given another node's points.
TEST(KdTreeLayout, NodePrimRangesCoverEachNodesLeaves) {
  auto pts = test::clustered_points(3000, 5);
  const KdTree t = complete_top(pts, cost_of(CostKind::kVvh), 5);  // complete: empty leaves likely
  const std::vector<PrimRange> r = node_prim_ranges(t);
  ASSERT_EQ(r.size(), t.nodes.size());
  std::function<void(uint32_t, std::vector<uint32_t>&)> leaves = [&](uint32_t i, std::vector<uint32_t>& out) {
    const KdNode& nd = t.nodes[i];
    if (nd.is_leaf()) {
      out.insert(out.end(), t.prim_indices.begin() + nd.first(), t.prim_indices.begin() + nd.first() + nd.count());
      return;
    }
    leaves(i + 1, out);
    leaves(nd.right(), out);
  };
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    std::vector<uint32_t> want, got(t.prim_indices.begin() + r[i].begin, t.prim_indices.begin() + r[i].end);
    leaves(uint32_t(i), want);
    std::sort(want.begin(), want.end());
    std::sort(got.begin(), got.end());
    EXPECT_EQ(got, want) << "node " << i;
  }
  EXPECT_EQ(r[0].size(), pts.size());
  // Root, left leaf (2 points), right inner with an empty leaf whose first index is stale (99)
  // and a leaf of 3: the empty leaf is skipped.
  KdTree h;
  h.prim_indices = {0, 1, 2, 3, 4};
  h.nodes.resize(5);
  h.nodes[0] = {0.5f, 0, 2, 0};
  h.nodes[1] = {0, KdNode::kLeaf, 0, 2};
  h.nodes[2] = {0.7f, 0, 4, 0};
  h.nodes[3] = {0, KdNode::kLeaf, 99, 0};
  h.nodes[4] = {0, KdNode::kLeaf, 2, 3};
  const auto hr = node_prim_ranges(h);
  EXPECT_EQ(hr[2].begin, 2u);
  EXPECT_EQ(hr[2].end, 5u);
  EXPECT_EQ(hr[0].begin, 0u);
  EXPECT_EQ(hr[0].end, 5u);
  h.nodes[1] = {0, KdNode::kLeaf, 3, 2};  // [3, 5) and [2, 5) overlap: not the pre-order layout
  EXPECT_THROW(node_prim_ranges(h), InvalidArgument);
}

// The fast search on large inputs: sampled nodes, the two-buffer partition and forks all run.
TEST(FastBuilder, LargeTreesAreValidBucketedAndIndependentOfThreads) {
  auto pts = test::clustered_points(300000, 21);
  GreedyOptions o;
  o.search = SplitSearch::kFast;
  o.min_leaf = kDefaultBucket;
  set_thread_count(1);
  KdTree one = build_greedy_points(pts, cost_of(CostKind::kVvh), o);
  set_thread_count(2);
  KdTree two = build_greedy_points(pts, cost_of(CostKind::kVvh), o);
  set_thread_count(0);
  expect_same_tree(one, two);
  EXPECT_EQ(check_point_tree(one, pts), "");
  // Nodes of at most the bucket are leaves, so no leaf's parent holds kDefaultBucket or fewer.
  std::vector<uint32_t> count(one.nodes.size(), 0);
  for (size_t i = one.nodes.size(); i-- > 0;)
    count[i] = one.nodes[i].is_leaf() ? one.nodes[i].count() : count[i + 1] + count[one.nodes[i].right()];
  for (size_t i = 0; i < one.nodes.size(); ++i)
    if (!one.nodes[i].is_leaf()) {
      EXPECT_GT(count[i], kDefaultBucket) << "node " << i;
    }
}

// The bucketed exact tree is the one-point-per-leaf tree with every subtree of at most B points
// collapsed into a leaf (what the search used to do after the build): the same splits above, the
// same points in each leaf. So its query times are the old search tree's.
TEST(Bucket, ExactBucketedTreeIsTheUnbucketedTreeCollapsed) {
  auto pts = test::clustered_points(20000, 17);
  GreedyOptions one, bucket;
  bucket.min_leaf = kDefaultBucket;
  KdTree a = build_greedy_points(pts, cost_of(CostKind::kVvh), one);
  KdTree b = build_greedy_points(pts, cost_of(CostKind::kVvh), bucket);
  std::vector<uint32_t> size(a.nodes.size(), 0);
  for (size_t i = a.nodes.size(); i-- > 0;)
    size[i] = a.nodes[i].is_leaf() ? a.nodes[i].count() : size[i + 1] + size[a.nodes[i].right()];
  // Walk both in pre-order; a's subtree collapses where it holds at most the bucket.
  size_t j = 0;
  std::vector<uint32_t> stack = {0};
  std::vector<uint32_t> ids_a, ids_b;
  while (!stack.empty()) {
    uint32_t i = stack.back();
    stack.pop_back();
    ASSERT_LT(j, b.nodes.size());
    const KdNode& nb = b.nodes[j++];
    if (a.nodes[i].is_leaf() || size[i] <= kDefaultBucket) {
      ASSERT_TRUE(nb.is_leaf()) << "node " << i;
      ASSERT_EQ(nb.count(), size[i]);
      // The leaf's points: a's subtree range against b's leaf range, as sets.
      uint32_t lo = UINT32_MAX, hi = 0;
      std::vector<uint32_t> st = {i};
      while (!st.empty()) {
        uint32_t k = st.back();
        st.pop_back();
        if (a.nodes[k].is_leaf()) {
          if (a.nodes[k].count())
            lo = std::min(lo, a.nodes[k].first()), hi = std::max(hi, a.nodes[k].first() + a.nodes[k].count());
        } else {
          st.push_back(a.nodes[k].right());
          st.push_back(k + 1);
        }
      }
      ids_a.assign(a.prim_indices.begin() + (size[i] ? lo : 0), a.prim_indices.begin() + (size[i] ? hi : 0));
      ids_b.assign(b.prim_indices.begin() + nb.first(), b.prim_indices.begin() + nb.first() + nb.count());
      std::sort(ids_a.begin(), ids_a.end());
      std::sort(ids_b.begin(), ids_b.end());
      ASSERT_EQ(ids_a, ids_b) << "node " << i;
      continue;
    }
    ASSERT_FALSE(nb.is_leaf()) << "node " << i;
    EXPECT_EQ(nb.axis, a.nodes[i].axis);
    EXPECT_EQ(nb.split, a.nodes[i].split);
    stack.push_back(a.nodes[i].right());
    stack.push_back(i + 1);
  }
  EXPECT_EQ(j, b.nodes.size());
}

// Its cost stays near the exact sweeps' (measured 0.79-1.05x on the shared scenes' samples).
TEST(FastBuilder, CostWithinTenPercentOfExactSweeps) {
  for (uint64_t seed : {3u, 4u}) {
    auto pts = test::clustered_points(100000, seed);
    GreedyOptions fast, exact;
    fast.search = SplitSearch::kFast;
    fast.min_leaf = exact.min_leaf = kDefaultBucket;
    KdTree a = build_greedy_points(pts, cost_of(CostKind::kVvh), fast);
    KdTree b = build_greedy_points(pts, cost_of(CostKind::kVvh), exact);
    CostModel cm(cost_of(CostKind::kVvh), bounds_of(pts));
    double ca = tree_cost(a, cm, pts.size()).cost, cb = tree_cost(b, cm, pts.size()).cost;
    EXPECT_LT(ca, 1.10 * cb) << "seed " << seed;
  }
}

TEST(GreedyBuilder, SplitsOnlyWhenItPays) {
  auto pts = test::random_points(2000, 3);
  GreedyOptions o;
  KdTree t = build_greedy_points(pts, cost_of(CostKind::kSah), o);
  CostModel cm(cost_of(CostKind::kSah), t.bounds);
  // Each inner node's local split cost is below its leaf cost (greedy termination).
  auto boxes = t.node_bounds();
  std::vector<uint32_t> count(t.nodes.size(), 0);
  for (size_t i = t.nodes.size(); i-- > 0;)
    count[i] = t.nodes[i].is_leaf() ? t.nodes[i].count() : count[i + 1] + count[t.nodes[i].right()];
  for (size_t i = 0; i < t.nodes.size(); ++i) {
    const KdNode& n = t.nodes[i];
    if (n.is_leaf()) continue;
    double c = cm.split_cost(boxes[i], cm.measure(boxes[i]), int(n.axis), n.split, count[i + 1], count[n.right()]);
    EXPECT_LT(c, cm.leaf_cost(count[i]));
  }
}

TEST(GreedyBuilder, DepthAndLeafSizeLimits) {
  auto pts = test::random_points(4000, 5);
  GreedyOptions o;
  o.max_depth = 5;
  KdTree t = build_greedy_points(pts, cost_of(CostKind::kVvh), o);
  EXPECT_LE(t.depth(), 5);
  o.max_depth = 48;
  o.min_leaf = 64;
  t = build_greedy_points(pts, cost_of(CostKind::kVvh), o);
  for (const KdNode& n : t.nodes)
    if (n.is_leaf()) {
      EXPECT_LE(n.count(), 200u);
    }
  o.complete = true;
  o.max_depth = 4;
  t = build_greedy_points(pts, cost_of(CostKind::kVvh), o);
  EXPECT_EQ(t.leaf_count(), 16u);
  EXPECT_EQ(t.depth(), 4);
}

TEST(GreedyBuilder, TrianglesCoverEveryTriangleAndLeafBoxesTouchTheirTriangles) {
  Mesh m = test::random_triangles(3000, 11, 0.08f);
  for (SplitSearch s : {SplitSearch::kExact, SplitSearch::kBinned, SplitSearch::kFast}) {
    GreedyOptions o;
    o.search = s;
    KdTree t = build_greedy_triangles(m, cost_of(CostKind::kSah), o);
    EXPECT_EQ(check_structure(t), "");
    std::vector<int> seen(m.triangle_count(), 0);
    auto boxes = t.node_bounds();
    for (size_t i = 0; i < t.nodes.size(); ++i) {
      if (!t.nodes[i].is_leaf()) continue;
      for (uint32_t k = 0; k < t.nodes[i].count(); ++k) {
        uint32_t id = t.prim_indices[t.nodes[i].first() + k];
        ++seen[id];
        Bounds tb = m.triangle_bounds(id);
        for (int a = 0; a < 3; ++a) {
          EXPECT_LE(tb.lo[a], boxes[i].hi[a]);
          EXPECT_GE(tb.hi[a], boxes[i].lo[a]);
        }
      }
    }
    for (int c : seen) EXPECT_GE(c, 1);
    // The tree is the one populate_triangles reproduces from its own splits.
    KdTree p = populate_triangles(t, m);
    EXPECT_EQ(p.prim_indices.size(), t.prim_indices.size());
  }
}

TEST(GreedyBuilder, ExpansionOfATopTreeIsValidAndHasTheTopAsPrefix) {
  auto pts = test::clustered_points(20000, 9);
  CostParams c = cost_of(CostKind::kVvh);
  KdTree t = complete_top(pts, c, 3);
  CostModel cm(c, t.bounds);
  KdTree full = expand_leaves_points(t, pts, cm, GreedyOptions());
  EXPECT_EQ(check_point_tree(full, pts), "");
  EXPECT_EQ(full.nodes[0].split, t.nodes[0].split);
  // Expanding a greedy top tree with the greedy builder gives the full greedy tree.
  GreedyOptions whole;
  KdTree ref = build_greedy_points(pts, c, whole);
  KdTree top_only = build_greedy_points(pts, c, [] {
    GreedyOptions o;
    o.max_depth = 3;
    return o;
  }());
  KdTree again = expand_leaves_points(top_only, pts, cm, whole);
  expect_same_tree(again, ref);
}

TEST(GreedyBuilder, SameTreeForAnyThreadCount) {
  auto pts = test::clustered_points(200000, 13);
  set_thread_count(1);
  KdTree a = build_greedy_points(pts, cost_of(CostKind::kVvh), GreedyOptions());
  set_thread_count(4);
  KdTree b = build_greedy_points(pts, cost_of(CostKind::kVvh), GreedyOptions());
  set_thread_count(0);
  expect_same_tree(a, b);
  EXPECT_EQ(a.prim_indices, b.prim_indices);
}

namespace {
// The fast expansion three ways: on populate's records, on records it gathers itself, and leaf by
// leaf through build_greedy_points (each leaf its own build, its ids appended): one tree, one
// reference list, and the records are the points in reference order.
TEST(FastExpansion, PopulateRecordsGatheredRecordsAndPerLeafBuildsAgree) {
  auto pts = test::clustered_points(150000, 21);
  CostParams c = cost_of(CostKind::kVvh);
  const KdTree top = complete_top(pts, c, 4, SplitSearch::kFast);
  PointRecords records;
  std::vector<Bounds> tight;
  const KdTree pop = populate_points(top, pts, &tight, &records);
  ASSERT_EQ(records.size(), pts.size());
  for (size_t i = 0; i < pts.size(); i += 97) {
    const uint32_t id = pop.prim_indices[i];
    EXPECT_EQ(records[i].id, id);
    EXPECT_EQ(records[i].c[0], pts[id].x);
    EXPECT_EQ(records[i].c[1], pts[id].y);
    EXPECT_EQ(records[i].c[2], pts[id].z);
  }
  const KdTree plain = populate_points(top, pts);
  EXPECT_EQ(plain.prim_indices, pop.prim_indices);
  EXPECT_EQ(plain.bounds.lo, pop.bounds.lo);
  EXPECT_EQ(plain.bounds.hi, pop.bounds.hi);
  CostModel cm(c, pop.bounds);
  GreedyOptions fast;
  fast.search = SplitSearch::kFast;
  fast.min_leaf = kDefaultBucket;
  const KdTree from_records = expand_leaves_points(pop, pts, cm, fast, &records);
  const KdTree gathered = expand_leaves_points(pop, pts, cm, fast);
  expect_same_tree(from_records, gathered);
  EXPECT_EQ(from_records.prim_indices, gathered.prim_indices);
  EXPECT_EQ(check_point_tree(from_records, pts), "");
  // Leaf by leaf, through the public per-build entry (the path a non-tiling top takes).
  auto boxes = pop.node_bounds();
  auto depths = pop.node_depths();
  std::vector<uint32_t> ids;
  size_t leaves = 0;
  for (size_t i = 0; i < pop.nodes.size(); ++i) {
    const KdNode& l = pop.nodes[i];
    if (!l.is_leaf()) continue;
    ++leaves;
    GreedyOptions o = fast;
    o.max_depth = fast.max_depth - depths[i];
    const std::vector<uint32_t> mine(pop.prim_indices.begin() + l.first(),
                                     pop.prim_indices.begin() + l.first() + l.count());
    const KdTree sub = build_greedy_points(pts, mine, boxes[i], cm, o);
    ids.insert(ids.end(), sub.prim_indices.begin(), sub.prim_indices.end());
  }
  EXPECT_EQ(leaves, 16u);
  EXPECT_EQ(ids, from_records.prim_indices);
}

// A top whose leaves do not list their references in one pre-order run (here: the same points
// listed in two orders) is expanded leaf by leaf, not on shared ranges, and stays valid.
TEST(FastExpansion, TopWithoutTilingLeavesIsExpandedLeafByLeaf) {
  auto pts = test::clustered_points(40000, 5);
  CostParams c = cost_of(CostKind::kVvh);
  KdTree top = populate_points(complete_top(pts, c, 1), pts);
  ASSERT_EQ(top.nodes.size(), 3u);
  // The right leaf's range moved in front of the left one's.
  std::vector<uint32_t> left(top.prim_indices.begin(), top.prim_indices.begin() + top.nodes[1].count());
  std::vector<uint32_t> right(top.prim_indices.begin() + top.nodes[1].count(), top.prim_indices.end());
  top.prim_indices = right;
  top.prim_indices.insert(top.prim_indices.end(), left.begin(), left.end());
  top.nodes[2].a = 0;
  top.nodes[1].a = uint32_t(right.size());
  CostModel cm(c, top.bounds);
  GreedyOptions fast;
  fast.search = SplitSearch::kFast;
  fast.min_leaf = kDefaultBucket;
  const KdTree t = expand_leaves_points(top, pts, cm, fast);
  EXPECT_EQ(check_point_tree(t, pts), "");
}
}  // namespace
