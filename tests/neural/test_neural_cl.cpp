// SPDX-License-Identifier: MIT
// The OpenCL neural builder against the CPU reference: every kernel file builds (float and
// double); forward arrays (lists, counts, boxes, splits, costs, soft-min weights, losses) and
// backward arrays (cost, count, box, split, lambda' and parameter gradients) equal the reference
// in double and agree in float; both architectures; Adam; determinism; the backward kernels
// against finite differences of the forward kernels in double.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "neural_ref.h"
#include "nkd/cl/context.h"
#include "nkd/cl/kernel_sources.h"
#include "nkd/neural/neural_cl.h"
#include "op_cases.h"
#include "test_support.h"

using namespace nkd;

namespace {

cl::Context* device() { return test::opencl_device(); }

#define NKD_REQUIRE_DEVICE(need_fp64)           \
  cl::Context* ctx = device();                  \
  if (!ctx) GTEST_SKIP() << "no OpenCL device"; \
  if ((need_fp64) && !ctx->info().fp64) GTEST_SKIP() << ctx->info().name << ": no fp64"

std::vector<double> init(const EncoderConfig& c, uint64_t seed) {
  return ref::cases::encoder_params(c, seed, 0.3, 0.05);
}

Cloud make_cloud(size_t m, uint64_t seed) { return ref::cases::clustered_cloud(m, seed); }

Box6 bounds(const Cloud& p) {
  Box6 b{1e30, 1e30, 1e30, -1e30, -1e30, -1e30};
  for (const auto& q : p)
    for (size_t a = 0; a < 3; ++a) b[a] = std::min(b[a], q[a]), b[3 + a] = std::max(b[3 + a], q[a]);
  return b;
}

// `wide`: layer widths that are multiples of 16, so the register-tiled dense kernels run
// (dense_forward_tiled, dense_backward_params_partial_tiled, the transposed input gradient);
// otherwise the untiled ones.
NeuralConfig config(CostKind kind, int depth, const std::string& arch, bool wide = false) {
  NeuralConfig c;
  c.depth = depth;
  c.cost.kind = kind;
  c.cost.radius = 1e-2;
  c.leaf_option = kind == CostKind::kSah;  // both settings covered
  // Both count gradients covered: the paper's with the paper encoder, the marginal one otherwise.
  c.count_gradient = arch == "paper" ? CountGradient::kPaper : CountGradient::kMarginal;
  if (arch == "paper") {
    c.encoder.arch = EncoderArch::kPaper;
    c.encoder.point_widths = wide ? std::vector<int>{16, 32} : std::vector<int>{6, 5};
    c.encoder.hidden = wide ? std::vector<int>{16} : std::vector<int>{7, 4};
  } else {
    c.encoder.hist_bins = wide ? 16 : 12;
    c.encoder.hidden = wide ? std::vector<int>{32, 16} : std::vector<int>{9, 6};
    c.encoder.context = kind == CostKind::kVvh;  // with and without the context inputs
  }
  return c;
}

void expect_close(const std::vector<double>& a, const std::vector<double>& b, double rtol, double atol,
                  const std::string& what) {
  ASSERT_EQ(a.size(), b.size()) << what;
  size_t bad = 0, worst = 0;
  double werr = 0;
  for (size_t i = 0; i < a.size(); ++i) {
    if (std::isinf(a[i]) && std::isinf(b[i]) && a[i] == b[i]) continue;
    double err = std::abs(a[i] - b[i]);
    if (!(err <= atol + rtol * std::abs(b[i]))) {
      if (err > werr || bad == 0) werr = err, worst = i;
      ++bad;
    }
  }
  EXPECT_EQ(bad, 0u) << what << ": " << bad << " of " << a.size() << " differ; worst at " << worst << ": " << a[worst]
                     << " vs " << b[worst];
}

// Device level `a` against the reference's `r`, array by array (for_each_array), where `a` holds
// the array: reals within tolerances (gradients of boxes and splits looser in float), ids, counts
// and flags exactly in double (float may move a point across a plane).
void expect_level_close(const LevelArrays& a, const ref::Level& r, bool fp64, const std::string& lvl) {
  const double rtol = fp64 ? 1e-9 : 2e-3, atol = fp64 ? 1e-12 : 1e-5;
  size_t compared = 0;
  for_each_array(a, r, [&](const ArrayShape& s, const auto& mine, const auto& want) {
    if (mine.empty()) return;  // not read back (inference) or not computed (marginal)
    ++compared;
    using T = typename std::decay_t<decltype(mine)>::value_type;
    if constexpr (std::is_same_v<T, double>) {
      const std::string n = s.name;
      const bool loose = !fp64 && (n == "grad_box" || n == "grad_split" || n == "grad_lambda_local");
      expect_close(mine, want, loose ? 1e-2 : rtol, loose ? 1e-4 : (n == "option_cost" ? 10 * atol : atol),
                   lvl + " " + n);
    } else if (fp64) {
      EXPECT_EQ(mine, want) << lvl << " " << s.name;
    }
  });
  EXPECT_GE(compared, 2u) << lvl;
}

struct Pair {
  std::vector<Cloud> clouds;
  std::vector<Box6> roots;
  std::vector<ref::ExpandedTree> ref;
  std::vector<std::vector<double>> ref_grads;
  ref::Box root(size_t b) const { return roots[b]; }
};

// Runs the reference over every cloud of the batch with the same loss as NeuralCl::backward().
Pair reference(const NeuralConfig& cfg, const std::vector<std::vector<double>>& params, size_t B, size_t M) {
  Pair p;
  for (size_t b = 0; b < B; ++b) {
    p.clouds.push_back(make_cloud(M, 100 + b));
    p.roots.push_back(bounds(p.clouds.back()));
  }
  p.ref_grads.assign(params.size(), std::vector<double>(params[0].size(), 0.0));
  for (size_t b = 0; b < B; ++b) {
    p.ref.push_back(ref::tree_forward(cfg, p.clouds[b], p.roots[b], params));
    ref::ExpandedTree& t = p.ref.back();
    double g = 2 * t.normalised / (cfg.cost.cost_intersect * double(M)) / double(B);
    ref::tree_backward(cfg, p.clouds[b], t, g, 1.0 / double(B), params, &p.ref_grads);
  }
  return p;
}

void compare(const NeuralConfig& cfg, bool fp64) {
  cl::Context& ctx = cl::Context::shared();
  const size_t B = 3, M = 150;
  std::vector<std::vector<double>> params;
  for (int k = 0; k < cfg.depth; ++k) params.push_back(init(cfg.encoder, 7 + uint64_t(k)));
  Pair p = reference(cfg, params, B, M);
  NeuralCl net(ctx, cfg, fp64);
  net.set_params(params);
  LossParts lp = net.forward(p.clouds, p.roots);
  net.zero_grads();
  net.backward();
  const double rtol = fp64 ? 1e-9 : 2e-3, atol = fp64 ? 1e-12 : 1e-5;
  double tree = 0, bound = 0;
  for (size_t b = 0; b < B; ++b) {
    tree += p.ref[b].normalised * p.ref[b].normalised / double(B);
    bound += p.ref[b].loss_bound / double(B);
    EXPECT_NEAR(lp.normalised[b], p.ref[b].normalised, rtol * p.ref[b].normalised);
  }
  EXPECT_NEAR(lp.tree, tree, rtol * tree + 1e-15);
  EXPECT_NEAR(lp.bound, bound, rtol * bound + atol);
  for (int k = 0; k <= cfg.depth; ++k) {
    LevelArrays a = net.level(k);
    std::vector<ref::Level> clouds;
    for (size_t b = 0; b < B; ++b) clouds.push_back(p.ref[b].levels[size_t(k)]);
    expect_level_close(
        a, ref::join_batch(clouds), fp64,
        std::string(to_string(cfg.encoder.arch)) + (fp64 ? " fp64" : " fp32") + " level " + std::to_string(k));
  }
  auto g = net.grads();
  for (int k = 0; k < cfg.depth; ++k)
    expect_close(g[size_t(k)], p.ref_grads[size_t(k)], fp64 ? 1e-8 : 2e-2, fp64 ? 1e-12 : 1e-4,
                 to_string(cfg.encoder.arch) + std::string(" params level ") + std::to_string(k));
}

}  // namespace

