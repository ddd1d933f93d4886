// SPDX-License-Identifier: MIT
// The neural ops one by one (nkd/neural/ops.h against host/ref/neural_ref.h): each op's device
// wrapper and its reference function, called with the same arguments on inputs from the
// reference's whole forward and backward over a batch of two clouds, with the op's outputs
// poisoned first. Both must write every output, agree to rounding in double, and reproduce the
// arrays the whole pass gave. Then the encoder, dense and Adam ops on their own inputs, and the
// shape checks.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <random>

#include "op_cases.h"
#include "test_support.h"

using namespace nkd;
namespace cases = nkd::ref::cases;

namespace {

#define NKD_REQUIRE_FP64_DEVICE()                                         \
  cl::Context* ctx = test::opencl_device();                               \
  if (!ctx) GTEST_SKIP() << "no OpenCL device";                           \
  if (!ctx->info().fp64) GTEST_SKIP() << ctx->info().name << ": no fp64"; \
  ops::Device dev(*ctx, true)

// The configurations of the tests: VVH with the marginal count gradient and the compact encoder
// with context inputs; SAH with the paper's count gradient and leaf options; the VVH one with the
// expansion leaf term (scale 2: some leaves priced ci N, some at their expansion).
NeuralConfig op_config(CostKind kind, bool expansion = false, bool surface = false) {
  NeuralConfig c;
  c.depth = 3;
  c.cost.kind = kind;
  c.cost.radius = 1e-2;
  c.leaf_option = kind == CostKind::kSah && !expansion;  // the expansion term prices the last level only
  c.count_gradient = kind == CostKind::kSah ? CountGradient::kPaper : CountGradient::kMarginal;
  c.encoder.hist_bins = 12;
  c.encoder.hidden = {9, 6};
  c.encoder.context = kind == CostKind::kVvh;
  if (expansion) {
    c.cost.leaf = fitted_leaf_term(kind);  // SAH: the area term
    c.cost.leaf.scale = 2;
  }
  if (surface) c.surface_radius = 0.03;
  return c;
}

enum class Setup { kVvh, kSah, kVvhExpansion, kVvhSurface, kSahExpansion };
const char* setup_name(Setup s) {
  static const char* names[] = {"vvh", "sah", "vvh, expansion term", "vvh, surface weights", "sah, area expansion term"};
  return names[int(s)];
}

const cases::State& state(Setup setup) {
  static const cases::State vvh = cases::make_state(op_config(CostKind::kVvh), 2, 150, 11);
  static const cases::State sah = cases::make_state(op_config(CostKind::kSah), 2, 150, 11);
  static const cases::State vvh_exp = cases::make_state(op_config(CostKind::kVvh, true), 2, 150, 11);
  static const cases::State vvh_surf = cases::make_state(op_config(CostKind::kVvh, false, true), 2, 150, 11);
  static const cases::State sah_exp = cases::make_state(op_config(CostKind::kSah, true), 2, 150, 11);
  const cases::State* states[] = {&vvh, &sah, &vvh_exp, &vvh_surf, &sah_exp};
  return *states[int(setup)];
}
const cases::State& state(CostKind kind) { return state(kind == CostKind::kVvh ? Setup::kVvh : Setup::kSah); }

bool close(double a, double b) {
  if (std::isnan(a) || std::isnan(b)) return false;
  if (a == b) return true;  // infinities included
  return std::abs(a - b) <= 1e-12 + 1e-10 * std::abs(b);
}

// Every array of `got` against `want`: reals to rounding, the rest exactly.
void expect_same_level(const ref::Level& got, const ref::Level& want, const std::string& what) {
  auto cmp = [&](const char* name, const auto& a, const auto& b) {
    ASSERT_EQ(a.size(), b.size()) << what << " " << name;
    size_t bad = 0;
    for (size_t i = 0; i < a.size(); ++i) {
      using T = typename std::decay_t<decltype(a)>::value_type;
      bool ok;
      if constexpr (std::is_same_v<T, double>)
        ok = close(a[i], b[i]) || (std::isnan(a[i]) && std::isnan(b[i]));
      else
        ok = a[i] == b[i];
      if (!ok && bad++ == 0) ADD_FAILURE() << what << " " << name << "[" << i << "]: " << +a[i] << " vs " << +b[i];
    }
  };
  for_each_array(got, want, [&](const ArrayShape& s, const auto& a, const auto& b) { cmp(s.name, a, b); });
  cmp("penalty", got.penalty, want.penalty);
}

// One tree op: the reference and the device from the same poisoned inputs, then the outputs
// against the whole pass.
void run_tree_op(const std::string& op) {
  cl::Context* ctx = test::opencl_device();
  if (!ctx) GTEST_SKIP() << "no OpenCL device";
  if (!ctx->info().fp64) GTEST_SKIP() << ctx->info().name << ": no fp64";
  size_t ran = 0;
  for (Setup setup : {Setup::kVvh, Setup::kSah, Setup::kVvhExpansion, Setup::kVvhSurface, Setup::kSahExpansion}) {
    const cases::State& s = state(setup);
    for (const cases::OpCase& c : cases::tree_op_cases(s.cfg)) {
      if (c.op != op) continue;
      ++ran;
      const std::string what = op + " (" + setup_name(setup) + ", level " + std::to_string(c.level) + ")";
      ref::Level L, C;
      cases::prepare(c, s, L, C);
      const bool inner = c.level < s.cfg.depth, child_inner = c.level + 1 < s.cfg.depth;
      // The device first, from the same poisoned arrays.
      ops::Device dev(*ctx, true);
      cases::DeviceState ds = cases::upload_state(dev, s);
      ops::DeviceLevel dl, dc;
      dev.alloc_level(dl, L.batch, L.nodes, L.list_per_cloud, inner);
      dev.alloc_level(dc, C.batch, C.nodes, C.list_per_cloud, inner ? child_inner : false);
      dev.upload(L, dl);
      dev.upload(C, dc);
      c.device(dev, s, ds, dl, dc);
      ref::Host host;
      c.host(host, s, L, C);
      expect_same_level(cases::download_all(dev, dl, inner), L, what + " device vs reference");
      if (inner) expect_same_level(cases::download_all(dev, dc, child_inner), C, what + " device vs reference, child");
      // The op alone gives what the whole pass gave.
      ref::Level WL, WC;
      WL = s.lv[size_t(c.level)];
      WC = inner ? s.lv[size_t(c.level) + 1] : WL;
      for (const std::string& o : c.outputs) {
        if (std::find(c.later.begin(), c.later.end(), o) != c.later.end()) continue;
        const bool child = o.rfind("C.", 0) == 0;
        const std::string name = child ? o.substr(2) : o;
        const ref::Level& got = child ? C : L;
        const ref::Level& want = child ? WC : WL;
        size_t found = 0;
        auto check = [&](const auto& a, const auto& b) {
          ++found;
          ASSERT_EQ(a.size(), b.size()) << what << " " << o;
          for (size_t i = 0; i < a.size(); ++i) {
            using T = typename std::decay_t<decltype(a)>::value_type;
            const bool ok = std::is_same_v<T, double> ? close(double(a[i]), double(b[i])) : a[i] == b[i];
            ASSERT_TRUE(ok) << what << " " << o << "[" << i << "]: " << +a[i] << ", the whole pass " << +b[i];
          }
        };
        if (name == "penalty") check(got.penalty, want.penalty);
        for_each_array(got, want, [&](const ArrayShape& sh, const auto& a, const auto& b) {
          if (name == sh.name) check(a, b);
        });
        EXPECT_EQ(found, 1u) << what << ": output " << o;
      }
    }
  }
  EXPECT_GT(ran, 0u) << "no case for " << op;
}

}  // namespace

