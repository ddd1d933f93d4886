// SPDX-License-Identifier: MIT
// Point queries: k nearest neighbours equal to FLANN's exact search (KDTreeSingleIndex, unlimited
// checks) and to brute force, on trees from every builder (full greedy, greedy top + expansion,
// binned); radius counts equal to brute force; point location returns the leaf's population;
// batches answer as single queries do, searched in spatial order or as given; the spatial order
// equals a plain Morton sort.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

#include <flann/flann.hpp>
#include <nanoflann.hpp>

#include "nkd/core/error.h"
#include "nkd/core/parallel.h"
#include "nkd/geometry/sampling.h"
#include "nkd/io/gltf.h"
#include "nkd/io/scenes.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/populate.h"
#include "nkd/query/point_index.h"
#include "test_support.h"

using namespace nkd;

namespace {
CostParams vvh() {
  CostParams c;
  c.kind = CostKind::kVvh;
  return c;
}

// Greedy top tree of depth 5 on 2048 samples, populated with all points and expanded: the hybrid
// layout the neural builder will produce, with the greedy top in its place.
KdTree hybrid_tree(const std::vector<Vec3>& pts) {
  Bounds world = bounds_of(pts);
  CostModel cm(vvh(), world);
  std::vector<Vec3> s = subsample(pts, std::min<size_t>(2048, pts.size()), 3);
  GreedyOptions top;
  top.max_depth = 5;
  top.complete = true;
  std::vector<uint32_t> ids(s.size());
  for (size_t i = 0; i < ids.size(); ++i) ids[i] = uint32_t(i);
  KdTree t = build_greedy_points(s, ids, bounds_of(s), cm, top);
  return expand_leaves_points(populate_points(t, pts), pts, cm, GreedyOptions());
}

struct FlannExact {
  flann::Matrix<float> data;
  flann::Index<flann::L2_Simple<float>> index;
  explicit FlannExact(const std::vector<Vec3>& pts)
      : data(const_cast<float*>(&pts[0].x), pts.size(), 3), index(data, flann::KDTreeSingleIndexParams(10)) {
    index.buildIndex();
  }
  void knn(const std::vector<Vec3>& qs, int k, std::vector<int>& idx, std::vector<float>& d2) {
    idx.assign(qs.size() * size_t(k), -1);
    d2.assign(qs.size() * size_t(k), 0);
    flann::Matrix<float> q(const_cast<float*>(&qs[0].x), qs.size(), 3);
    flann::Matrix<int> mi(idx.data(), qs.size(), size_t(k));
    flann::Matrix<float> md(d2.data(), qs.size(), size_t(k));
    flann::SearchParams sp(flann::FLANN_CHECKS_UNLIMITED);
    sp.sorted = true;
    index.knnSearch(q, mi, md, size_t(k), sp);
  }
};

// Same neighbour sets up to exact distance ties, distances equal within 1e-6 relative. Our
// order breaks ties by index; FLANN's order among equal distances is its own.
void expect_matches_flann(const PointIndex& ix, const std::vector<Vec3>& pts, const std::vector<Vec3>& qs, int k,
                          FlannExact& fl, const std::string& what) {
  std::vector<uint32_t> idx;
  std::vector<float> d2;
  ix.knn_batch(qs, k, idx, d2);
  std::vector<int> fi;
  std::vector<float> fd;
  fl.knn(qs, k, fi, fd);
  size_t mismatches = 0;
  for (size_t i = 0; i < qs.size() && mismatches < 5; ++i) {
    for (int j = 0; j < k; ++j) {
      size_t o = i * size_t(k) + size_t(j);
      float a = d2[o], b = fd[o];
      bool same = std::abs(a - b) <= 1e-6f * std::max(a, b) + 1e-30f;
      if (!same) {
        ++mismatches;
        ADD_FAILURE() << what << " query " << i << " rank " << j << ": ours " << a << " (" << idx[o] << "), flann " << b
                      << " (" << fi[o] << ")";
      }
      if (same && uint32_t(fi[o]) != idx[o]) {
        // Only an exact tie may reorder: the point FLANN names must be at our distance.
        EXPECT_EQ(distance2(qs[i], pts[size_t(fi[o])]), a) << what << " query " << i << " rank " << j;
      }
    }
  }
}
}  // namespace