TEST(NeuralCl, EveryKernelFileBuilds) {
  NKD_REQUIRE_DEVICE(false);
  size_t files = 0;
  for (const cl::KernelSource& k : cl::embedded_kernel_sources()) {
    if (k.name.size() < 3 || k.name.substr(k.name.size() - 3) != ".cl") continue;
    EXPECT_NO_THROW(ctx->program(k.name, "")) << k.name;
    if (ctx->info().fp64) {
      EXPECT_NO_THROW(ctx->program(k.name, "-DNKD_REAL_DOUBLE")) << k.name;
    }
    ++files;
  }
  EXPECT_GE(files, 6u);
}

TEST(NeuralCl, BuildErrorsCarryTheLog) {
  NKD_REQUIRE_DEVICE(false);
  try {
    ctx->program("adam.cl", "-DNKD_COMMON_CLH");  // skips the shared header: `real` is undefined
    ADD_FAILURE() << "expected a build error";
  } catch (const cl::ClBuildError& e) {
    EXPECT_NE(std::string(e.what()).find("adam.cl"), std::string::npos);
    EXPECT_FALSE(e.log().empty());
  }
  EXPECT_STREQ(cl::error_name(CL_INVALID_WORK_GROUP_SIZE), "CL_INVALID_WORK_GROUP_SIZE");
  EXPECT_THROW(cl::Context("no-such-device-xyz"), InvalidArgument);
}