TEST(NodeTightBounds, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("node_tight_bounds"); }
TEST(SplitForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("split_forward"); }
TEST(PropagateForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("propagate_forward"); }
TEST(SurfaceWeightForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("surface_weight_forward"); }
TEST(BoundPenaltyForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("bound_penalty_forward"); }
TEST(LeafCostForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("leaf_cost_forward"); }
TEST(TreeCostForward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("tree_cost_forward"); }
TEST(TreeCostBackward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("tree_cost_backward"); }
TEST(LeafCostBackward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("leaf_cost_backward"); }
TEST(LeafMarginalBackward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("leaf_marginal_backward"); }
TEST(PointMarginalBackward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("point_marginal_backward"); }
TEST(SplitBackward, DeviceEqualsReferenceAndTheWholePass) { run_tree_op("split_backward"); }

// The encoder ops on level 1 of the whole pass, both architectures: lambda' forward, then the
// parameter gradients of the level's grad_lambda_local.
TEST(EncoderForward, DeviceEqualsReferenceForBothArchitectures) {
  NKD_REQUIRE_FP64_DEVICE();
  for (const char* arch : {"compact", "paper"}) {
    NeuralConfig cfg = op_config(CostKind::kVvh);
    if (std::string(arch) == "paper") {
      cfg.encoder.arch = EncoderArch::kPaper;
      cfg.encoder.point_widths = {6, 5};
      cfg.encoder.hidden = {7, 4};
      cfg.encoder.context = false;
    }
    const cases::State s = cases::make_state(cfg, 2, 120, 5);
    cases::DeviceState ds = cases::upload_state(dev, s);
    ref::Level L = s.lv[1];
    const std::vector<double> want = L.lambda_local;
    std::fill(L.lambda_local.begin(), L.lambda_local.end(), std::nan(""));
    ops::DeviceLevel dl;
    dev.alloc_level(dl, L.batch, L.nodes, L.list_per_cloud, true);
    dev.upload(L, dl);
    ref::Host host;
    ref::encoder_forward(host, cfg.encoder, s.params[1], s.pts, L);
    ops::encoder_forward(dev, cfg.encoder, ds.params[1], ds.pts, dl);
    const std::vector<double> got = dev.get(dl.lambda_local, want.size());
    for (size_t i = 0; i < want.size(); ++i) {
      ASSERT_TRUE(close(L.lambda_local[i], want[i])) << arch << " reference row " << i;
      ASSERT_TRUE(close(got[i], want[i])) << arch << " device row " << i << ": " << got[i] << " vs " << want[i];
    }
    // Backward: the gradients of level 1's encoder from its grad_lambda_local.
    std::vector<double> g_ref(cfg.encoder.parameter_count(), 0.0);
    ops::DeviceParams g_dev = cases::device_params(dev, cfg.encoder, g_ref);
    ref::encoder_backward(host, cfg.encoder, s.params[1], L, g_ref);
    ops::encoder_backward(dev, cfg.encoder, ds.params[1], dl, g_dev);
    const std::vector<double> g = cases::host_params(dev, cfg.encoder, g_dev);
    double norm = 0;
    for (size_t i = 0; i < g.size(); ++i) {
      norm += std::abs(g_ref[i]);
      ASSERT_NEAR(g[i], g_ref[i], 1e-11 + 1e-9 * std::abs(g_ref[i])) << arch << " parameter " << i;
    }
    EXPECT_GT(norm, 0.0) << arch;
  }
}