TEST(PointIndex, KnnEqualsBruteForceWithTieBreakByIndex) {
  // Quantised coordinates make many exact distance ties.
  auto pts = test::clustered_points(3000, 5);
  for (auto& p : pts) p = glm::round(p * 64.0f) / 64.0f;
  auto qs = test::random_points(300, 6);
  for (size_t i = 0; i < 50; ++i) qs[i] = pts[i * 7];  // queries on data points (distance 0, duplicates)
  for (KdTree t : {build_greedy_points(pts, vvh(), GreedyOptions()), hybrid_tree(pts)}) {
    PointIndex ix(t, pts);
    for (int k : {1, 2, 8, 64}) {
      Neighbor a[kMaxK], b[kMaxK];
      for (const Vec3& q : qs) {
        size_t na = ix.knn(q, k, a), nb = brute_force_knn(pts, q, k, b);
        ASSERT_EQ(na, nb);
        for (size_t j = 0; j < na; ++j) ASSERT_EQ(a[j], b[j]) << "k " << k << " rank " << j;
      }
    }
  }
}

TEST(PointIndex, KnnEqualsFlannExactOnEveryBuilder) {
  auto pts = test::clustered_points(50000, 8);
  auto qs = test::clustered_points(5000, 9);
  FlannExact fl(pts);
  GreedyOptions binned;
  binned.search = SplitSearch::kBinned;
  GreedyOptions fast;
  fast.search = SplitSearch::kFast;
  fast.min_leaf = kDefaultBucket;
  GreedyOptions bucketed;
  bucketed.min_leaf = kDefaultBucket;
  std::pair<const char*, KdTree> trees[] = {{"full greedy", build_greedy_points(pts, vvh(), GreedyOptions())},
                                            {"hybrid", hybrid_tree(pts)},
                                            {"binned", build_greedy_points(pts, vvh(), binned)},
                                            {"fast bucketed", build_greedy_points(pts, vvh(), fast)},
                                            {"exact bucketed", build_greedy_points(pts, vvh(), bucketed)}};
  for (auto& [name, t] : trees) {
    EXPECT_EQ(test::check_point_tree(t, pts), "") << name;
    PointIndex ix(t, pts);
    for (int k : {1, 4, 16, 64})
      expect_matches_flann(ix, pts, qs, k, fl, std::string(name) + " k=" + std::to_string(k));
  }
}

TEST(PointIndex, KnnEqualsFlannOnSharedScenes) {
  // CI size: 100K surface samples and 2K surface queries per scene (the bench checks 1M / 100K).
  std::string dir = shared_scenes_dir();
  if (dir.empty()) GTEST_SKIP() << "../shared/scenes not found (set NKD_SCENES)";
  for (const SceneEntry& e : read_scene_manifest(dir)) {
    if (e.triangles > 400000) continue;  // the large terrains load slowly; the bench covers them
    Scene s = load_gltf(e.path);
    auto pts = sample_surface_area_weighted(s.mesh, 100000, 1);
    auto qs = sample_surface_area_weighted(s.mesh, 2000, 2);
    FlannExact fl(pts);
    PointIndex ix(hybrid_tree(pts), pts);
    expect_matches_flann(ix, pts, qs, 1, fl, e.file + " k=1");
    expect_matches_flann(ix, pts, qs, 8, fl, e.file + " k=8");
  }
}

