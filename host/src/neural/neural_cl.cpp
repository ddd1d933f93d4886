// SPDX-License-Identifier: MIT
// Host side of the OpenCL neural builder: allocation, kernel order, transfers. No maths here.
#include "nkd/neural/neural_cl.h"

#include <cmath>
#include <cstring>
#include <limits>

#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd_constants.h"  // kernels/: the constants the kernels read

namespace nkd {

// The host's enums and epsilon are the kernels' constants (kernels/nkd_constants.h).
static_assert(int(CostKind::kSah) == NKD_COST_SAH && int(CostKind::kVvh) == NKD_COST_VVH, "cost kinds");
static_assert(int(CountGradient::kNone) == NKD_COUNT_GRADIENT_NONE &&
                  int(CountGradient::kPaper) == NKD_COUNT_GRADIENT_PAPER &&
                  int(CountGradient::kMarginal) == NKD_COUNT_GRADIENT_MARGINAL,
              "count-gradient modes");
static_assert(int(false) == NKD_LEAF_OPTION_OFF && int(true) == NKD_LEAF_OPTION_ON, "leaf option");
static_assert(kSafeEps == NKD_SAFE_EPS_VALUE, "one epsilon");

using cl::Buffer;

namespace {
cl_uint u32(size_t v) { return cl_uint(v); }
}  // namespace

struct NeuralCl::Impl {
  struct Level {
    size_t N = 0, S = 0;  // nodes, list entries per cloud
    Buffer box, count, first, list, tight, lambda_local, lambda_in, lambda, split, clamped, cost, option_cost, weight;
    Buffer grad_cost, grad_count, grad_box, grad_split, grad_lambda_local, penalty;
    Buffer marginal;                     // [B, S] per list entry (kMarginal count gradient)
    Buffer features, point_rows;         // encoder inputs
    std::vector<Buffer> point_act, act;  // per layer outputs (per-point, then dense)
    Buffer pooled;                       // paper: mean over points [R, C]
  };
  size_t rs = 4;  // bytes per real
  std::string opts;
  std::vector<EncoderLayer> layers;
  std::vector<std::vector<Buffer>> w, b, gw, gb, mw, mb, vw, vb;  // [level][layer]
  std::vector<Level> lv;
  std::vector<Level> gin, gout;  // greedy inference: chosen nodes per level, and their children
  size_t greedy_M = 0;           // the point count gin/gout were sized for (0: none)
  Buffer points;
  size_t B = 0, M = 0;
  bool have_forward = false, used_fixed = false;
  bool backward_ready = false;  ///< the last forward was a training forward (lists, penalty)
  std::vector<double> root_cost;