TEST(EncoderBackward, NeedsTheLevelsEncoderForward) {
  NKD_REQUIRE_FP64_DEVICE();
  const cases::State& s = state(CostKind::kVvh);
  cases::DeviceState ds = cases::upload_state(dev, s);
  ops::DeviceLevel dl;
  dev.alloc_level(dl, s.lv[1].batch, s.lv[1].nodes, s.lv[1].list_per_cloud, true);
  ops::DeviceParams g = cases::device_params(dev, s.cfg.encoder, s.grads[1]);
  EXPECT_THROW(ops::encoder_backward(dev, s.cfg.encoder, ds.params[1], dl, g), InvalidArgument);
}

// Dense layers of every kernel variant: untiled and register-tiled widths, ReLU and linear, few
// rows (one pass) and many (the blocked two-stage sum).
static void dense_case(ops::Device& dev, bool backward) {
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<double> u(-1, 1);
  auto draw = [&](size_t n) {
    std::vector<double> v(n);
    for (double& x : v) x = u(rng);
    return v;
  };
  for (auto [in, out, relu, rows] : {std::tuple{5, 7, true, 30}, std::tuple{16, 32, true, 2000},
                                     std::tuple{32, 16, false, 900}, std::tuple{9, 1, false, 1500}}) {
    EncoderLayer l;
    l.in = in;
    l.out = out;
    l.relu = relu;
    const std::string what = std::to_string(in) + "x" + std::to_string(out) + " rows " + std::to_string(rows);
    const size_t R = size_t(rows), I = size_t(in), O = size_t(out);
    const std::vector<double> x = draw(R * I), w = draw(I * O), b = draw(O), gy = draw(R * O);
    ref::Host host;
    std::vector<double> y, gw(I * O, 0.5), gb(O, -0.5), gx;
    ref::dense_forward(host, l, R, x, w, b, y);
    ref::dense_backward(host, l, R, x, y, gy, w, gw, gb, &gx);
    cl::Buffer dx = dev.reals(R * I), dw = dev.reals(I * O), db = dev.reals(O), dy = dev.reals(R * O),
               dgy = dev.reals(R * O), dgw = dev.reals(I * O), dgb = dev.reals(O), dgx;
    dev.put(dx, x), dev.put(dw, w), dev.put(db, b), dev.put(dgy, gy);
    dev.put(dgw, std::vector<double>(I * O, 0.5)), dev.put(dgb, std::vector<double>(O, -0.5));
    ops::dense_forward(dev, l, R, dx, dw, db, dy);
    ops::dense_backward(dev, l, R, dx, dy, dgy, dw, dgw, dgb, &dgx);
    auto expect_all = [&](const std::vector<double>& got, const std::vector<double>& want, const char* name) {
      ASSERT_EQ(got.size(), want.size());
      for (size_t i = 0; i < got.size(); ++i)
        ASSERT_NEAR(got[i], want[i], 1e-11 * (1 + std::abs(want[i]))) << what << " " << name << "[" << i << "]";
    };
    expect_all(dev.get(dy, R * O), y, "y");
    if (!backward) continue;
    expect_all(dev.get(dgw, I * O), gw, "grad_w (added to 0.5)");
    expect_all(dev.get(dgb, O), gb, "grad_b (added to -0.5)");
    expect_all(dev.get(dgx, R * I), gx, "grad_in");
  }
}