TEST(PointIndex, RadiusCountsEqualBruteForce) {
  auto pts = test::clustered_points(20000, 11);
  auto qs = test::random_points(400, 12);
  PointIndex ix(hybrid_tree(pts), pts);
  float diag = glm::length(bounds_of(pts).extent());
  for (float frac : {0.0f, 0.001f, 0.01f, 0.05f, 0.2f}) {
    float r = frac * diag;
    std::vector<uint32_t> counts = ix.radius_count_batch(qs, r);
    for (size_t i = 0; i < qs.size(); ++i) {
      ASSERT_EQ(counts[i], brute_force_radius_count(pts, qs[i], r)) << "r " << r << " query " << i;
      std::vector<Neighbor> found;
      ix.radius_search(qs[i], r, found);
      ASSERT_EQ(found.size(), counts[i]);
      for (size_t j = 1; j < found.size(); ++j) ASSERT_TRUE(found[j - 1] < found[j]);
      for (const Neighbor& n : found) ASSERT_LE(n.dist2, r * r);
    }
  }
}

TEST(PointIndex, LocateReturnsTheLeafPopulation) {
  auto pts = test::clustered_points(10000, 13);
  KdTree t = hybrid_tree(pts);
  PointIndex ix(t, pts);
  for (size_t i = 0; i < pts.size(); i += 97) {
    uint32_t leaf = locate_leaf(t, pts[i]);
    EXPECT_EQ(ix.locate(pts[i]), t.nodes[leaf].count());
    // The query point itself is in that leaf.
    bool found = false;
    for (uint32_t j = 0; j < t.nodes[leaf].count(); ++j) found |= t.prim_indices[t.nodes[leaf].first() + j] == i;
    EXPECT_TRUE(found) << i;
  }
}

TEST(PointIndex, BatchesAreThreadCountIndependentAndPadded) {
  auto pts = test::clustered_points(40, 14);
  auto qs = test::random_points(3000, 15);
  PointIndex ix(build_greedy_points(pts, vvh(), GreedyOptions()), pts);
  std::vector<uint32_t> i1, i2;
  std::vector<float> d1, d2;
  set_thread_count(1);
  ix.knn_batch(qs, 64, i1, d1);
  set_thread_count(3);
  ix.knn_batch(qs, 64, i2, d2);
  set_thread_count(0);
  EXPECT_EQ(i1, i2);
  EXPECT_EQ(d1, d2);
  // 40 points, k = 64: the last 24 slots of each row are padding.
  EXPECT_EQ(i1[63], UINT32_MAX);
  EXPECT_TRUE(std::isinf(d1[63]));
  EXPECT_NE(i1[39], UINT32_MAX);
}

TEST(PointIndex, RejectsBadInput) {
  auto pts = test::random_points(100, 16);
  KdTree t = build_greedy_points(pts, vvh(), GreedyOptions());
  PointIndex ix(t, pts);
  Neighbor nb[kMaxK];
  EXPECT_THROW(ix.knn(pts[0], 0, nb), InvalidArgument);
  EXPECT_THROW(ix.knn(pts[0], 65, nb), InvalidArgument);
  std::vector<Vec3> fewer(pts.begin(), pts.begin() + 50);
  EXPECT_THROW(PointIndex(t, fewer), InvalidArgument);
  KdTree tri = t;
  tri.kind = PrimKind::kTriangles;
  EXPECT_THROW(PointIndex(tri, pts), InvalidArgument);
}

// The documented order, computed the plain way: a 30-bit Morton code (x highest, 10 bits per axis
// of the clamped position in the box) bit by bit, then a stable sort by code.
std::vector<uint32_t> reference_spatial_order(const std::vector<Vec3>& qs, const Bounds& box) {
  std::vector<uint32_t> code(qs.size()), ref(qs.size());
  for (size_t i = 0; i < qs.size(); ++i) {
    uint32_t x[3];
    for (int a = 0; a < 3; ++a) {
      float u = (qs[i][a] - box.lo[a]) * (1024.0f / box.extent()[a]);
      x[a] = uint32_t(std::min(1023.0f, std::max(0.0f, u)));
    }
    for (int bit = 9; bit >= 0; --bit)
      for (int a = 0; a < 3; ++a) code[i] = (code[i] << 1) | ((x[a] >> bit) & 1u);
    ref[i] = uint32_t(i);
  }
  std::stable_sort(ref.begin(), ref.end(), [&](uint32_t a, uint32_t b) { return code[a] < code[b]; });
  return ref;
}

