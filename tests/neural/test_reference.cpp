// SPDX-License-Identifier: MIT
// The CPU reference of the neural builder against finite differences (double, STYLE §4 tolerances)
// and closed forms: encoder parameters (both architectures), the recursive cost wrt the split
// parameters lambda (Eq. 14; counts held, hard min), the full chain to the parameters at depth 1,
// the soft-min weights, the replacement count gradient, the bound penalty and Adam.
#include <gtest/gtest.h>

#include <cmath>
#include <limits>
#include <random>

#include "neural_ref.h"
#include "nkd/core/rng.h"
#include "nkd/kdtree/build_svh.h"
#include "op_cases.h"
#include "test_support.h"

using namespace nkd;
using namespace nkd::ref;

namespace {

bool close(double g, double fd) { return std::abs(g - fd) <= 1e-5 + 1e-3 * std::abs(fd); }

std::vector<double> he_init(const EncoderConfig& c, uint64_t seed) {
  return ref::cases::encoder_params(c, seed, 0.1, 0.01);
}

std::vector<std::array<double, 3>> cloud(size_t m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 0.12);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::array<double, 3>> p(m);
  for (size_t i = 0; i < m; ++i) {
    double cx = i % 3 == 0 ? 0.3 : 0.7;  // two clusters, anisotropic
    p[i] = {std::clamp(cx + g(rng), 0.0, 1.0), std::clamp(0.5 + 0.5 * g(rng), 0.0, 1.0), u(rng) * 0.4};
  }
  return p;
}

Box bounds(const std::vector<std::array<double, 3>>& p) {
  Box b{1e30, 1e30, 1e30, -1e30, -1e30, -1e30};
  for (const auto& q : p)
    for (size_t a = 0; a < 3; ++a) b[a] = std::min(b[a], q[a]), b[3 + a] = std::max(b[3 + a], q[a]);
  return b;
}

using Context = std::vector<std::array<double, 4>>;

double encoder_loss(const EncoderConfig& c, const std::vector<double>& p, const std::vector<std::vector<double>>& rows,
                    const std::vector<double>& w, const Context* ctx) {
  std::vector<double> out;
  EncoderCache cache;
  encoder_rows_forward(c, p.data(), rows, out, cache, ctx);
  double s = 0;
  for (size_t r = 0; r < out.size(); ++r) s += w[r] * out[r];
  return s;
}

void check_encoder(const EncoderConfig& c) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::vector<double>> rows(7);
  for (size_t r = 0; r < rows.size(); ++r)
    for (size_t j = 0; j < 5 + 3 * r; ++j) rows[r].push_back(u(rng));
  rows[2].clear();  // an empty node
  std::vector<double> w(rows.size());
  for (double& x : w) x = u(rng) - 0.5;
  if (c.arch == EncoderArch::kPaper) w[2] = 0;  // the mean of no points is not defined; such rows are masked
  Context ctx(rows.size());
  for (auto& q : ctx)
    for (double& x : q) x = u(rng) - 0.3;
  const Context* cp = c.context ? &ctx : nullptr;
  std::vector<double> p = he_init(c, 5), grad(p.size(), 0.0), out;
  EncoderCache cache;
  encoder_rows_forward(c, p.data(), rows, out, cache, cp);
  encoder_rows_backward(c, p.data(), cache, w, grad.data());
  size_t bad = 0;
  for (size_t i = 0; i < p.size(); ++i) {
    double h = 1e-6 * std::max(1.0, std::abs(p[i]));
    std::vector<double> a = p, b = p;
    a[i] += h;
    b[i] -= h;
    double fd = (encoder_loss(c, a, rows, w, cp) - encoder_loss(c, b, rows, w, cp)) / (2 * h);
    if (!close(grad[i], fd) && bad++ < 5)
      ADD_FAILURE() << to_string(c.arch) << " param " << i << ": " << grad[i] << " vs " << fd;
  }
  EXPECT_EQ(bad, 0u);
}

NeuralConfig small_config(CostKind kind, int depth) {
  NeuralConfig c;
  c.depth = depth;
  c.cost.kind = kind;
  c.cost.radius = 1e-2;
  c.softmin_t = 1e-9;  // hard min, so finite differences of the forward apply
  c.count_gradient = CountGradient::kNone;
  c.encoder.hist_bins = 8;
  c.encoder.hidden = {6, 5};
  return c;
}

}  // namespace

TEST(EncoderReference, CompactBackwardMatchesFiniteDifferences) {
  EncoderConfig c;
  c.hist_bins = 8;
  c.hidden = {6, 5};
  check_encoder(c);
}

