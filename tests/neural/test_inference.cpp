// SPDX-License-Identifier: MIT
// Inference (§4.3): greedy inference on the chosen nodes only equals greedy inference read off the
// whole expanded tree; recursive inference gives a tree whose cost on the samples is the forward
// pass's minimum; both are valid trees in the shared layout that populate and expand.
#include <gtest/gtest.h>

#include "nkd/cl/context.h"
#include "nkd/core/error.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/build_greedy.h"
#include "nkd/kdtree/populate.h"
#include "nkd/neural/model.h"
#include "test_support.h"

using namespace nkd;

namespace {
cl::Context* device() { return test::opencl_device(); }

NeuralConfig cfg(bool leaf_option) {
  NeuralConfig c;
  c.depth = 4;
  c.leaf_option = leaf_option;
  c.encoder.hist_bins = 16;
  c.encoder.hidden = {16};
  return c;
}

void expect_same_tree(const KdTree& a, const KdTree& b) {
  ASSERT_EQ(a.nodes.size(), b.nodes.size());
  for (size_t i = 0; i < a.nodes.size(); ++i) {
    EXPECT_EQ(a.nodes[i].axis, b.nodes[i].axis) << i;
    EXPECT_EQ(a.nodes[i].split, b.nodes[i].split) << i;
    EXPECT_EQ(a.nodes[i].a, b.nodes[i].a) << i;
  }
}
}  // namespace

TEST(Inference, GreedyOnChosenNodesEqualsGreedyOnTheExpandedTree) {
  cl::Context* ctx = device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  for (bool leaf : {false, true}) {
    NeuralConfig c = cfg(leaf);
    NeuralCl net(*ctx, c);
    net.set_params(init_params(c, 3));
    auto pts = test::clustered_points(1500, 4);
    Bounds box = bounds_of(pts);
    for (int depth : {1, 3, 4}) {
      KdTree fast = infer_top_tree(net, pts, box, Inference::kGreedy, depth);
      KdTree slow = infer_top_tree(net, pts, box, Inference::kGreedy, depth, true);
      expect_same_tree(fast, slow);
      EXPECT_EQ(check_structure(fast), "");
      if (!leaf) {
        EXPECT_EQ(fast.depth(), depth);
      }
    }
  }
}

// A model on the surface weights (NeuralConfig::surface_radius) chooses greedy axes by them, on the
// chosen nodes as on the whole expanded tree, and so not as the same parameters do on VVH weights.
TEST(Inference, GreedyOnSurfaceWeightsEqualsTheExpandedTreeAndDiffersFromVvh) {
  cl::Context* ctx = device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  auto pts = test::clustered_points(1500, 4);
  Bounds box = bounds_of(pts);
  NeuralConfig vvh = cfg(false), surface = vvh;
  surface.surface_radius = 0.02;
  NeuralCl net_v(*ctx, vvh), net_s(*ctx, surface);
  net_v.set_params(init_params(vvh, 3));
  net_s.set_params(init_params(surface, 3));
  for (int depth : {1, 4}) {
    KdTree fast = infer_top_tree(net_s, pts, box, Inference::kGreedy, depth);
    KdTree slow = infer_top_tree(net_s, pts, box, Inference::kGreedy, depth, true);
    expect_same_tree(fast, slow);
    EXPECT_EQ(check_structure(fast), "");
  }
  const KdTree a = infer_top_tree(net_s, pts, box, Inference::kGreedy, 4);
  const KdTree b = infer_top_tree(net_v, pts, box, Inference::kGreedy, 4);
  size_t differ = 0;
  for (size_t i = 0; i < std::min(a.nodes.size(), b.nodes.size()); ++i) differ += a.nodes[i].axis != b.nodes[i].axis;
  EXPECT_GT(differ, 0u);
  // Recursive inference too: a valid tree from the forward's minimum.
  EXPECT_EQ(check_structure(infer_top_tree(net_s, pts, box, Inference::kRecursive, 4)), "");
}