  Buffer reals(cl::Context& c, size_t n) { return c.alloc(n * rs); }
  void upload(cl::Context& ctx, const std::vector<Cloud>& clouds, const std::vector<Box6>& roots, int d);
  LossParts loss(cl::Context& ctx, const NeuralConfig& cfg, bool penalty);
  // Backward ops (defined with NeuralCl::backward, which runs them in this order).
  void tree_cost_backward(cl::Context& ctx, const NeuralConfig& cfg);
  void split_backward(cl::Context& ctx, const NeuralConfig& cfg, int k, double bound_scale);
  void encoder_backward(cl::Context& ctx, const NeuralConfig& cfg, int k);
  void dense_backward(cl::Context& ctx, size_t rows, const EncoderLayer& El, const Buffer& x, const Buffer& y,
                      const Buffer& gy, const Buffer& weights, const Buffer& grad_w, const Buffer& grad_b,
                      Buffer* grad_x);
  std::vector<char> pack(const std::vector<double>& v) const {
    std::vector<char> out(v.size() * rs);
    for (size_t i = 0; i < v.size(); ++i) {
      if (rs == 8) {
        std::memcpy(&out[i * 8], &v[i], 8);
      } else {
        float f = float(v[i]);
        std::memcpy(&out[i * 4], &f, 4);
      }
    }
    return out;
  }
  std::vector<double> unpack(const std::vector<char>& bytes) const {
    std::vector<double> v(bytes.size() / rs);
    for (size_t i = 0; i < v.size(); ++i) {
      if (rs == 8) {
        std::memcpy(&v[i], &bytes[i * 8], 8);
      } else {
        float f;
        std::memcpy(&f, &bytes[i * 4], 4);
        v[i] = f;
      }
    }
    return v;
  }
  // A level's arrays for B clouds: N nodes, S list entries per cloud; `inner` adds the split arrays.
  void alloc_level(cl::Context& c, Level& L, size_t N, size_t S, size_t Bc, bool inner) {
    L.N = N;
    L.S = S;
    size_t BN = Bc * N;
    L.box = reals(c, BN * 6);
    L.count = c.alloc(BN * 4);
    L.first = c.alloc(BN * 4);
    L.list = c.alloc(Bc * S * 4);
    L.cost = reals(c, BN);
    L.grad_cost = reals(c, BN);
    L.grad_count = reals(c, BN);
    L.grad_box = reals(c, BN * 6);
    L.marginal = reals(c, Bc * S);
    if (!inner) return;
    L.tight = reals(c, BN * 6);
    for (Buffer* x :
         {&L.lambda_local, &L.lambda_in, &L.lambda, &L.split, &L.grad_split, &L.grad_lambda_local, &L.penalty})
      *x = reals(c, BN * 3);
    L.clamped = c.alloc(BN * 3);
    L.option_cost = reals(c, BN * 4);
    L.weight = reals(c, BN * 4);
  }
  void put(cl::Context& c, const Buffer& buf, const std::vector<double>& v) {
    if (rs == 8) {
      c.write(buf, v.data(), v.size() * 8);
    } else {
      std::vector<float> f(v.begin(), v.end());
      c.write(buf, f.data(), f.size() * 4);
    }
  }
  std::vector<double> get(cl::Context& c, const Buffer& buf, size_t n) {
    std::vector<double> v(n);
    if (rs == 8) {
      c.read(buf, v.data(), n * 8);
    } else {
      std::vector<float> f(n);
      c.read(buf, f.data(), n * 4);
      v.assign(f.begin(), f.end());
    }
    return v;
  }
  std::vector<uint32_t> get_u32(cl::Context& c, const Buffer& buf, size_t n) {
    std::vector<uint32_t> v(n);
    c.read(buf, v.data(), n * 4);
    return v;
  }
  // Scalars of type `real` for kernel arguments.
  struct Real {
    double v;
  };
};

// Kernel arguments of type real go through this so fp64 and fp32 builds share the host code.
namespace {
struct RealArg {
  double v;
  size_t rs;
};
void set_real(cl_kernel k, cl_uint i, const RealArg& r) {
  if (r.rs == 8) {
    NKD_CL_CHECK(clSetKernelArg(k, i, 8, &r.v));
  } else {
    float f = float(r.v);
    NKD_CL_CHECK(clSetKernelArg(k, i, 4, &f));
  }
}
template <class T>
void arg(cl_kernel k, cl_uint i, const T& v) {
  cl::detail::set_arg(k, i, v);
}
void arg(cl_kernel k, cl_uint i, const RealArg& v) { set_real(k, i, v); }
template <class... T>
void args(cl_kernel k, const T&... a) {
  cl_uint i = 0;
  (arg(k, i++, a), ...);
}
}  // namespace

NeuralCl::NeuralCl(cl::Context& ctx, const NeuralConfig& cfg, bool fp64, Programs programs)
    : impl_(std::make_unique<Impl>()), ctx_(ctx), cfg_(cfg), fp64_(fp64) {
  cfg_.validate();
  if (fp64 && !ctx.info().fp64) throw InvalidArgument("OpenCL device '" + ctx.info().name + "' has no cl_khr_fp64");
  Impl& m = *impl_;
  m.rs = fp64 ? 8 : 4;
  m.opts = fp64 ? "-DNKD_REAL_DOUBLE" : "";
  m.layers = encoder_layers(cfg_.encoder);
  size_t d = size_t(cfg_.depth);
  for (auto* v : {&m.w, &m.b, &m.gw, &m.gb, &m.mw, &m.mb, &m.vw, &m.vb}) v->resize(d);
  for (size_t k = 0; k < d; ++k)
    for (const EncoderLayer& l : m.layers) {
      size_t nw = size_t(l.in) * size_t(l.out), nb = size_t(l.out);
      m.w[k].push_back(m.reals(ctx, nw));
      m.b[k].push_back(m.reals(ctx, nb));
      m.gw[k].push_back(m.reals(ctx, nw));
      m.gb[k].push_back(m.reals(ctx, nb));
      m.mw[k].push_back(m.reals(ctx, nw));
      m.mb[k].push_back(m.reals(ctx, nb));
      m.vw[k].push_back(m.reals(ctx, nw));
      m.vb[k].push_back(m.reals(ctx, nb));
    }
  for (size_t k = 0; k < d; ++k)
    for (size_t l = 0; l < m.layers.size(); ++l)
      for (Buffer* x :
           {&m.gw[k][l], &m.gb[k][l], &m.mw[k][l], &m.mb[k][l], &m.vw[k][l], &m.vb[k][l], &m.w[k][l], &m.b[k][l]})
        ctx.fill_zero(*x);
  // Build the programs now (PoCL compiles or loads its cache), so no timed call pays for it.
  Timer t;
  for (const char* f :
       {"encoder_forward.cl", "tree_forward.cl", "encoder_backward.cl", "tree_backward.cl", "loss.cl", "adam.cl"}) {
    if (programs == Programs::kInference && std::string(f) == "encoder_backward.cl") break;
    ctx.program(f, m.opts);
  }
  ms_setup = t.ms();
}

NeuralCl::~NeuralCl() = default;

void NeuralCl::scatter(Which which, const std::vector<std::vector<double>>& p) {
  Impl& m = *impl_;
  auto& w = which == Which::kParams ? m.w : which == Which::kM ? m.mw : which == Which::kV ? m.vw : m.gw;
  auto& b = which == Which::kParams ? m.b : which == Which::kM ? m.mb : which == Which::kV ? m.vb : m.gb;
  if (p.size() != size_t(cfg_.depth)) throw InvalidArgument("neural: need one encoder per level");
  for (size_t k = 0; k < p.size(); ++k) {
    if (p[k].size() != cfg_.encoder.parameter_count())
      throw InvalidArgument("neural: level " + std::to_string(k) + " has " + std::to_string(p[k].size()) +
                            " parameters, the encoder needs " + std::to_string(cfg_.encoder.parameter_count()));
    for (size_t l = 0; l < m.layers.size(); ++l) {
      const EncoderLayer& L = m.layers[l];
      m.put(ctx_, w[k][l],
            std::vector<double>(p[k].begin() + long(L.w), p[k].begin() + long(L.w + size_t(L.in * L.out))));
      m.put(ctx_, b[k][l], std::vector<double>(p[k].begin() + long(L.b), p[k].begin() + long(L.b + size_t(L.out))));
    }
  }
}

void NeuralCl::set_params(const std::vector<std::vector<double>>& p) { scatter(Which::kParams, p); }

void NeuralCl::set_adam_state(const std::vector<std::vector<double>>& mm, const std::vector<std::vector<double>>& vv) {
  scatter(Which::kM, mm);
  scatter(Which::kV, vv);
}

std::vector<std::vector<double>> NeuralCl::gather(Which which) {
  Impl& m = *impl_;
  cl::Context& ctx = ctx_;
  const NeuralConfig& cfg = cfg_;
  auto& w = which == Which::kParams ? m.w : which == Which::kM ? m.mw : which == Which::kV ? m.vw : m.gw;
  auto& b = which == Which::kParams ? m.b : which == Which::kM ? m.mb : which == Which::kV ? m.vb : m.gb;
  std::vector<std::vector<double>> out(size_t(cfg.depth), std::vector<double>(cfg.encoder.parameter_count()));
  for (size_t k = 0; k < out.size(); ++k)
    for (size_t l = 0; l < m.layers.size(); ++l) {
      const EncoderLayer& L = m.layers[l];
      auto wv = m.get(ctx, w[k][l], size_t(L.in * L.out));
      auto bv = m.get(ctx, b[k][l], size_t(L.out));
      std::copy(wv.begin(), wv.end(), out[k].begin() + long(L.w));
      std::copy(bv.begin(), bv.end(), out[k].begin() + long(L.b));
    }
  return out;
}

std::vector<std::vector<double>> NeuralCl::params() { return gather(Which::kParams); }
std::vector<std::vector<double>> NeuralCl::grads() { return gather(Which::kGrads); }
std::vector<std::vector<double>> NeuralCl::adam_m() { return gather(Which::kM); }
std::vector<std::vector<double>> NeuralCl::adam_v() { return gather(Which::kV); }

void NeuralCl::zero_grads() {
  for (auto& lvl : impl_->gw)
    for (auto& x : lvl) ctx_.fill_zero(x);
  for (auto& lvl : impl_->gb)
    for (auto& x : lvl) ctx_.fill_zero(x);
}

void NeuralCl::launch(cl_kernel k, size_t global) { ctx_.run(k, global, local_); }

// One inner level of the forward pass on m.lv[k] -> m.lv[k + 1] (whose arrays must exist): tight
// bounds, the encoder (unless `fixed`: lambda_in holds the splits), splits, propagation.
void NeuralCl::level_forward(int k, bool fixed, bool greedy, bool lists) {
  Impl& m = *impl_;
  const size_t B = m.B, M = m.M;
  Impl::Level& L = greedy ? m.gin[size_t(k)] : m.lv[size_t(k)];
  Impl::Level& C = greedy ? m.gout[size_t(k)] : m.lv[size_t(k) + 1];
  L.act.clear();
  L.point_act.clear();
  const size_t BN = B * L.N, rows = BN * 3;
  // Tight bounds, then the encoder on every (node, axis) row.
  cl_kernel kt = ctx_.kernel("tree_forward.cl", "node_tight_bounds", m.opts);
  args(kt, u32(L.N), u32(M), u32(L.S), m.points, L.list, L.first, L.count, L.tight);
  launch(kt, BN);
  if (!fixed) {
    const Buffer* x = nullptr;
    size_t li = 0;
    L.act.reserve(m.layers.size());  // x points into these vectors: no reallocation
    L.point_act.reserve(m.layers.size());
    // Layer li over n rows of `in`: appends its output to `outs` and returns it.
    auto dense = [&](size_t li_, const Buffer& in, size_t n, std::vector<Buffer>& outs) -> const Buffer& {
      const EncoderLayer& El = m.layers[li_];
      outs.push_back(m.reals(ctx_, n * size_t(El.out)));
      if (El.out % 16 == 0) {
        cl_kernel kd = ctx_.kernel("encoder_forward.cl", "dense_forward_tiled", m.opts);
        args(kd, u32(n), u32(El.in), u32(El.out), u32(El.relu), u32(1), in, m.w[size_t(k)][li_], m.b[size_t(k)][li_],
             outs.back());
        launch(kd, (n + 3) / 4 * size_t(El.out / 16));
      } else {
        cl_kernel kd = ctx_.kernel("encoder_forward.cl", "dense_forward", m.opts);
        args(kd, u32(El.in), u32(El.out), u32(El.relu), in, m.w[size_t(k)][li_], m.b[size_t(k)][li_], outs.back());
        launch(kd, n * size_t(El.out));
      }
      return outs.back();
    };
    if (cfg_.encoder.arch == "paper") {
      const size_t P = B * 3 * L.S;
      L.point_rows = m.reals(ctx_, P);
      cl_kernel kp = ctx_.kernel("encoder_forward.cl", "encoder_point_input", m.opts);
      args(kp, u32(L.N), u32(M), u32(L.S), m.points, L.list, L.first, L.count, L.tight, L.point_rows);
      launch(kp, rows);
      x = &L.point_rows;
      for (; li < m.layers.size() && m.layers[li].per_point; ++li) x = &dense(li, *x, P, L.point_act);
      size_t Cw = size_t(cfg_.encoder.summary_width());
      L.pooled = m.reals(ctx_, rows * Cw);
      cl_kernel kpool = ctx_.kernel("encoder_forward.cl", "mean_pool_forward", m.opts);
      args(kpool, u32(L.N), u32(L.S), u32(Cw), L.first, L.count, *x, L.pooled);
      launch(kpool, rows * Cw);
      x = &L.pooled;
    } else {
      const size_t H = size_t(cfg_.encoder.hist_bins), W = size_t(cfg_.encoder.summary_width());
      L.features = m.reals(ctx_, rows * W);
      cl_kernel ks = ctx_.kernel("encoder_forward.cl", "encoder_summary_compact", m.opts);
      args(ks, u32(L.N), u32(M), u32(L.S), u32(H), u32(W), m.points, L.list, L.first, L.count, L.box, L.tight,
           L.features);
      launch(ks, rows);
      x = &L.features;
    }
    for (; li < m.layers.size(); ++li) x = &dense(li, *x, rows, L.act);
    cl_kernel ko = ctx_.kernel("encoder_forward.cl", "encoder_output_forward", m.opts);
    args(ko, *x, L.lambda_local);
    launch(ko, rows);
  }
  // Splits, then the children: boxes, counts and lists.
  cl_kernel ksp = ctx_.kernel("tree_forward.cl", "split_forward", m.opts);
  args(ksp, u32(fixed ? 1 : 0), L.box, L.tight, L.count, L.lambda_local, L.lambda_in, L.split, L.lambda, L.clamped);
  launch(ksp, rows);
  if (lists) {
    cl_kernel kpr = ctx_.kernel("tree_forward.cl", "propagate_forward", m.opts);
    args(kpr, u32(L.N), u32(M), u32(L.S), m.points, L.list, L.first, L.count, L.box, L.split, C.box, C.first, C.count,
         C.list);
    launch(kpr, rows);
  } else {
    cl_kernel kpr = ctx_.kernel("tree_forward.cl", "propagate_count_forward", m.opts);
    args(kpr, u32(L.N), u32(M), u32(L.S), m.points, L.list, L.first, L.count, L.box, L.split, C.box, C.first, C.count);
    launch(kpr, rows);
  }
}

LossParts NeuralCl::forward(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots,
                            const std::vector<std::vector<double>>* fixed_lambda) {
  return forward_impl(clouds, roots, fixed_lambda, true);
}

double NeuralCl::forward_inference(const Cloud& cloud, const Box6& root) {
  return forward_impl({cloud}, {root}, nullptr, false).normalised[0];
}

// A batch's inputs on the device: the points [B, M, 3], every level's arrays for depth d, and the
// root level (each cloud's box, all M points in one list).
void NeuralCl::Impl::upload(cl::Context& ctx, const std::vector<Cloud>& clouds, const std::vector<Box6>& roots, int d) {
  std::vector<double> pts(B * M * 3);
  for (size_t c = 0; c < B; ++c)
    for (size_t i = 0; i < M; ++i)
      for (size_t a = 0; a < 3; ++a) pts[(c * M + i) * 3 + a] = clouds[c][i][a];
  points = reals(ctx, pts.size());
  put(ctx, points, pts);
  lv.clear();
  lv.resize(size_t(d) + 1);
  for (int k = 0; k <= d; ++k) alloc_level(ctx, lv[size_t(k)], level_nodes(k), M * size_t(std::pow(3, k)), B, k < d);
  {
    Level& L0 = lv[0];
    std::vector<double> box(B * 6);
    std::vector<uint32_t> count(B, uint32_t(M)), first(B, 0), list(B * M);
    for (size_t c = 0; c < B; ++c) {
      for (size_t q = 0; q < 6; ++q) box[c * 6 + q] = roots[c][q];
      for (size_t i = 0; i < M; ++i) list[c * M + i] = uint32_t(i);
    }
    put(ctx, L0.box, box);
    ctx.write(L0.count, count.data(), count.size() * 4);
    ctx.write(L0.first, first.data(), first.size() * 4);
    ctx.write(L0.list, list.data(), list.size() * 4);
  }
}

// Eq. 11 of the last forward: the mean squared normalised root cost and, with `penalty`, the
// mean of the bound penalty summed over the levels (Eq. 10).
LossParts NeuralCl::Impl::loss(cl::Context& ctx, const NeuralConfig& cfg, bool penalty) {
  const int d = cfg.depth;
  const double ci = cfg.cost.cost_intersect;
  LossParts lp;
  root_cost = get(ctx, lv[0].cost, B);
  for (double c : root_cost) {
    double nc = c / (ci * double(M));
    lp.normalised.push_back(nc);
    lp.tree += nc * nc / double(B);
  }
  if (penalty)
    for (int k = 0; k < d; ++k) {
      auto pen = get(ctx, lv[size_t(k)].penalty, B * lv[size_t(k)].N * 3);
      for (double p : pen) lp.bound += p / double(B);
    }
  return lp;
}

LossParts NeuralCl::forward_impl(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots,
                                 const std::vector<std::vector<double>>* fixed_lambda, bool training) {
  Timer timer;
  Impl& m = *impl_;
  const int d = cfg_.depth;
  if (clouds.empty() || clouds.size() != roots.size()) throw InvalidArgument("neural: need one root box per cloud");
  local_ = !training && ctx_.info().cpu ? 1 : 0;
  m.B = clouds.size();
  m.M = clouds[0].size();
  if (m.M == 0) throw InvalidArgument("neural: empty cloud");
  for (const Cloud& c : clouds)
    if (c.size() != m.M) throw InvalidArgument("neural: clouds of one batch need the same size");
  const size_t B = m.B;
  const double ct = cfg_.cost.cost_traversal, ci = cfg_.cost.cost_intersect;
  const cl_int kind = cl_int(cfg_.cost.kind);  // NKD_COST_SAH / NKD_COST_VVH
  const size_t rs = m.rs;
  auto R = [&](double v) { return RealArg{v, rs}; };

  m.upload(ctx_, clouds, roots, d);

  m.used_fixed = fixed_lambda != nullptr;
  for (int k = 0; k < d; ++k) {
    Impl::Level& L = m.lv[size_t(k)];
    const size_t rows = B * L.N * 3;
    if (fixed_lambda) {
      std::vector<double> lam(rows);
      for (size_t b = 0; b < B; ++b)
        std::copy((*fixed_lambda)[size_t(k)].begin(), (*fixed_lambda)[size_t(k)].end(),
                  lam.begin() + long(b * L.N * 3));
      m.put(ctx_, L.lambda_in, lam);
    }
    level_forward(k, fixed_lambda != nullptr, false, training || k + 1 < d);
    // Bound penalty (Eq. 10) of this level.
    if (!fixed_lambda && training) {
      cl_kernel kb = ctx_.kernel("loss.cl", "bound_penalty_forward", m.opts);
      args(kb, R(cfg_.bound_weight * (std::pow(2.0, d - k) - 1)), R(cfg_.huber_delta), L.count, L.lambda_local,
           L.penalty);
      launch(kb, rows);
    }
  }
  // Cost bottom-up.
  {
    Impl::Level& Ld = m.lv[size_t(d)];
    cl_kernel kl = ctx_.kernel("tree_forward.cl", "leaf_cost_forward", m.opts);
    args(kl, R(ci), Ld.count, Ld.cost);
    launch(kl, B * Ld.N);
  }
  for (int k = d - 1; k >= 0; --k) {
    Impl::Level& L = m.lv[size_t(k)];
    Impl::Level& C = m.lv[size_t(k) + 1];
    cl_kernel kc = ctx_.kernel("tree_forward.cl", "tree_cost_forward", m.opts);
    args(kc, u32(L.N), kind, R(cfg_.cost.radius), R(ct), R(ci), u32(cfg_.leaf_option), R(cfg_.softmin_t), L.count,
         L.box, C.box, C.cost, L.option_cost, L.weight, L.cost);
    launch(kc, B * L.N);
  }
  LossParts lp = m.loss(ctx_, cfg_, !fixed_lambda && training);
  m.have_forward = true;
  m.backward_ready = training;
  ms_forward = timer.ms();
  return lp;
}

std::vector<std::vector<GreedyNode>> NeuralCl::infer_greedy(const Cloud& cloud, const Box6& root, int depth) {
  Timer timer;
  Impl& m = *impl_;
  if (depth < 1 || depth > cfg_.depth) throw InvalidArgument("neural: greedy inference depth " + std::to_string(depth));
  if (cloud.empty()) throw InvalidArgument("neural: empty cloud");
  local_ = ctx_.info().cpu ? 1 : 0;
  const size_t M = cloud.size();
  m.B = 1;
  m.M = M;
  std::vector<double> pts(M * 3);
  for (size_t i = 0; i < M; ++i)
    for (size_t a = 0; a < 3; ++a) pts[i * 3 + a] = cloud[i][a];
  m.points = m.reals(ctx_, pts.size());
  m.put(ctx_, m.points, pts);
  // Level buffers sized once per cloud size and depth (<= 2^k chosen nodes on level k), reused.
  if (m.greedy_M != M || m.gin.size() < size_t(cfg_.depth)) {
    m.gin.clear();
    m.gout.clear();
    m.gin.resize(size_t(cfg_.depth));
    m.gout.resize(size_t(cfg_.depth));
    for (int k = 0; k < cfg_.depth; ++k) {
      m.alloc_level(ctx_, m.gin[size_t(k)], size_t(1) << k, M, 1, true);
      m.alloc_level(ctx_, m.gout[size_t(k)], size_t(6) << k, 3 * M, 1, false);
    }
    m.greedy_M = M;
  }
  // The current level holds only the nodes the greedy descent chose (<= 2^k), each point in one.
  std::vector<double> box(root.begin(), root.end());
  std::vector<uint32_t> count = {uint32_t(M)}, first = {0}, list(M);
  for (size_t i = 0; i < M; ++i) list[i] = uint32_t(i);
  std::vector<std::vector<GreedyNode>> out;
  for (int k = 0; k < depth; ++k) {
    const size_t N = count.size();
    // The level is padded with empty nodes to 2^k, so every cloud launches the kernels over the
    // same sizes: where the runtime picks the work-group size (any device but a CPU, see launch())
    // a new launch size can mean a new compile (on PoCL about 0.5 s). An empty node's outputs are
    // empty children, and nothing reads them.
    const size_t Np = size_t(1) << k;
    box.resize(Np * 6, 0.0);
    count.resize(Np, 0);
    first.resize(Np, uint32_t(list.size()));
    Impl::Level& L = m.gin[size_t(k)];
    Impl::Level& C = m.gout[size_t(k)];
    L.N = Np;
    C.N = 6 * Np;
    // Asynchronous transfers, one wait per level: PoCL's per-command latency dominates here.
    std::vector<char> box_dev = m.pack(box), split_dev(Np * 3 * m.rs), cbox_dev(6 * Np * 6 * m.rs);
    ctx_.write(L.box, box_dev.data(), box_dev.size(), 0, true);
    ctx_.write(L.count, count.data(), Np * 4, 0, true);
    ctx_.write(L.first, first.data(), Np * 4, 0, true);
    ctx_.write(L.list, list.data(), list.size() * 4, 0, true);  // fewer than M once leaves are chosen
    level_forward(k, false, true);
    std::vector<uint32_t> ccount(6 * Np), cfirst(6 * Np), clist(3 * M);
    ctx_.read(L.split, split_dev.data(), split_dev.size(), 0, true);
    ctx_.read(C.box, cbox_dev.data(), cbox_dev.size(), 0, true);
    ctx_.read(C.count, ccount.data(), 6 * Np * 4, 0, true);
    ctx_.read(C.first, cfirst.data(), 6 * Np * 4, 0, true);
    ctx_.read(C.list, clist.data(), 3 * M * 4, 0, true);
    ctx_.finish();
    std::vector<double> split = m.unpack(split_dev), cbox = m.unpack(cbox_dev);
    // Each node's axis by the one-level cost of its inferred offsets (§4.3); the next level keeps
    // the two children of that axis.
    std::vector<GreedyNode> nodes(N);
    std::vector<double> nbox;
    std::vector<uint32_t> ncount, nfirst, nlist;
    for (size_t n = 0; n < N; ++n) {
      if (count[n] == 0) continue;
      const int axis = greedy_axis(cfg_, n, count[n], &box[n * 6], cbox.data(), ccount.data());
      if (axis < 0) continue;
      nodes[n] = {axis, split[n * 3 + size_t(axis)], int(ncount.size()), int(ncount.size() + 1)};
      for (int side = 0; side < 2; ++side) {
        size_t c = child_index(n, axis, side);
        nbox.insert(nbox.end(), cbox.begin() + long(c * 6), cbox.begin() + long(c * 6 + 6));
        nfirst.push_back(uint32_t(nlist.size()));
        ncount.push_back(ccount[c]);
        nlist.insert(nlist.end(), clist.begin() + cfirst[c], clist.begin() + cfirst[c] + ccount[c]);
      }
    }
    out.push_back(std::move(nodes));
    if (ncount.empty()) break;
    box.swap(nbox);
    count.swap(ncount);
    first.swap(nfirst);
    list.swap(nlist);
  }
  m.have_forward = m.backward_ready = false;  // no backward after inference
  ms_forward = timer.ms();
  return out;
}

void NeuralCl::backward() {
  Impl& m = *impl_;
  if (!m.backward_ready) throw InvalidArgument("neural: backward needs a training forward before it");
  std::vector<double> g(m.B);
  const double ci = cfg_.cost.cost_intersect;
  for (size_t b = 0; b < m.B; ++b) {
    double nc = m.root_cost[b] / (ci * double(m.M));
    g[b] = 2 * nc / (ci * double(m.M)) / double(m.B);  // d(mean nc^2)/dC
  }
  backward(g, 1.0 / double(m.B));
}

// The backward ops, in the order NeuralCl::backward runs them. Each launches its kernels (named
// as the op in kernels/tree_backward.cl and encoder_backward.cl) on the last training forward's
// arrays.

// One dense layer backward: the gradient masked by the ReLU once (relu_backward), the parameter
// gradients (one pass for few rows, a blocked two-stage sum for many, in register tiles where the
// width allows) and, unless `grad_x` is null, the input gradient grad_y W^T (tiled: W transposed,
// then dense_forward_tiled). Summation orders are fixed: bit-reproducible.
void NeuralCl::Impl::dense_backward(cl::Context& ctx, size_t rows, const EncoderLayer& El, const Buffer& x,
                                    const Buffer& y, const Buffer& gy, const Buffer& weights, const Buffer& grad_w,
                                    const Buffer& grad_b, Buffer* grad_x) {
  const size_t I = size_t(El.in), O = size_t(El.out), P = I * O + O, block = 256;
  const Buffer* g = &gy;
  Buffer masked;
  if (El.relu) {
    masked = reals(ctx, rows * O);
    cl_kernel kr = ctx.kernel("encoder_backward.cl", "relu_backward", opts);
    args(kr, y, gy, masked);
    ctx.run(kr, rows * O);
    g = &masked;
  }
  if (rows <= 4 * block) {
    cl_kernel kp = ctx.kernel("encoder_backward.cl", "dense_backward_params", opts);
    args(kp, u32(rows), u32(I), u32(O), x, *g, grad_w, grad_b);
    ctx.run(kp, P);
  } else {
    const size_t blocks = (rows + block - 1) / block;
    Buffer partial = reals(ctx, blocks * P);
    if (O % 16 == 0) {
      cl_kernel k1 = ctx.kernel("encoder_backward.cl", "dense_backward_params_partial_tiled", opts);
      args(k1, u32(rows), u32(I), u32(O), u32(block), x, *g, partial);
      ctx.run(k1, blocks * ((I + 3) / 4 * (O / 16) + O / 16));
    } else {
      cl_kernel k1 = ctx.kernel("encoder_backward.cl", "dense_backward_params_partial", opts);
      args(k1, u32(rows), u32(I), u32(O), u32(block), x, *g, partial);
      ctx.run(k1, blocks * P);
    }
    cl_kernel k2 = ctx.kernel("encoder_backward.cl", "dense_backward_params_reduce", opts);
    args(k2, u32(I), u32(O), u32(blocks), partial, grad_w, grad_b);
    ctx.run(k2, P);
    ctx.finish();  // `partial` is released when this returns
  }
  Buffer wt;
  if (grad_x) {
    *grad_x = reals(ctx, rows * I);
    if (I % 16 == 0) {
      wt = reals(ctx, I * O);
      cl_kernel kt = ctx.kernel("encoder_backward.cl", "transpose", opts);
      args(kt, u32(I), u32(O), weights, wt);
      ctx.run(kt, I * O);
      cl_kernel kd = ctx.kernel("encoder_forward.cl", "dense_forward_tiled", opts);
      args(kd, u32(rows), u32(O), u32(I), u32(0), u32(0), *g, wt, wt, *grad_x);  // no bias: not read
      ctx.run(kd, (rows + 3) / 4 * (I / 16));
    } else {
      cl_kernel ki = ctx.kernel("encoder_backward.cl", "dense_backward_input", opts);
      args(ki, u32(I), u32(O), *g, weights, *grad_x);
      ctx.run(ki, rows * I);
    }
  }
  ctx.finish();  // `masked` and `wt` are released when this returns
}

// dL/dC top-down: each level's node costs from its children's (tree_cost_backward), then the
// leaves' counts (leaf_cost_backward) and, for the marginal count gradient, their points'
// marginal costs (leaf_marginal_backward).
void NeuralCl::Impl::tree_cost_backward(cl::Context& ctx, const NeuralConfig& cfg) {
  const int d = cfg.depth;
  const cl_int kind = cl_int(cfg.cost.kind);  // NKD_COST_SAH / NKD_COST_VVH
  auto R = [&](double v) { return RealArg{v, rs}; };
  const double ci = cfg.cost.cost_intersect;
  for (int k = 0; k < d; ++k) {
    Level& L = lv[size_t(k)];
    Level& C = lv[size_t(k) + 1];
    cl_kernel kb = ctx.kernel("tree_backward.cl", "tree_cost_backward", opts);
    args(kb, u32(L.N), kind, R(cfg.cost.radius), R(ci), L.count, L.box, C.box, L.weight, L.grad_cost, L.grad_count,
         C.grad_cost);
    ctx.run(kb, B * L.N);
  }
  Level& Ld = lv[size_t(d)];
  cl_kernel kl = ctx.kernel("tree_backward.cl", "leaf_cost_backward", opts);
  args(kl, R(ci), Ld.grad_cost, Ld.grad_count);
  ctx.run(kl, B * Ld.N);
  ctx.fill_zero(Ld.grad_box);
  if (cfg.count_gradient == CountGradient::kMarginal) {
    cl_kernel km = ctx.kernel("tree_backward.cl", "leaf_marginal_backward", opts);
    args(km, u32(Ld.N), u32(Ld.S), Ld.first, Ld.count, Ld.grad_count, Ld.marginal);
    ctx.run(km, B * Ld.N);
  }
}

// Level k's boxes and splits: the points' marginal costs (point_marginal_backward, marginal count
// gradient only), then split_backward (box measures, the count gradient, the bound penalty).
void NeuralCl::Impl::split_backward(cl::Context& ctx, const NeuralConfig& cfg, int k, double bound_scale) {
  const int d = cfg.depth;
  const cl_int kind = cl_int(cfg.cost.kind);
  auto R = [&](double v) { return RealArg{v, rs}; };
  Level& L = lv[size_t(k)];
  Level& C = lv[size_t(k) + 1];
  double penalty_scale = used_fixed ? 0.0 : bound_scale * cfg.bound_weight * (std::pow(2.0, d - k) - 1);
  if (cfg.count_gradient == CountGradient::kMarginal) {
    cl_kernel km = ctx.kernel("tree_backward.cl", "point_marginal_backward", opts);
    args(km, u32(L.N), u32(M), u32(L.S), points, L.list, L.first, L.count, L.split, L.grad_count, C.first, C.marginal,
         L.marginal);
    ctx.run(km, B * L.N);
  }
  const uint32_t count_mode = uint32_t(cfg.count_gradient);  // NKD_COUNT_GRADIENT_*
  cl_kernel ks = ctx.kernel("tree_backward.cl", "split_backward", opts);
  args(ks, u32(L.N), u32(M), u32(L.S), kind, R(cfg.cost.radius), u32(count_mode), R(cfg.count_eps), R(penalty_scale),
       R(cfg.huber_delta), points, L.list, L.first, L.count, L.box, L.tight, L.split, L.lambda, L.clamped,
       L.lambda_local, L.weight, L.grad_cost, C.box, C.cost, C.grad_count, C.list, C.first, C.count, C.marginal,
       C.grad_box, L.grad_box, L.grad_split, L.grad_lambda_local);
  ctx.run(ks, B * L.N);
}

// Level k's encoder: dense layers last to first (grad wrt y = grad wrt lambda'), then the mean and
// the per-point layers for the paper architecture.
void NeuralCl::Impl::encoder_backward(cl::Context& ctx, const NeuralConfig& cfg, int k) {
  Level& L = lv[size_t(k)];
  const size_t rows = B * L.N * 3;
  size_t first_dense = 0;
  while (first_dense < layers.size() && layers[first_dense].per_point) ++first_dense;
  Buffer g_cur = reals(ctx, rows);
  ctx.copy(L.grad_lambda_local, g_cur, rows * rs);  // lambda' = 0.5 + y, so dL/dy = dL/dlambda'
  for (size_t li = layers.size(); li-- > first_dense;) {
    const EncoderLayer& El = layers[li];
    const Buffer& x =
        li == first_dense ? (cfg.encoder.arch == "paper" ? L.pooled : L.features) : L.act[li - first_dense - 1];
    const Buffer& y = L.act[li - first_dense];
    const bool last = li == first_dense && cfg.encoder.arch != "paper";  // no gradient into the histogram
    Buffer g_in;
    dense_backward(ctx, rows, El, x, y, g_cur, w[size_t(k)][li], gw[size_t(k)][li], gb[size_t(k)][li],
                   last ? nullptr : &g_in);
    if (last) break;
    g_cur = std::move(g_in);
  }
  if (cfg.encoder.arch == "paper") {
    const size_t P = B * 3 * L.S, Cw = size_t(cfg.encoder.summary_width());
    Buffer gp = reals(ctx, P * Cw);
    cl_kernel kpool = ctx.kernel("encoder_backward.cl", "mean_pool_backward", opts);
    args(kpool, u32(L.N), u32(L.S), u32(Cw), L.first, L.count, g_cur, gp);
    ctx.run(kpool, rows * Cw);
    for (size_t li = first_dense; li-- > 0;) {
      const EncoderLayer& El = layers[li];
      const Buffer& x = li == 0 ? L.point_rows : L.point_act[li - 1];
      const Buffer& y = L.point_act[li];
      Buffer g_in;
      dense_backward(ctx, P, El, x, y, gp, w[size_t(k)][li], gw[size_t(k)][li], gb[size_t(k)][li],
                     li == 0 ? nullptr : &g_in);
      if (li == 0) break;
      gp = std::move(g_in);
    }
  }
}

void NeuralCl::backward(const std::vector<double>& grad_root, double bound_scale) {
  Timer timer;
  Impl& m = *impl_;
  if (!m.backward_ready) throw InvalidArgument("neural: backward needs a training forward before it");
  if (grad_root.size() != m.B) throw InvalidArgument("neural: one root gradient per cloud");
  m.put(ctx_, m.lv[0].grad_cost, grad_root);
  m.tree_cost_backward(ctx_, cfg_);
  // Boxes, splits and encoders bottom-up.
  for (int k = cfg_.depth - 1; k >= 0; --k) {
    m.split_backward(ctx_, cfg_, k, bound_scale);
    if (m.used_fixed) continue;
    m.encoder_backward(ctx_, cfg_, k);
    ctx_.finish();
  }
  ctx_.finish();
  ms_backward = timer.ms();
}

void NeuralCl::adam(double lr, int t, double grad_scale, double beta1, double beta2, double eps) {
  Impl& m = *impl_;
  const size_t rs = m.rs;
  auto R = [&](double v) { return RealArg{v, rs}; };
  double c1 = 1 - std::pow(beta1, t), c2 = 1 - std::pow(beta2, t);
  cl_kernel k = ctx_.kernel("adam.cl", "adam_step", m.opts);
  for (size_t lv = 0; lv < m.w.size(); ++lv)
    for (size_t l = 0; l < m.layers.size(); ++l) {
      const EncoderLayer& El = m.layers[l];
      args(k, R(lr), R(beta1), R(beta2), R(eps), R(c1), R(c2), R(grad_scale), m.gw[lv][l], m.mw[lv][l], m.vw[lv][l],
           m.w[lv][l]);
      ctx_.run(k, size_t(El.in * El.out));
      args(k, R(lr), R(beta1), R(beta2), R(eps), R(c1), R(c2), R(grad_scale), m.gb[lv][l], m.mb[lv][l], m.vb[lv][l],
           m.b[lv][l]);
      ctx_.run(k, size_t(El.out));
    }
  ctx_.finish();
}

LevelArrays NeuralCl::level(int k, bool full) {
  Impl& m = *impl_;
  if (!(full ? m.backward_ready : m.have_forward) || k < 0 || k > cfg_.depth)
    throw InvalidArgument("neural: no level " + std::to_string(k) + (full ? " with every array" : ""));
  Impl::Level& L = m.lv[size_t(k)];
  LevelArrays a;
  size_t BN = m.B * L.N;
  a.nodes = L.N;
  a.list_per_cloud = L.S;
  a.box = m.get(ctx_, L.box, BN * 6);
  a.count = m.get_u32(ctx_, L.count, BN);
  if (!full) {
    if (k < cfg_.depth) {
      a.split = m.get(ctx_, L.split, BN * 3);
      a.option_cost = m.get(ctx_, L.option_cost, BN * 4);
    }
    return a;
  }
  a.first = m.get_u32(ctx_, L.first, BN);
  a.list = m.get_u32(ctx_, L.list, m.B * L.S);
  a.cost = m.get(ctx_, L.cost, BN);
  a.grad_cost = m.get(ctx_, L.grad_cost, BN);
  a.grad_count = m.get(ctx_, L.grad_count, BN);
  a.grad_box = m.get(ctx_, L.grad_box, BN * 6);
  if (cfg_.count_gradient == CountGradient::kMarginal) a.marginal = m.get(ctx_, L.marginal, m.B * L.S);
  if (k < cfg_.depth) {
    a.tight = m.get(ctx_, L.tight, BN * 6);
    a.lambda_local = m.get(ctx_, L.lambda_local, BN * 3);
    a.lambda = m.get(ctx_, L.lambda, BN * 3);
    a.split = m.get(ctx_, L.split, BN * 3);
    a.clamped.resize(BN * 3);
    ctx_.read(L.clamped, a.clamped.data(), BN * 3);
    a.option_cost = m.get(ctx_, L.option_cost, BN * 4);
    a.weight = m.get(ctx_, L.weight, BN * 4);
    a.grad_split = m.get(ctx_, L.grad_split, BN * 3);
    a.grad_lambda_local = m.get(ctx_, L.grad_lambda_local, BN * 3);
  }
  return a;
}

}  // namespace nkd