TEST(EncoderReference, CompactWithContextBackwardMatchesFiniteDifferences) {
  EncoderConfig c;
  c.hist_bins = 8;
  c.hidden = {6, 5};
  c.context = true;
  EXPECT_EQ(c.summary_width(), 12);
  check_encoder(c);
}

TEST(EncoderReference, ContextInputsClosedForm) {
  // Box [0, 4] x [0, 1] x [0, 16], points in [1, 3] along x: a quarter of empty space each side;
  // y is 1/4 of x (log2 -2 -> -0.25), z is 4x (log2 2 -> 0.25).
  Box box{0, 0, 0, 4, 1, 16}, tight{1, 0.5, 2, 3, 1, 10};
  auto x = context_inputs(box, tight, 0);
  EXPECT_NEAR(x[0], 0.25, 1e-12);
  EXPECT_NEAR(x[1], 0.25, 1e-12);
  EXPECT_NEAR(x[2], -0.25, 1e-9);
  EXPECT_NEAR(x[3], 0.25, 1e-9);
  auto z = context_inputs(box, tight, 2);
  EXPECT_NEAR(z[0], 2.0 / 16, 1e-12);
  EXPECT_NEAR(z[1], 6.0 / 16, 1e-12);
  EXPECT_NEAR(z[2], -0.5, 1e-9);   // y: log2(1/16) = -4
  EXPECT_NEAR(z[3], -0.25, 1e-9);  // x: log2(4/16) = -2
}

TEST(EncoderReference, PaperBackwardMatchesFiniteDifferences) {
  EncoderConfig c;
  c.arch = EncoderArch::kPaper;
  c.point_widths = {4, 5};
  c.hidden = {6, 3};
  check_encoder(c);
}

TEST(EncoderReference, PaperArchitectureHas58113Parameters) {
  EXPECT_EQ(NeuralConfig::paper_architecture().encoder.parameter_count(), 58113u);
  EncoderConfig compact;
  EXPECT_EQ(compact.parameter_count(), size_t(32 * 32 + 32 + 32 * 32 + 32 + 32 + 1));  // 2145
}

class TreeReference : public ::testing::TestWithParam<std::tuple<CostKind, int, bool>> {};

namespace {
// dC/dlambda of the backward against central differences of the forward, wherever no point
// crosses a plane (the counts constant).
void check_lambda_fd(const NeuralConfig& cfg) {
  const int depth = cfg.depth;
  auto pts = cloud(64, 11);
  Box root = bounds(pts);
  auto lam = test::random_lambdas(depth, 0.2, 0.8, 13);  // splits inside their boxes, away from the clamp
  ExpandedTree t = tree_forward(cfg, pts, root, {}, &lam);
  tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
  size_t checked = 0, bad = 0;
  for (int k = 0; k < depth; ++k)
    for (size_t i = 0; i < lam[size_t(k)].size(); ++i) {
      const Level& L = t.levels[size_t(k)];
      size_t n = i / 3, a = i % 3;
      if (L.count[n] == 0) continue;
      double ext = L.box[n * 6 + 3 + a] - L.box[n * 6 + a];
      double g = L.grad_split[i] * ext;  // dC/dlambda = dC/db * ext
      double h = 1e-6;
      auto cost_at = [&](double v) {
        auto l2 = lam;
        l2[size_t(k)][i] = v;
        ExpandedTree t2 = tree_forward(cfg, pts, root, {}, &l2);
        // The finite difference is valid only if no point crossed a plane (counts constant).
        for (size_t q = 0; q < t2.levels.size(); ++q)
          if (t2.levels[q].count != t.levels[q].count) return std::nan("");
        return t2.root_cost;
      };
      double fd = (cost_at(lam[size_t(k)][i] + h) - cost_at(lam[size_t(k)][i] - h)) / (2 * h);
      if (std::isnan(fd)) continue;
      ++checked;
      if (!close(g, fd) && bad++ < 5)
        ADD_FAILURE() << "level " << k << " node " << n << " axis " << a << ": " << g << " vs " << fd;
    }
  EXPECT_EQ(bad, 0u);
  EXPECT_GT(checked, size_t(depth));
}
}  // namespace

TEST_P(TreeReference, CostBackwardMatchesFiniteDifferencesInLambda) {
  auto [kind, depth, leaf_option] = GetParam();
  NeuralConfig cfg = small_config(kind, depth);
  cfg.leaf_option = leaf_option;
  check_lambda_fd(cfg);
}

