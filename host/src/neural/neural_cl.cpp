// SPDX-License-Identifier: MIT
// Host side of the OpenCL neural builder: parameters, batches and the level loop over the ops
// (nkd/neural/ops.h, nkd/neural/level_loop.h). No maths here.
#include "nkd/neural/neural_cl.h"

#include <cmath>

#include "nkd/core/error.h"
#include "nkd/core/timer.h"
#include "nkd/neural/level_loop.h"
#include "nkd/neural/ops.h"

namespace nkd {

using cl::Buffer;

struct NeuralCl::Impl {
  Impl(cl::Context& ctx, bool fp64) : x(ctx, fp64) {}
  ops::Device x;
  std::vector<EncoderLayer> layers;
  std::vector<ops::DeviceParams> w, g, m, v;  // per level: parameters, gradients, Adam's moments
  std::vector<ops::DeviceLevel> lv;           // the last forward's levels
  std::vector<ops::DeviceLevel> gin, gout;    // greedy inference: chosen nodes per level, their children
  size_t greedy_M = 0;                        // the point count gin/gout were sized for (0: none)
  ops::DevicePoints points;
  bool have_forward = false, used_fixed = false;
  bool backward_ready = false;  ///< the last forward was a training forward (lists, penalty)
  std::vector<double> root_cost;