TEST(Inference, RecursiveTreeCostsTheForwardMinimum) {
  cl::Context* ctx = device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  NeuralConfig c = cfg(true);
  NeuralCl net(*ctx, c);
  net.set_params(init_params(c, 5));
  auto pts = test::clustered_points(2048, 6);
  Bounds box = bounds_of(pts);
  KdTree t = infer_top_tree(net, pts, box, Inference::kRecursive, c.depth);
  ASSERT_EQ(check_structure(t), "");
  // The forward's minimum in root space; the tree's cost on the samples in world space.
  RootTransform rt = RootTransform::fit(box);
  Cloud cloud;
  for (const Vec3& p : pts) {
    Vec3 q = rt.to_root(p);
    cloud.push_back({q.x, q.y, q.z});
  }
  Vec3 lo = rt.to_root(box.lo), hi = rt.to_root(box.hi);
  LossParts lp = net.forward({cloud}, {Box6{lo.x, lo.y, lo.z, hi.x, hi.y, hi.z}});
  CostModel cm(c.cost, box);
  double cost = tree_cost(populate_points(t, pts), cm, pts.size()).normalised;
  EXPECT_NEAR(cost, lp.normalised[0], 1e-3 * lp.normalised[0]);
  // Populated with more points and expanded, it is a valid tree over them.
  auto all = test::clustered_points(20000, 6);
  KdTree full = expand_leaves_points(populate_points(t, all), all, CostModel(c.cost, bounds_of(all)), GreedyOptions());
  EXPECT_EQ(test::check_point_tree(full, all), "");
}

TEST(Inference, DegenerateCloudsGiveValidTrees) {
  cl::Context* ctx = device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  NeuralConfig c = cfg(false);
  NeuralCl net(*ctx, c);
  net.set_params(init_params(c, 7));
  std::vector<std::vector<Vec3>> clouds;
  clouds.push_back(std::vector<Vec3>(500, Vec3(1.5f, -2.0f, 3.0f)));  // all identical
  auto plane = test::random_points(500, 8);
  for (auto& p : plane) p.z = 0.25f;  // flat along z
  clouds.push_back(plane);
  clouds.push_back({Vec3(0.0f)});  // a single point
  auto line = test::random_points(300, 9);
  for (auto& p : line) p.y = p.z = 0.0f;
  clouds.push_back(line);
  for (const auto& pts : clouds)
    for (Inference mode : {Inference::kGreedy, Inference::kRecursive}) {
      KdTree t = infer_top_tree(net, pts, bounds_of(pts), mode, c.depth);
      EXPECT_EQ(check_structure(t), "");
      KdTree p = populate_points(t, pts);
      EXPECT_EQ(test::check_point_tree(p, pts), "");
    }
  EXPECT_THROW(infer_top_tree(net, {}, Bounds(), Inference::kGreedy, 2), InvalidArgument);
  EXPECT_THROW(infer_top_tree(net, clouds[1], bounds_of(clouds[1]), Inference::kGreedy, 9), InvalidArgument);
}

TEST(Inference, TheInferenceForwardEqualsTheTrainingForward) {
  cl::Context* ctx = device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  for (bool fp64 : {false, true}) {
    if (fp64 && !ctx->info().fp64) continue;
    NeuralConfig c = cfg(true);
    NeuralCl net(*ctx, c, fp64);
    net.set_params(init_params(c, 8));
    Cloud cloud;
    for (const Vec3& p : test::clustered_points(1000, 9)) cloud.push_back({p.x, p.y, p.z});
    Box6 root{0, 0, 0, 1, 1, 1};
    LossParts lp = net.forward({cloud}, {root});
    std::vector<LevelArrays> train;
    for (int k = 0; k <= c.depth; ++k) train.push_back(net.level(k, false));
    double normalised = net.forward_inference(cloud, root);
    EXPECT_EQ(normalised, lp.normalised[0]);
    for (int k = 0; k <= c.depth; ++k) {
      LevelArrays a = net.level(k, false);
      EXPECT_EQ(a.count, train[size_t(k)].count) << "level " << k;
      EXPECT_EQ(a.box, train[size_t(k)].box) << "level " << k;
      EXPECT_EQ(a.split, train[size_t(k)].split) << "level " << k;
      EXPECT_EQ(a.option_cost, train[size_t(k)].option_cost) << "level " << k;
    }
    // Nothing to differentiate and no last-level lists after it.
    EXPECT_THROW(net.backward(), InvalidArgument);
    EXPECT_THROW(net.level(c.depth, true), InvalidArgument);
  }
}