// The expansion leaf term's value and derivatives (leaf_term.h) against central differences in n
// and in each of the cell's 6 coordinates, on random cells and tight boxes, in both of its
// branches (the leaf that stays one, ci N, and the expansion).
TEST(LeafTerm, DerivativesMatchFiniteDifferences) {
  for (bool area : {false, true}) {  // the VVH term and the SAH's area term
  LeafTerm t = area ? LeafTerm::fitted_sah() : LeafTerm::fitted_vvh();
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  size_t both[2] = {0, 0};
  for (int trial = 0; trial < 200; ++trial) {
    t.scale = trial % 2 ? 1.0 : 300.0;
    const double r = area ? 0.0 : 1e-3, n = 1 + 40 * u(rng);
    double box[6], tight[6];
    for (int a = 0; a < 3; ++a) {
      box[a] = -u(rng), box[3 + a] = 0.2 + u(rng);
      tight[a] = box[a] + 0.3 * u(rng) * (box[3 + a] - box[a]);
      tight[3 + a] = box[3 + a] - 0.3 * u(rng) * (box[3 + a] - box[a]);
    }
    if (area && trial % 3 == 0) tight[3 + trial % 3] = tight[trial % 3];  // a flat tight box: the floored ratio
    const LeafTermValue v = leaf_term_value(t, 1.2, 1.0, r, n, box, tight);
    ++both[v.cost == 1.0 * t.scale * n ? 0 : 1];
    const double h = 1e-6;
    auto at = [&](double nn, const double* b) { return leaf_term_value(t, 1.2, 1.0, r, nn, b, tight).cost; };
    const double fdn = (at(n + h, box) - at(n - h, box)) / (2 * h);
    EXPECT_NEAR(v.d_n, fdn, 1e-6 * (1 + std::abs(fdn))) << "trial " << trial;
    for (int q = 0; q < 6; ++q) {
      double bp[6], bm[6];
      std::copy(box, box + 6, bp), std::copy(box, box + 6, bm);
      bp[q] += h, bm[q] -= h;
      const double fd = (at(n, bp) - at(n, bm)) / (2 * h);
      EXPECT_NEAR(v.d_box[q], fd, 1e-6 * (1 + std::abs(fd))) << "trial " << trial << " coordinate " << q;
    }
  }
  EXPECT_GT(both[0], 10u) << "area " << area;  // both branches were taken
  EXPECT_GT(both[1], 10u) << "area " << area;
  }
  // The linear term is Eq. 4's: ci n, derivative ci, no box dependence.
  LeafTerm lin;
  double box[6] = {0, 0, 0, 1, 1, 1};
  const LeafTermValue v = leaf_term_value(lin, 1.2, 2.0, 1e-3, 7, box, box);
  EXPECT_EQ(v.cost, 14.0);
  EXPECT_EQ(v.d_n, 2.0);
  for (double g : v.d_box) EXPECT_EQ(g, 0.0);
}

// The whole backward with the expansion leaf term (its box gradient at the leaves) against finite
// differences of the forward, depths 1-3, with the VVH term and the SAH's area term.
TEST(LeafTerm, TreeBackwardMatchesFiniteDifferencesInLambda) {
  for (int depth = 1; depth <= 3; ++depth) {
    for (CostKind kind : {CostKind::kVvh, CostKind::kSah}) {
      NeuralConfig cfg = small_config(kind, depth);
      cfg.leaf_option = false;
      cfg.cost.leaf = fitted_leaf_term(kind);
      cfg.cost.leaf.scale = 50;
      check_lambda_fd(cfg);
    }
  }
}

// The removal marginal of the expansion term (leaf_marginal_backward) is the cost of taking the
// point out of its leaf: for every point of every leaf, grad_cost (C(leaf) - C(leaf without it)),
// the latter from a forward over the cloud without the point, with the same splits.
TEST(LeafTerm, LeafMarginalIsTheCostOfRemovingThePoint) {
  NeuralConfig cfg = small_config(CostKind::kVvh, 2);
  cfg.cost.leaf = LeafTerm::fitted_vvh();
  cfg.cost.leaf.scale = 20;
  cfg.count_gradient = CountGradient::kMarginal;
  auto pts = cloud(40, 3);
  Box root = bounds(pts);
  auto lam = test::random_lambdas(2, 0.3, 0.7, 4);
  ExpandedTree t = tree_forward(cfg, pts, root, {}, &lam);
  tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
  const Level& leaves = t.levels[2];
  size_t checked = 0;
  for (size_t n = 0; n < leaves.nodes; ++n)
    for (uint32_t j = 0; j < leaves.count[n]; ++j) {
      const uint32_t id = leaves.list[leaves.first[n] + j];
      // The leaf alone without the point: its tight box from the other points.
      const double inf = std::numeric_limits<double>::infinity();
      double tb[6] = {inf, inf, inf, -inf, -inf, -inf};
      for (uint32_t q = 0; q < leaves.count[n]; ++q) {
        if (q == j) continue;
        const auto& p = pts[leaves.list[leaves.first[n] + q]];
        for (int a = 0; a < 3; ++a) tb[a] = std::min(tb[a], p[a]), tb[3 + a] = std::max(tb[3 + a], p[a]);
      }
      const double* box = &leaves.box[n * 6];
      const double with = leaf_term_value(cfg.cost.leaf, cfg.cost.cost_traversal, cfg.cost.cost_intersect,
                                          cfg.cost.radius, leaves.count[n], box, &leaves.tight[n * 6])
                              .cost;
      const double without = leaves.count[n] > 1
                                 ? leaf_term_value(cfg.cost.leaf, cfg.cost.cost_traversal, cfg.cost.cost_intersect,
                                                   cfg.cost.radius, leaves.count[n] - 1, box, tb)
                                       .cost
                                 : 0.0;
      EXPECT_NEAR(leaves.marginal[leaves.first[n] + j], leaves.grad_cost[n] * (with - without),
                  1e-12 * (1 + std::abs(with)))
          << "leaf " << n << " point " << id;
      ++checked;
    }
  EXPECT_EQ(checked, pts.size() * 9);  // every point is in 3^2 leaves of the expanded tree
}