  std::vector<ops::DeviceParams>& which(Which k) {
    return k == Which::kParams ? w : k == Which::kM ? m : k == Which::kV ? v : g;
  }
  void upload(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots, int d);
  LossParts loss(const NeuralConfig& cfg, bool penalty);
  std::vector<GreedyNode> greedy_level(const NeuralConfig& cfg, int k, std::vector<double>& box,
                                       std::vector<uint32_t>& count, std::vector<uint32_t>& first,
                                       std::vector<uint32_t>& list);
};

NeuralCl::NeuralCl(cl::Context& ctx, const NeuralConfig& cfg, bool fp64, Programs programs)
    : ctx_(ctx), cfg_(cfg), fp64_(fp64) {
  cfg_.validate();
  impl_ = std::make_unique<Impl>(ctx, fp64);
  Impl& m = *impl_;
  m.layers = encoder_layers(cfg_.encoder);
  const size_t d = size_t(cfg_.depth);
  for (auto* set : {&m.w, &m.g, &m.m, &m.v}) {
    set->resize(d);
    for (ops::DeviceParams& p : *set)
      for (const EncoderLayer& l : m.layers) {
        p.w.push_back(m.x.reals(size_t(l.in) * size_t(l.out)));
        p.b.push_back(m.x.reals(size_t(l.out)));
        ctx.fill_zero(p.w.back());
        ctx.fill_zero(p.b.back());
      }
  }
  // Build the programs now (PoCL compiles or loads its cache), so no timed call pays for it.
  Timer t;
  for (const char* f :
       {"encoder_forward.cl", "tree_forward.cl", "encoder_backward.cl", "tree_backward.cl", "loss.cl", "adam.cl"}) {
    if (programs == Programs::kInference && std::string(f) == "encoder_backward.cl") break;
    ctx.program(f, m.x.options());
  }
  ms_setup = t.ms();
}

NeuralCl::~NeuralCl() = default;

void NeuralCl::scatter(Which which, const std::vector<std::vector<double>>& p) {
  Impl& m = *impl_;
  std::vector<ops::DeviceParams>& set = m.which(which);
  if (p.size() != size_t(cfg_.depth)) throw InvalidArgument("neural: need one encoder per level");
  for (size_t k = 0; k < p.size(); ++k) {
    if (p[k].size() != cfg_.encoder.parameter_count())
      throw InvalidArgument("neural: level " + std::to_string(k) + " has " + std::to_string(p[k].size()) +
                            " parameters, the encoder needs " + std::to_string(cfg_.encoder.parameter_count()));
    for (size_t l = 0; l < m.layers.size(); ++l) {
      const EncoderLayer& L = m.layers[l];
      auto at = [&](size_t off) { return p[k].begin() + long(off); };
      m.x.put(set[k].w[l], std::vector<double>(at(L.w), at(L.w + size_t(L.in * L.out))));
      m.x.put(set[k].b[l], std::vector<double>(at(L.b), at(L.b + size_t(L.out))));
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
  const std::vector<ops::DeviceParams>& set = m.which(which);
  std::vector<std::vector<double>> out(size_t(cfg_.depth), std::vector<double>(cfg_.encoder.parameter_count()));
  for (size_t k = 0; k < out.size(); ++k)
    for (size_t l = 0; l < m.layers.size(); ++l) {
      const EncoderLayer& L = m.layers[l];
      auto wv = m.x.get(set[k].w[l], size_t(L.in * L.out));
      auto bv = m.x.get(set[k].b[l], size_t(L.out));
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
  for (ops::DeviceParams& p : impl_->g) {
    for (Buffer& b : p.w) ctx_.fill_zero(b);
    for (Buffer& b : p.b) ctx_.fill_zero(b);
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
void NeuralCl::Impl::upload(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots, int d) {
  const size_t B = clouds.size(), M = clouds[0].size();
  std::vector<double> pts(B * M * 3);
  for (size_t c = 0; c < B; ++c)
    for (size_t i = 0; i < M; ++i)
      for (size_t a = 0; a < 3; ++a) pts[(c * M + i) * 3 + a] = clouds[c][i][a];
  points = x.points(pts, B, M);
  lv.clear();
  lv.resize(size_t(d) + 1);
  for (int k = 0; k <= d; ++k) x.alloc_level(lv[size_t(k)], B, level_nodes(k), M * size_t(std::pow(3, k)), k < d);
  HostLevel root;
  root.box.resize(B * 6);
  root.count.assign(B, uint32_t(M));
  root.first.assign(B, 0);
  root.list.resize(B * M);
  for (size_t c = 0; c < B; ++c) {
    for (size_t q = 0; q < 6; ++q) root.box[c * 6 + q] = roots[c][q];
    for (size_t i = 0; i < M; ++i) root.list[c * M + i] = uint32_t(i);
  }
  x.upload(root, lv[0]);
}

// Eq. 11 of the last forward: the mean squared normalised root cost and, with `penalty`, the
// mean of the bound penalty summed over the levels (Eq. 10).
LossParts NeuralCl::Impl::loss(const NeuralConfig& cfg, bool penalty) {
  const size_t B = points.batch, M = points.count;
  LossParts lp;
  root_cost = x.get(lv[0].cost, B);
  for (double c : root_cost) {
    double nc = c / top_normaliser(cfg.cost, double(M));
    lp.normalised.push_back(nc);
    lp.tree += nc * nc / double(B);
  }
  if (penalty)
    for (int k = 0; k < cfg.depth; ++k)
      for (double p : x.get(lv[size_t(k)].penalty, B * lv[size_t(k)].nodes * 3)) lp.bound += p / double(B);
  return lp;
}

LossParts NeuralCl::forward_impl(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots,
                                 const std::vector<std::vector<double>>* fixed_lambda, bool training) {
  Timer timer;
  Impl& m = *impl_;
  const int d = cfg_.depth;
  if (clouds.empty() || clouds.size() != roots.size()) throw InvalidArgument("neural: need one root box per cloud");
  if (clouds[0].empty()) throw InvalidArgument("neural: empty cloud");
  for (const Cloud& c : clouds)
    if (c.size() != clouds[0].size()) throw InvalidArgument("neural: clouds of one batch need the same size");
  // Inference on a CPU device launches work-groups of one work-item: PoCL then builds one
  // work-group function per kernel instead of one per launch size, and does not vectorise the
  // per-node point loops across work-items (kernels/README.md).
  m.x.local = !training && ctx_.info().cpu ? 1 : 0;
  m.upload(clouds, roots, d);
  m.used_fixed = fixed_lambda != nullptr;
  if (fixed_lambda)
    for (int k = 0; k < d; ++k) {
      const std::vector<double>& lam = (*fixed_lambda)[size_t(k)];
      std::vector<double> batch;
      for (size_t b = 0; b < clouds.size(); ++b) batch.insert(batch.end(), lam.begin(), lam.end());
      m.x.need_reals("forward", "lambda_in", m.lv[size_t(k)].lambda_in, batch.size());
      m.x.put(m.lv[size_t(k)].lambda_in, batch);
    }
  level_loop::tree_forward(m.x, cfg_, m.points, m.lv, fixed_lambda ? nullptr : &m.w, training,
                           training || !cfg_.cost.leaf.linear());
  LossParts lp = m.loss(cfg_, !fixed_lambda && training);
  m.have_forward = true;
  m.backward_ready = training;
  ms_forward = timer.ms();
  return lp;
}

// Level k of a greedy descent on the chosen nodes (box, count, first, list: root space, padded
// here): the level's ops on the device, then each node's axis by the one-level cost of its
// inferred offsets (§4.3). On return the arrays hold the next level's chosen nodes.
std::vector<GreedyNode> NeuralCl::Impl::greedy_level(const NeuralConfig& cfg, int k, std::vector<double>& box,
                                                     std::vector<uint32_t>& count, std::vector<uint32_t>& first,
                                                     std::vector<uint32_t>& list) {
  cl::Context& ctx = x.context();
  const size_t N = count.size(), M = points.count, rs = x.real_size();
  // The level is padded with empty nodes to 2^k, so every cloud launches the kernels over the
  // same sizes: where the runtime picks the work-group size (any device but a CPU) a new launch
  // size can mean a new compile (on PoCL about 0.5 s). An empty node's outputs are empty
  // children, and nothing reads them.
  const size_t Np = size_t(1) << k;
  box.resize(Np * 6, 0.0);
  count.resize(Np, 0);
  first.resize(Np, uint32_t(list.size()));
  ops::DeviceLevel& L = gin[size_t(k)];
  ops::DeviceLevel& C = gout[size_t(k)];
  L.nodes = Np;
  C.nodes = 6 * Np;
  // Asynchronous transfers, one wait per level: PoCL's per-command latency dominates here.
  const std::vector<char> box_dev = x.pack(box);
  ctx.write(L.box, box_dev.data(), box_dev.size(), 0, true);
  ctx.write(L.count, count.data(), Np * 4, 0, true);
  ctx.write(L.first, first.data(), Np * 4, 0, true);
  ctx.write(L.list, list.data(), list.size() * 4, 0, true);  // fewer than M once leaves are chosen
  level_loop::level_forward(x, cfg, points, &w[size_t(k)], L, C, true);
  const bool surface = cfg.surface_radius > 0;
  std::vector<char> split_dev(Np * 3 * rs), cbox_dev(6 * Np * 6 * rs), surface_dev(surface ? Np * 12 * rs : 0);
  std::vector<uint32_t> ccount(6 * Np), cfirst(6 * Np), clist(3 * M);
  ctx.read(L.split, split_dev.data(), split_dev.size(), 0, true);
  ctx.read(C.box, cbox_dev.data(), cbox_dev.size(), 0, true);
  ctx.read(C.count, ccount.data(), 6 * Np * 4, 0, true);
  ctx.read(C.first, cfirst.data(), 6 * Np * 4, 0, true);
  ctx.read(C.list, clist.data(), 3 * M * 4, 0, true);
  if (surface) ctx.read(L.surface, surface_dev.data(), surface_dev.size(), 0, true);
  ctx.finish();
  const std::vector<double> split = x.unpack(split_dev), cbox = x.unpack(cbox_dev), sw = x.unpack(surface_dev);
  // The next level keeps the two children of each node's axis.
  std::vector<GreedyNode> nodes(N);
  std::vector<double> nbox;
  std::vector<uint32_t> ncount, nfirst, nlist;
  for (size_t n = 0; n < N; ++n) {
    if (count[n] == 0) continue;
    const int axis =
        greedy_axis(cfg, n, count[n], &box[n * 6], cbox.data(), ccount.data(), surface ? &sw[n * 12] : nullptr);
    if (axis < 0) continue;
    nodes[n] = {axis, split[n * 3 + size_t(axis)], int(ncount.size()), int(ncount.size() + 1)};
    for (int side = 0; side < 2; ++side) {
      const size_t c = child_index(n, axis, side);
      nbox.insert(nbox.end(), cbox.begin() + long(c * 6), cbox.begin() + long(c * 6 + 6));
      nfirst.push_back(uint32_t(nlist.size()));
      ncount.push_back(ccount[c]);
      nlist.insert(nlist.end(), clist.begin() + cfirst[c], clist.begin() + cfirst[c] + ccount[c]);
    }
  }
  box.swap(nbox);
  count.swap(ncount);
  first.swap(nfirst);
  list.swap(nlist);
  return nodes;
}

std::vector<std::vector<GreedyNode>> NeuralCl::infer_greedy(const Cloud& cloud, const Box6& root, int depth) {
  Timer timer;
  Impl& m = *impl_;
  if (depth < 1 || depth > cfg_.depth) throw InvalidArgument("neural: greedy inference depth " + std::to_string(depth));
  if (cloud.empty()) throw InvalidArgument("neural: empty cloud");
  m.x.local = ctx_.info().cpu ? 1 : 0;
  const size_t M = cloud.size();
  std::vector<double> pts(M * 3);
  for (size_t i = 0; i < M; ++i)
    for (size_t a = 0; a < 3; ++a) pts[i * 3 + a] = cloud[i][a];
  m.points = m.x.points(pts, 1, M);
  // Level buffers sized once per cloud size and depth (<= 2^k chosen nodes on level k), reused.
  if (m.greedy_M != M || m.gin.size() < size_t(cfg_.depth)) {
    m.gin.clear();
    m.gout.clear();
    m.gin.resize(size_t(cfg_.depth));
    m.gout.resize(size_t(cfg_.depth));
    for (int k = 0; k < cfg_.depth; ++k) {
      m.x.alloc_level(m.gin[size_t(k)], 1, size_t(1) << k, M, true);
      m.x.alloc_level(m.gout[size_t(k)], 1, size_t(6) << k, 3 * M, false);
    }
    m.greedy_M = M;
  }
  // The current level holds only the nodes the greedy descent chose (<= 2^k), each point in one.
  std::vector<double> box(root.begin(), root.end());
  std::vector<uint32_t> count = {uint32_t(M)}, first = {0}, list(M);
  for (size_t i = 0; i < M; ++i) list[i] = uint32_t(i);
  std::vector<std::vector<GreedyNode>> out;
  for (int k = 0; k < depth && !count.empty(); ++k) out.push_back(m.greedy_level(cfg_, k, box, count, first, list));
  m.have_forward = m.backward_ready = false;  // no backward after inference
  ms_forward = timer.ms();
  return out;
}

void NeuralCl::backward() {
  Impl& m = *impl_;
  if (!m.backward_ready) throw InvalidArgument("neural: backward needs a training forward before it");
  const size_t B = m.points.batch, M = m.points.count;
  std::vector<double> g(B);
  const double norm = top_normaliser(cfg_.cost, double(M));
  for (size_t b = 0; b < B; ++b) {
    double nc = m.root_cost[b] / norm;
    g[b] = 2 * nc / norm / double(B);  // d(mean nc^2)/dC
  }
  backward(g, 1.0 / double(B));
}

void NeuralCl::backward(const std::vector<double>& grad_root, double bound_scale) {
  Timer timer;
  Impl& m = *impl_;
  if (!m.backward_ready) throw InvalidArgument("neural: backward needs a training forward before it");
  if (grad_root.size() != m.points.batch) throw InvalidArgument("neural: one root gradient per cloud");
  m.x.put(m.lv[0].grad_cost, grad_root);
  level_loop::tree_backward(m.x, cfg_, m.points, m.lv, m.used_fixed ? nullptr : &m.w, &m.g, bound_scale);
  ctx_.finish();
  ms_backward = timer.ms();
}

void NeuralCl::adam(double lr, int t, double grad_scale, double beta1, double beta2, double eps) {
  Impl& m = *impl_;
  const AdamStep s{lr, t, grad_scale, beta1, beta2, eps};
  for (size_t k = 0; k < m.w.size(); ++k)
    for (size_t l = 0; l < m.layers.size(); ++l) {
      ops::adam_step(m.x, s, m.w[k].w[l], m.g[k].w[l], m.m[k].w[l], m.v[k].w[l]);
      ops::adam_step(m.x, s, m.w[k].b[l], m.g[k].b[l], m.m[k].b[l], m.v[k].b[l]);
    }
  ctx_.finish();
}

LevelArrays NeuralCl::level(int k, bool full) {
  Impl& m = *impl_;
  if (!(full ? m.backward_ready : m.have_forward) || k < 0 || k > cfg_.depth)
    throw InvalidArgument("neural: no level " + std::to_string(k) + (full ? " with every array" : ""));
  const ops::DeviceLevel& L = m.lv[size_t(k)];
  const bool inner = k < cfg_.depth;
  if (full) {
    LevelArrays a = m.x.download(L, inner, true);
    if (cfg_.count_gradient != CountGradient::kMarginal) a.marginal.clear();
    return a;
  }
  // What inference reads: boxes, counts, splits and the options' costs.
  LevelArrays a;
  a.batch = L.batch;
  a.nodes = L.nodes;
  a.list_per_cloud = L.list_per_cloud;
  const size_t BN = L.batch * L.nodes;
  a.box = m.x.get(L.box, BN * 6);
  a.count = m.x.get_u32(L.count, BN);
  if (inner) {
    a.split = m.x.get(L.split, BN * 3);
    a.option_cost = m.x.get(L.option_cost, BN * 4);
    if (cfg_.surface_radius > 0) a.surface = m.x.get(L.surface, BN * 12);
  }
  return a;
}

}  // namespace nkd