TEST(DenseForward, DeviceEqualsReferenceForEveryKernelVariant) {
  NKD_REQUIRE_FP64_DEVICE();
  dense_case(dev, false);
}

TEST(DenseBackward, DeviceEqualsReferenceForEveryKernelVariant) {
  NKD_REQUIRE_FP64_DEVICE();
  dense_case(dev, true);
}

TEST(AdamStep, DeviceEqualsReferenceWithAndWithoutTheClipFactor) {
  NKD_REQUIRE_FP64_DEVICE();
  std::mt19937_64 rng(8);
  std::uniform_real_distribution<double> u(-1, 1);
  std::vector<double> p(37), g(37), m(37, 0.0), v(37, 0.0);
  for (size_t i = 0; i < p.size(); ++i) p[i] = u(rng), g[i] = u(rng);
  cl::Buffer dp = dev.reals(37), dg = dev.reals(37), dm = dev.reals(37), dv = dev.reals(37);
  dev.put(dp, p), dev.put(dg, g), dev.zero(dm), dev.zero(dv);
  ref::Host host;
  for (int t = 1; t <= 3; ++t) {
    const AdamStep s{2e-3, t, t == 2 ? 0.25 : 1.0};
    ref::adam_step(host, s, p, g, m, v);
    ops::adam_step(dev, s, dp, dg, dm, dv);
    const std::vector<double> got = dev.get(dp, 37), gm = dev.get(dm, 37), gv = dev.get(dv, 37);
    for (size_t i = 0; i < p.size(); ++i) {
      ASSERT_NEAR(got[i], p[i], 1e-14) << "step " << t << " parameter " << i;
      ASSERT_NEAR(gm[i], m[i], 1e-15) << "step " << t << " m " << i;
      ASSERT_NEAR(gv[i], v[i], 1e-15) << "step " << t << " v " << i;
    }
  }
}

// Too small an array is refused by both paths with the op and the array named, before any launch.
TEST(OpShapes, TooSmallArraysAreRefusedNamingTheOpAndTheArray) {
  NKD_REQUIRE_FP64_DEVICE();
  const cases::State& s = state(CostKind::kVvh);
  cases::DeviceState ds = cases::upload_state(dev, s);
  ops::DeviceLevel dl, dc;
  dev.alloc_level(dl, 2, s.lv[1].nodes, s.lv[1].list_per_cloud, true);
  dev.alloc_level(dc, 2, s.lv[2].nodes, s.lv[2].list_per_cloud, true);
  dl.tight = dev.reals(5);
  auto message = [](auto f) {
    try {
      f();
    } catch (const InvalidArgument& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_NE(message([&] { ops::node_tight_bounds(dev, ds.pts, dl); }).find("node_tight_bounds: tight"),
            std::string::npos);
  ops::DeviceLevel wrong;
  dev.alloc_level(wrong, 2, s.lv[1].nodes, s.lv[1].list_per_cloud, true);  // 6x too few children
  EXPECT_NE(message([&] { ops::propagate_forward(dev, ds.pts, dl, wrong, true); }).find("propagate_forward"),
            std::string::npos);
  ref::Host host;
  ref::Level L = s.lv[1];
  L.tight.resize(5);
  EXPECT_NE(message([&] { ref::node_tight_bounds(host, s.pts, L); }).find("node_tight_bounds: tight"),
            std::string::npos);
  std::vector<double> p(3), g(2), m(3), v(3);
  EXPECT_NE(message([&] { ref::adam_step(host, AdamStep{}, p, g, m, v); }).find("adam_step: grad"), std::string::npos);
  cl::Buffer bp = dev.reals(3), bg = dev.reals(2), bm = dev.reals(3), bv = dev.reals(3);
  EXPECT_NE(message([&] { ops::adam_step(dev, AdamStep{}, bp, bg, bm, bv); }).find("adam_step: grad"),
            std::string::npos);
}