INSTANTIATE_TEST_SUITE_P(Costs, TreeReference,
                         ::testing::Combine(::testing::Values(CostKind::kSah, CostKind::kVvh),
                                            ::testing::Values(1, 2, 3), ::testing::Bool()));

TEST(TreeReference, FullChainMatchesFiniteDifferencesAtDepthOne) {
  // At depth 1 no split sits below another, so the re-parameterisation is exact and the
  // gradient of the loss (Eq. 8 + Eq. 10) wrt the encoder's parameters is the true derivative.
  for (CostKind kind : {CostKind::kSah, CostKind::kVvh}) {
    NeuralConfig cfg = small_config(kind, 1);
    auto pts = cloud(48, 17);
    Box root = bounds(pts);
    std::vector<std::vector<double>> params = {he_init(cfg.encoder, 19)};
    auto loss = [&](const std::vector<std::vector<double>>& p) {
      ExpandedTree t = tree_forward(cfg, pts, root, p);
      return t.normalised * t.normalised + t.loss_bound;
    };
    ExpandedTree t = tree_forward(cfg, pts, root, params);
    std::vector<std::vector<double>> grad = {std::vector<double>(params[0].size(), 0.0)};
    tree_backward(cfg, pts, t, 2 * t.normalised / (cfg.cost.cost_intersect * double(pts.size())), 1.0, params, &grad);
    size_t bad = 0;
    for (size_t i = 0; i < params[0].size(); ++i) {
      double h = 1e-6 * std::max(1.0, std::abs(params[0][i]));
      auto a = params, b = params;
      a[0][i] += h;
      b[0][i] -= h;
      double fd = (loss(a) - loss(b)) / (2 * h);
      if (!close(grad[0][i], fd) && bad++ < 5)
        ADD_FAILURE() << to_string(kind) << " param " << i << ": " << grad[0][i] << " vs " << fd;
    }
    EXPECT_EQ(bad, 0u);
  }
}

TEST(TreeReference, SoftMinWeightsAreTheSoftmaxOfNegativeCosts) {
  NeuralConfig cfg = small_config(CostKind::kSah, 1);
  cfg.softmin_t = 1.0;
  cfg.leaf_option = true;
  auto pts = cloud(32, 23);
  std::vector<std::vector<double>> lam = {{0.5, 0.4, 0.6}};
  ExpandedTree t = tree_forward(cfg, pts, bounds(pts), {}, &lam);
  const std::vector<double>& oc = t.levels[0].option_cost;  // one node: 4 options
  const std::vector<double>& w = t.levels[0].weight;
  double z = 0;
  for (double c : oc) z += std::exp(-c);
  for (size_t o = 0; o < 4; ++o) EXPECT_NEAR(w[o], std::exp(-oc[o]) / z, 1e-12);
  EXPECT_DOUBLE_EQ(t.root_cost, *std::min_element(oc.begin(), oc.end()));
  // The cost gradient reaches the leaf option's count with its weight: dL/dN(root) = w_leaf ci.
  tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
  EXPECT_NEAR(t.levels[0].grad_count[0], w[0] * cfg.cost.cost_intersect, 1e-12);
  EXPECT_NEAR(t.levels[1].grad_cost[child_index(0, 1, 0)],
              w[2] * box_measure(cfg.cost, &t.levels[1].box[child_index(0, 1, 0) * 6]) /
                  box_measure(cfg.cost, &t.levels[0].box[0]),
              1e-12);
}