class NeuralClVsReference : public ::testing::TestWithParam<std::tuple<CostKind, std::string, bool, bool>> {};

TEST_P(NeuralClVsReference, ForwardAndBackwardMatch) {
  auto [kind, arch, fp64, wide] = GetParam();
  NKD_REQUIRE_DEVICE(fp64);
  compare(config(kind, arch == "paper" ? 2 : 3, arch, wide), fp64);
}

INSTANTIATE_TEST_SUITE_P(All, NeuralClVsReference,
                         ::testing::Combine(::testing::Values(CostKind::kSah, CostKind::kVvh),
                                            ::testing::Values(std::string("compact"), std::string("paper")),
                                            ::testing::Bool(), ::testing::Bool()),
                         [](const auto& i) {
                           return std::string(to_string(std::get<0>(i.param))) + "_" + std::get<1>(i.param) +
                                  (std::get<2>(i.param) ? "_fp64" : "_fp32") + (std::get<3>(i.param) ? "_tiled" : "");
                         });

// The surface weights (NeuralConfig::surface_radius): the whole training pass against the
// reference, in both precisions (the inference forward: InferenceForwardMatchesReference).
TEST(NeuralCl, SurfaceWeightsMatchReference) {
  NKD_REQUIRE_DEVICE(false);
  for (bool fp64 : {false, true}) {
    if (fp64 && !ctx->info().fp64) continue;
    NeuralConfig cfg = config(CostKind::kVvh, 3, "compact");
    cfg.surface_radius = 0.03;
    compare(cfg, fp64);
  }
}

TEST(NeuralCl, BackwardKernelsMatchFiniteDifferencesOfForwardKernels) {
  NKD_REQUIRE_DEVICE(true);
  NeuralConfig cfg = config(CostKind::kVvh, 3, "compact");
  cfg.softmin_t = 1e-9;  // hard min
  cfg.count_gradient = CountGradient::kNone;
  NeuralCl net(*ctx, cfg, true);
  std::vector<Cloud> clouds = {make_cloud(80, 5)};
  std::vector<Box6> roots = {bounds(clouds[0])};
  auto lam = test::random_lambdas(3, 0.25, 0.75, 9);
  net.forward(clouds, roots, &lam);
  net.backward({1.0}, 0.0);
  std::vector<LevelArrays> lv;
  for (int k = 0; k <= 3; ++k) lv.push_back(net.level(k));
  size_t checked = 0;
  for (int k = 0; k < 3; ++k)
    for (size_t i = 0; i < lam[size_t(k)].size(); i += 2) {
      size_t n = i / 3, a = i % 3;
      if (lv[size_t(k)].count[n] == 0) continue;
      double ext = lv[size_t(k)].box[n * 6 + 3 + a] - lv[size_t(k)].box[n * 6 + a];
      double h = 1e-6;
      auto at = [&](double v) {
        auto l2 = lam;
        l2[size_t(k)][i] = v;
        LossParts lp = net.forward(clouds, roots, &l2);
        for (int q = 0; q <= 3; ++q)
          if (net.level(q).count != lv[size_t(q)].count) return std::nan("");
        return lp.normalised[0] * cfg.cost.cost_intersect * 80;
      };
      double fd = (at(lam[size_t(k)][i] + h) - at(lam[size_t(k)][i] - h)) / (2 * h);
      if (std::isnan(fd)) continue;
      ++checked;
      EXPECT_NEAR(lv[size_t(k)].grad_split[i] * ext, fd, 1e-5 + 1e-3 * std::abs(fd)) << "level " << k << " i " << i;
    }
  EXPECT_GT(checked, 10u);
}

