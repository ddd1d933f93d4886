// SPDX-License-Identifier: MIT
// The top-tree check of the pipeline (BuildRequest::verify): a top worse than the greedy top on
// the same samples is replaced by it, a better or equal one is kept, both costs are reported.
#include <gtest/gtest.h>

#include <functional>

#include "nkd/core/error.h"
#include "nkd/geometry/sampling.h"
#include "nkd/kdtree/pipeline.h"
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
std::vector<Vec3> cloud() { return sample_surface_area_weighted(test::random_triangles(500, 5, 0.05f), 30000, 3); }
}  // namespace

TEST(Verify, ReplacesAWorseTopByTheGreedyTop) {
  BuildRequest r = make_request(Task::kNn, "greedy");
  r.depth = 4;
  BuildReport greedy = run_build_points(cloud(), r);
  r.verify = 8000;
  BuildReport checked = run_build_points(cloud(), r, skewed_top);
  EXPECT_TRUE(checked.verify_replaced);
  EXPECT_GT(checked.verify_cost_top, checked.verify_cost_greedy);
  EXPECT_TRUE(same_nodes(checked.tree, greedy.tree));  // the greedy top's pipeline, bit for bit
  EXPECT_EQ(checked.final_cost, greedy.final_cost);
  r.verify = 0;
  BuildReport unchecked = run_build_points(cloud(), r, skewed_top);
  EXPECT_FALSE(unchecked.verify_replaced);
  EXPECT_GT(unchecked.final_cost, greedy.final_cost);
}

TEST(Verify, KeepsATopNoWorseThanTheGreedyTop) {
  BuildRequest r = make_request(Task::kNn, "greedy");
  r.depth = 4;
  r.verify = 8000;
  BuildReport checked = run_build_points(cloud(), r);  // the greedy top checked against itself
  EXPECT_FALSE(checked.verify_replaced);
  EXPECT_EQ(checked.verify_cost_top, checked.verify_cost_greedy);
  EXPECT_GT(checked.verify_cost_top, 0);
  r.verify = 1u << 30;  // more than there are points: all of them
  BuildReport all = run_build_points(cloud(), r);
  r.verify = 0;
  BuildReport plain = run_build_points(cloud(), r);
  EXPECT_DOUBLE_EQ(all.verify_cost_top, plain.final_cost);  // the check on every point is the final tree
}

TEST(Verify, RtIsRefused) {
  Scene s;
  s.mesh = test::random_triangles(200, 2);
  BuildRequest r = make_request(Task::kRt, "greedy");
  r.verify = 1000;
  EXPECT_THROW(run_build(s, r), InvalidArgument);
}