TEST(TreeReference, ReplacementCountGradientClosedForm) {
  std::vector<double> x = {0.1, 0.3, 0.3, 0.5, 0.9};
  double dl, dr;
  count_gradient_paper(x, 0.25, 0.01, dl, dr);
  EXPECT_NEAR(dl, 2 / (0.05 + 0.01), 1e-12);   // two points at 0.3 join the left side
  EXPECT_NEAR(dr, -1 / (0.15 + 0.01), 1e-12);  // one point at 0.1 joins the right side
  count_gradient_paper(x, 0.3, 0.01, dl, dr);  // on the plane: the points at 0.3 are right, eps = 0
  EXPECT_NEAR(dl, 2 / 0.01, 1e-12);
  count_gradient_paper(x, 0.95, 0.01, dl, dr);
  EXPECT_EQ(dl, 0.0);  // nothing above
  count_gradient_paper(x, 0.05, 0.01, dl, dr);
  EXPECT_EQ(dr, 0.0);  // nothing below
}

TEST(TreeReference, CrossingGradientClosedForm) {
  // Nearest points: one at 0.4 left (marginal 3), two at 0.7 right (marginal 1): moving b up
  // moves a point from marginal 1 to 3 at density 2 / 0.21, moving it down one from 3 to 1 at 1 / 0.11.
  EXPECT_NEAR(count_gradient_marginal(0.5, 0.01, 0.4, 1, 3.0, 0.7, 2, 1.0), 2.0 * 0.5 * (2 / 0.21 + 1 / 0.11), 1e-12);
  EXPECT_EQ(count_gradient_marginal(0.5, 0.01, 0.4, 1, 2.0, 0.7, 2, 2.0), 0.0);  // same marginal: nothing to gain
}

// The marginal of a point (CountGradient::kMarginal) is what one more point there costs: with hard
// min weights and the splits held, duplicating the point changes C(root) by exactly its marginal
// wherever no node changes its chosen option.
TEST(TreeReference, PointMarginalIsTheCostOfDuplicatingThePoint) {
  for (CostKind kind : {CostKind::kSah, CostKind::kVvh}) {
    NeuralConfig cfg = small_config(kind, 3);
    cfg.count_gradient = CountGradient::kMarginal;
    auto pts = cloud(64, 41);
    Box root = bounds(pts);
    auto lam = test::random_lambdas(3, 0.2, 0.8, 43);
    ExpandedTree t = tree_forward(cfg, pts, root, {}, &lam);
    tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
    auto choices = [](const ExpandedTree& e) {
      std::vector<size_t> c;
      for (size_t k = 0; k + 1 < e.levels.size(); ++k)
        for (auto oc = e.levels[k].option_cost.begin(); oc != e.levels[k].option_cost.end(); oc += 4)
          c.push_back(size_t(std::min_element(oc, oc + 4) - oc));
      return c;
    };
    const Level& L0 = t.levels[0];
    size_t checked = 0;
    for (uint32_t j = 0; j < L0.count[0]; ++j) {
      auto more = pts;
      more.push_back(pts[L0.list[j]]);
      ExpandedTree t2 = tree_forward(cfg, more, root, {}, &lam);
      if (choices(t2) != choices(t)) continue;
      ++checked;
      EXPECT_NEAR(t2.root_cost - t.root_cost, L0.marginal[j], 1e-9) << to_string(kind) << " point " << L0.list[j];
    }
    EXPECT_GE(checked, size_t(10)) << to_string(kind);  // most duplicates flip some option somewhere
  }
}

// Why kMarginal is the default: the paper's count gradient lets no point cross a split above the
// last level, and gradient descent on the split parameters of one cloud drifts back up from the
// minimum it passes; with the marginal crossing term it settles lower (the same on the shared
// scenes' samples at depth 4: docs/STATUS.md, issue 3).
TEST(TreeReference, DescentWithTheMarginalCountGradientSettlesLower) {
  auto pts = cloud(1024, 47);
  Box root = bounds(pts);
  auto descend = [&](CountGradient g) {
    NeuralConfig cfg = small_config(CostKind::kSah, 3);
    cfg.softmin_t = 1.0;
    cfg.count_gradient = g;
    return descend_split_parameters(cfg, pts, root, 300, 1e-3);
  };
  DescentResult marginal = descend(CountGradient::kMarginal), paper = descend(CountGradient::kPaper);
  std::printf("SAH depth 3, 1024 points: start %.5f, after 300 steps: marginal %.5f, paper %.5f\n", marginal.start,
              marginal.last, paper.last);
  EXPECT_EQ(marginal.start, paper.start);
  EXPECT_LT(marginal.last, marginal.start);
  EXPECT_LT(marginal.last, paper.last);
}