// The inference forward (no lists on the last level: propagate_count_forward; one-work-item
// launches on a CPU device) against the reference directly: counts, boxes, splits, options, and
// the surface weights where the config has them (VVH, then VVH with surface_radius).
TEST(NeuralCl, InferenceForwardMatchesReference) {
  NKD_REQUIRE_DEVICE(false);
  for (bool fp64 : {false, true}) {
    if (fp64 && !ctx->info().fp64) continue;
    for (int which = 0; which < 3; ++which) {
      const CostKind kind = which == 0 ? CostKind::kSah : CostKind::kVvh;
      NeuralConfig cfg = config(kind, 3, "compact");
      if (which == 2) cfg.surface_radius = 0.03;
      std::vector<std::vector<double>> params;
      for (int k = 0; k < cfg.depth; ++k) params.push_back(init(cfg.encoder, 21 + uint64_t(k)));
      Cloud cloud = make_cloud(200, 31);
      Box6 root = bounds(cloud);
      ref::ExpandedTree r = ref::tree_forward(cfg, cloud, root, params);
      NeuralCl net(*ctx, cfg, fp64);
      net.set_params(params);
      const double rtol = fp64 ? 1e-9 : 2e-3;
      EXPECT_NEAR(net.forward_inference(cloud, root), r.normalised, rtol * r.normalised);
      for (int k = 0; k <= cfg.depth; ++k) {
        std::string lvl = std::string(to_string(kind)) + (which == 2 ? " surface" : "") + (fp64 ? " fp64" : " fp32") +
                          " level " + std::to_string(k);
        const LevelArrays a = net.level(k, false);
        if (which == 2 && k < cfg.depth) {
          EXPECT_EQ(a.surface.size(), a.nodes * 12) << lvl;
        }
        expect_level_close(a, r.levels[size_t(k)], fp64, lvl);
      }
    }
  }
}

TEST(NeuralCl, AdamMatchesReference) {
  NKD_REQUIRE_DEVICE(true);
  NeuralConfig cfg = config(CostKind::kSah, 1, "compact");
  NeuralCl net(*ctx, cfg, true);
  std::vector<std::vector<double>> p = {init(cfg.encoder, 3)};
  net.set_params(p);
  std::vector<Cloud> clouds = {make_cloud(100, 1), make_cloud(100, 2)};
  std::vector<Box6> roots = {bounds(clouds[0]), bounds(clouds[1])};
  std::vector<double> m(p[0].size(), 0.0), v(p[0].size(), 0.0);
  for (int t = 1; t <= 3; ++t) {
    net.forward(clouds, roots);
    net.zero_grads();
    net.backward();
    auto g = net.grads();
    const double scale = t == 2 ? 0.3 : 1.0;  // step 2 clipped (nkd-train --clip)
    ref::Host host;
    ref::adam_step(host, AdamStep{1e-3, t, scale}, p[0], g[0], m, v);
    net.adam(1e-3, t, scale);
    expect_close(net.params()[0], p[0], 1e-10, 1e-13, "adam step " + std::to_string(t));
  }
}

TEST(NeuralCl, SameInputsSameGradientsBitForBit) {
  NKD_REQUIRE_DEVICE(false);
  NeuralConfig cfg = config(CostKind::kVvh, 3, "compact");
  NeuralCl net(*ctx, cfg, false);
  std::vector<std::vector<double>> p;
  for (int k = 0; k < 3; ++k) p.push_back(init(cfg.encoder, 40 + uint64_t(k)));
  net.set_params(p);
  std::vector<Cloud> clouds = {make_cloud(300, 1), make_cloud(300, 2)};
  std::vector<Box6> roots = {bounds(clouds[0]), bounds(clouds[1])};
  net.forward(clouds, roots);
  net.zero_grads();
  net.backward();
  auto g1 = net.grads();
  net.forward(clouds, roots);
  net.zero_grads();
  net.backward();
  EXPECT_EQ(net.grads(), g1);
}