// Large batches sort in chunks on the threads: the same documented order at any thread count,
// clustered queries (many equal codes, kept in index order) included.
TEST(PointIndex, SpatialOrderOfLargeBatchesIsTheSameOnAnyThreadCount) {
  auto qs = test::clustered_points(150000, 23);
  const Bounds box = bounds_of(qs);
  const std::vector<uint32_t> ref = reference_spatial_order(qs, box);
  for (int threads : {1, 2, 5}) {
    set_thread_count(threads);
    EXPECT_EQ(spatial_order(qs, box), ref) << threads << " threads";
  }
  set_thread_count(0);
}

TEST(PointIndex, SpatialOrderIsAPermutationAndBatchesAnswerAsSingleQueries) {
  auto pts = test::clustered_points(20000, 17);
  auto qs = test::random_points(6000, 18);   // above the size from which batches search in spatial order
  qs[10] = Vec3(std::nanf(""), 0.0f, 0.0f);  // no position: ordered as a point on a face, answered as before
  qs[11] = Vec3(1e30f, -1e30f, 5.0f);        // far outside the box
  PointIndex ix(build_greedy_points(pts, vvh(), GreedyOptions()), pts);
  std::vector<uint32_t> order = spatial_order(qs, ix.tree().bounds);
  std::vector<uint32_t> sorted = order;
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < sorted.size(); ++i) ASSERT_EQ(sorted[i], i);
  EXPECT_NE(order, sorted) << "random queries should be reordered";
  EXPECT_EQ(order, spatial_order(qs, ix.tree().bounds));
  EXPECT_EQ(order, reference_spatial_order(qs, ix.tree().bounds));
  // Neighbours in the order are near in space: the mean step is far below that of the input order.
  double step_sorted = 0, step_input = 0;
  for (size_t i = 13; i + 1 < qs.size(); ++i) {
    if (order[i] < 12 || order[i - 1] < 12) continue;
    step_sorted += glm::length(qs[order[i]] - qs[order[i - 1]]);
    step_input += glm::length(qs[i] - qs[i - 1]);
  }
  EXPECT_LT(step_sorted, 0.2 * step_input);

  std::vector<uint32_t> idx;
  std::vector<float> d2;
  ix.knn_batch(qs, 3, idx, d2);
  std::vector<uint32_t> counts = ix.radius_count_batch(qs, 0.05f), located = ix.locate_batch(qs);
  // The input order gives the same answers.
  std::vector<uint32_t> idx_in;
  std::vector<float> d2_in;
  ix.knn_batch(qs, 3, idx_in, d2_in, QueryOrder::kInput);
  EXPECT_EQ(idx_in, idx);
  EXPECT_EQ(d2_in, d2);
  EXPECT_EQ(ix.radius_count_batch(qs, 0.05f, QueryOrder::kInput), counts);
  EXPECT_EQ(ix.locate_batch(qs, QueryOrder::kInput), located);
  EXPECT_EQ(parse_query_order("input"), QueryOrder::kInput);
  EXPECT_EQ(parse_query_order(to_string(QueryOrder::kSpatial)), QueryOrder::kSpatial);
  EXPECT_THROW(parse_query_order("morton"), InvalidArgument);
  Neighbor nb[kMaxK];
  for (size_t i = 0; i < qs.size(); ++i) {
    size_t n = ix.knn(qs[i], 3, nb);
    for (size_t j = 0; j < 3; ++j) {
      ASSERT_EQ(idx[i * 3 + j], j < n ? nb[j].index : UINT32_MAX) << "query " << i;
      if (j < n) {
        ASSERT_EQ(d2[i * 3 + j], nb[j].dist2) << "query " << i;
      }
    }
    ASSERT_EQ(counts[i], ix.radius_count(qs[i], 0.05f)) << "query " << i;
    ASSERT_EQ(located[i], ix.locate(qs[i])) << "query " << i;
  }
}