TEST(TreeReference, OffsetsOutsideTheirNodeGetNoCostGradient) {
  NeuralConfig cfg = small_config(CostKind::kVvh, 2);
  auto pts = cloud(40, 29);
  std::vector<std::vector<double>> lam = {{1.3, 0.5, -0.2}, std::vector<double>(18, 0.5)};
  ExpandedTree t = tree_forward(cfg, pts, bounds(pts), {}, &lam);
  tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
  EXPECT_EQ(t.levels[0].clamped[0], 1);
  EXPECT_EQ(t.levels[0].grad_split[0], 0.0);
  EXPECT_EQ(t.levels[0].grad_split[2], 0.0);
  EXPECT_NE(t.levels[0].grad_split[1], 0.0);
}

TEST(TreeReference, BoundPenaltyMatchesFiniteDifferences) {
  for (double x : {-0.5, -0.05, 0.3, 0.97, 1.04, 1.6}) {
    double h = 1e-7;
    double fd = (bound_penalty(x + h, 0.1) - bound_penalty(x - h, 0.1)) / (2 * h);
    EXPECT_NEAR(bound_penalty_grad(x, 0.1), fd, 1e-6) << x;
  }
  EXPECT_EQ(bound_penalty(0.5, 0.1), 0.0);
  EXPECT_NEAR(bound_penalty(-0.05, 0.1), 0.5 * 0.0025, 1e-15);
  EXPECT_NEAR(bound_penalty(1.5, 0.1), 0.1 * (0.5 - 0.05), 1e-15);
}

TEST(TreeReference, PointsArePropagatedAsCompactListsOf3PowKTimesM) {
  NeuralConfig cfg = small_config(CostKind::kSah, 3);
  auto pts = cloud(100, 31);
  std::vector<std::vector<double>> lam = {std::vector<double>(3, 0.5), std::vector<double>(18, 0.4),
                                          std::vector<double>(108, 0.6)};
  ExpandedTree t = tree_forward(cfg, pts, bounds(pts), {}, &lam);
  for (int k = 0; k <= 3; ++k) {
    const Level& L = t.levels[size_t(k)];
    EXPECT_EQ(L.list.size(), size_t(std::pow(3, k)) * pts.size());
    EXPECT_EQ(L.nodes, level_nodes(k));
    if (k == 0) continue;
    // Every child's points lie in its box; siblings partition their parent.
    const Level& P = t.levels[size_t(k) - 1];
    for (size_t n = 0; n < P.nodes; ++n)
      for (int a = 0; a < 3; ++a) EXPECT_EQ(L.count[child_index(n, a, 0)] + L.count[child_index(n, a, 1)], P.count[n]);
    for (size_t n = 0; n < L.nodes; ++n)
      for (uint32_t j = 0; j < L.count[n]; ++j)
        for (size_t a = 0; a < 3; ++a) {
          double v = pts[L.list[L.first[n] + j]][a];
          EXPECT_TRUE(v >= L.box[n * 6 + a] && v <= L.box[n * 6 + 3 + a]);
        }
  }
}

TEST(AdamReference, FirstStepMovesByLearningRateAgainstTheGradient) {
  std::vector<double> p = {1.0, -2.0, 0.5}, g = {0.3, -4.0, 0.0}, m(3, 0.0), v(3, 0.0);
  Host host;
  adam_step(host, AdamStep{0.01, 1}, p, g, m, v);
  EXPECT_NEAR(p[0], 1.0 - 0.01 * 0.3 / (0.3 + 1e-7), 1e-12);
  EXPECT_NEAR(p[1], -2.0 + 0.01 * 4.0 / (4.0 + 1e-7), 1e-12);
  EXPECT_EQ(p[2], 0.5);
  // Second step with the same gradient: the bias-corrected moments equal the gradient again.
  adam_step(host, AdamStep{0.01, 2}, p, g, m, v);
  EXPECT_NEAR(p[0], 1.0 - 2 * 0.01 * 0.3 / (0.3 + 1e-7), 1e-9);
}

// The leaf term in model and trainer files: an expansion term survives the round trip; a linear
// one writes nothing (the files written before it read the same); bad ones are refused by name.
TEST(LeafTerm, ConfigRoundTripAndRefusals) {
  NeuralConfig c;
  c.cost.leaf = LeafTerm::fitted_vvh();
  c.cost.leaf.scale = 123;
  const NeuralConfig back = neural_config_from_json(neural_config_to_json(c), "m.json");
  EXPECT_EQ(back.cost.leaf.kind, LeafTermKind::kExpansion);
  EXPECT_EQ(back.cost.leaf.scale, 123);
  EXPECT_EQ(back.cost.leaf.a, c.cost.leaf.a);
  EXPECT_EQ(back.cost.leaf.b, c.cost.leaf.b);
  EXPECT_EQ(neural_config_to_json(NeuralConfig()).find("leaf_term"), std::string::npos);
  auto refused = [](const std::string& json, const std::string& words) {
    try {
      neural_config_from_json(json, "bad.json");
    } catch (const std::exception& e) {
      const std::string what = e.what();
      return what.find("bad.json") != std::string::npos && what.find(words) != std::string::npos;
    }
    return false;
  };
  // The SAH's expansion term is the area one (LeafTerm::fitted_sah), whatever the file says of a and b.
  const NeuralConfig sah = neural_config_from_json(R"({"cost": "sah", "leaf_term": {"kind": "expansion"}})", "s.json");
  EXPECT_TRUE(sah.cost.leaf.area);
  EXPECT_EQ(sah.cost.leaf.b, LeafTerm::fitted_sah().b);
  EXPECT_TRUE(neural_config_from_json(neural_config_to_json(sah), "s.json").cost.leaf.area);
  EXPECT_FALSE(back.cost.leaf.area);
  EXPECT_TRUE(refused(R"({"leaf_term": {"kind": "expansion", "b": [1, 2, 3, 4]}})", "leaf_term.b"));
  EXPECT_TRUE(refused(R"({"leaf_term": {"kind": "expansion", "scale": 0}})", "leaf_term.scale"));
  EXPECT_TRUE(refused(R"({"leaf_term": {"kind": "expansion", "b": [1e300, 0, 0, 0, 0]}})", "leaf_term.b"));
  EXPECT_TRUE(refused(R"({"leaf_term": {"kind": "expansion", "a": -1}})", "leaf_term.a"));
  EXPECT_TRUE(refused(R"({"leaf_term": 5})", "bad field type"));
  EXPECT_TRUE(refused(R"({"leaf_option": true, "leaf_term": {"kind": "expansion"}})", "leaf_option"));
  EXPECT_TRUE(refused(R"({"leaf_term": {"kind": "cubic"}})", "cubic"));
}

// The surface weights (NeuralConfig::surface_radius, issue 20 item 2) in closed form on one split:
// six points along x, the split at 0.42, r = 0.05. The left child's query balls reach the points
// below 0.47, the right child's those at or above 0.37; the derivatives are the paper's count
// gradient at the shifted planes, over n.
TEST(SurfaceWeights, ClosedFormOnOneSplit) {
  NeuralConfig cfg = small_config(CostKind::kVvh, 1);
  cfg.surface_radius = 0.05;
  cfg.count_eps = 0.01;
  std::vector<std::array<double, 3>> pts = {{0.1, 0.1, 0.1}, {0.2, 0.9, 0.2}, {0.4, 0.5, 0.9},
                                            {0.45, 0.3, 0.4}, {0.6, 0.7, 0.6}, {0.9, 0.2, 0.3}};
  const Box root = bounds(pts);
  // y and z split at their boxes' low faces: all 6 points right, 1.2 + 6 > x's 1.2 + 4.
  std::vector<std::vector<double>> lam = {{(0.42 - 0.1) / 0.8, 0.0, 0.0}};
  ExpandedTree t = tree_forward(cfg, pts, root, {}, &lam);
  const Level& L = t.levels[0];
  ASSERT_EQ(L.surface.size(), 12u);
  EXPECT_NEAR(L.split[0], 0.42, 1e-12);
  EXPECT_NEAR(L.surface[0], 4.0 / 6, 1e-12);  // 0.1, 0.2, 0.4, 0.45 < 0.47
  EXPECT_NEAR(L.surface[1], 4.0 / 6, 1e-12);  // 0.4, 0.45, 0.6, 0.9 >= 0.37
  EXPECT_NEAR(L.surface[2], 1 / (0.13 + 0.01) / 6, 1e-12);   // 0.6 joins the left's balls first
  EXPECT_NEAR(L.surface[3], -1 / (0.17 + 0.01) / 6, 1e-12);  // 0.2 joins the right's going down
  // Eq. 4 with these weights: children of 3 and 3 points.
  EXPECT_NEAR(L.option_cost[1], cfg.cost.cost_traversal + (4.0 / 6) * 3 + (4.0 / 6) * 3, 1e-12);
  // The host's form of the same cost (the trainer's greedy reference): one split at 0.42 on x.
  KdTree tree;
  tree.nodes.resize(3);
  tree.nodes[0].axis = 0, tree.nodes[0].split = 0.42f, tree.nodes[0].a = 2;
  tree.nodes[1].a = 0, tree.nodes[1].b = 3;
  tree.nodes[2].a = 3, tree.nodes[2].b = 3;
  tree.prim_indices = {0, 1, 2, 3, 4, 5};
  std::vector<Vec3> world;
  for (const auto& p : pts) world.push_back(Vec3(float(p[0]), float(p[1]), float(p[2])));
  EXPECT_NEAR(surface_local_cost(tree, world, 0.05f, cfg.cost.cost_traversal, cfg.cost.cost_intersect),
              L.option_cost[1] / 6, 1e-6);
  // r = 0: the weights are the count shares.
  cfg.surface_radius = 1e-300;
  ExpandedTree t0 = tree_forward(cfg, pts, root, {}, &lam);
  EXPECT_NEAR(t0.levels[0].surface[0], 3.0 / 6, 1e-12);
  EXPECT_NEAR(t0.levels[0].surface[1], 3.0 / 6, 1e-12);
  // The split's gradient is the weights' derivatives times the children's costs (hard min on x),
  // no measure term.
  cfg.surface_radius = 0.05;
  cfg.count_gradient = CountGradient::kPaper;
  tree_backward(cfg, pts, t, 1.0, 0.0, {}, nullptr);
  const double* w = &L.weight[0];
  EXPECT_GT(w[1], 0.0);
  const double expect = w[1] * (3 * L.surface[2] + 3 * L.surface[3]);
  // The paper's count gradient at the last level adds dC/dN(child) = ci times dN/db.
  double dl, dr;
  count_gradient_paper({0.1, 0.2, 0.4, 0.45, 0.6, 0.9}, 0.42, cfg.count_eps, dl, dr);
  const Level& C = t.levels[1];
  EXPECT_NEAR(L.grad_split[0],
              expect + C.grad_count[child_index(0, 0, 0)] * dl + C.grad_count[child_index(0, 0, 1)] * dr, 1e-9);
  EXPECT_NE(L.surface[2], 0.0);
}

// Without a count gradient the surface weights are constant in the splits and add nothing: the
// backward is the finite difference of the forward wherever no point crosses a plane, here with
// the expansion leaf term so the boxes carry gradient (the measure weights' paths are off).
TEST(SurfaceWeights, TreeBackwardMatchesFiniteDifferencesInLambda) {
  for (int depth : {1, 3}) {
    NeuralConfig cfg = small_config(CostKind::kVvh, depth);
    cfg.surface_radius = 0.03;
    cfg.cost.leaf = LeafTerm::fitted_vvh();
    cfg.cost.leaf.scale = 1000;
    check_lambda_fd(cfg);
  }
}

// Descent on the split parameters of one cloud with the surface weights' replacement derivatives
// and the marginal count gradient lowers the surface cost.
TEST(SurfaceWeights, DescentLowersTheSurfaceCost) {
  auto pts = cloud(1024, 53);
  Box root = bounds(pts);
  NeuralConfig cfg = small_config(CostKind::kVvh, 3);
  cfg.softmin_t = 1.0;
  cfg.count_gradient = CountGradient::kMarginal;
  cfg.surface_radius = 0.02;
  DescentResult r = descend_split_parameters(cfg, pts, root, 200, 1e-3);
  std::printf("surface VVH depth 3, 1024 points: start %.5f, after 200 steps %.5f (best %.5f)\n", r.start, r.last,
              r.best);
  EXPECT_LT(r.last, r.start);
}

TEST(SurfaceWeights, ConfigRoundTripAndRefusals) {
  NeuralConfig c;
  c.surface_radius = 0.002;
  NeuralConfig back = neural_config_from_json(neural_config_to_json(c), "mem.json");
  EXPECT_EQ(back.surface_radius, 0.002);
  // The kernels' NKD_COST_SURFACE, neither CostKind.
  EXPECT_NE(back.top_kind(), int(CostKind::kVvh));
  EXPECT_NE(back.top_kind(), int(CostKind::kSah));
  EXPECT_EQ(neural_config_from_json(neural_config_to_json(NeuralConfig()), "mem.json").top_kind(), int(CostKind::kVvh));
  EXPECT_EQ(neural_config_to_json(NeuralConfig()).find("surface_radius"), std::string::npos);  // older files unchanged
  auto refused = [](const std::string& json, const std::string& says) {
    try {
      neural_config_from_json(json, "bad.json");
      ADD_FAILURE() << json;
    } catch (const InputError& e) {
      EXPECT_NE(std::string(e.what()).find(says), std::string::npos) << e.what();
      EXPECT_NE(std::string(e.what()).find("bad.json"), std::string::npos) << e.what();
    }
  };
  refused(R"({"surface_radius": -0.1})", "surface_radius");
  refused(R"({"surface_radius": 2})", "surface_radius");
  refused(R"({"surface_radius": "x"})", "type");
  refused(R"({"cost": "sah", "surface_radius": 0.01})", "VVH");
}
