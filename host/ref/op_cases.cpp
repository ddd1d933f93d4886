// SPDX-License-Identifier: MIT
#include "op_cases.h"

#include <cmath>
#include <limits>
#include <random>

#include "nkd/core/error.h"
#include "nkd/neural/level_loop.h"

namespace nkd::ref::cases {
namespace {

// One case from a generic body f(x, pts, L, C, cfg), instantiated for both executors.
template <class F>
OpCase make_case(const char* op, int level, std::vector<std::string> outputs, std::vector<std::string> accumulates,
                 F f) {
  OpCase c;
  c.op = op;
  c.level = level;
  c.outputs = std::move(outputs);
  c.accumulates = std::move(accumulates);
  c.host = [f](Host& x, const State& s, Level& L, Level& C) { f(x, s.pts, L, C, s.cfg); };
  c.device = [f](ops::Device& x, const State& s, const DeviceState& d, ops::DeviceLevel& L, ops::DeviceLevel& C) {
    f(x, d.pts, L, C, s.cfg);
  };
  return c;
}

}  // namespace

std::vector<double> encoder_params(const EncoderConfig& c, uint64_t seed, double last_scale, double bias_scale) {
  std::mt19937_64 rng(seed);
  std::vector<double> p(c.parameter_count());
  for (const EncoderLayer& l : encoder_layers(c)) {
    const double lim = std::sqrt(6.0 / l.in);
    std::uniform_real_distribution<double> u(-lim, lim);
    for (int i = 0; i < l.in * l.out; ++i) p[l.w + size_t(i)] = u(rng) * (l.relu ? 1.0 : last_scale);
    for (int o = 0; o < l.out; ++o) p[l.b + size_t(o)] = bias_scale * u(rng);
  }
  return p;
}

std::vector<std::array<double, 3>> clustered_cloud(size_t m, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> g(0.0, 0.15);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  std::vector<std::array<double, 3>> c(m);
  for (size_t i = 0; i < m; ++i) {
    const double cx = i % 4 == 0 ? 0.25 : 0.65;
    c[i] = {std::clamp(cx + g(rng), 0.0, 1.0), std::clamp(0.5 + g(rng), 0.0, 1.0), 0.6 * u(rng)};
  }
  return c;
}

State make_state(const NeuralConfig& cfg, size_t B, size_t M, uint64_t seed) {
  State s;
  s.cfg = cfg;
  for (int k = 0; k < cfg.depth; ++k)
    s.params.push_back(encoder_params(cfg.encoder, seed + 7 + uint64_t(k), 0.3, 0.05));
  s.grads.assign(s.params.size(), std::vector<double>(cfg.encoder.parameter_count(), 0.0));
  std::vector<std::vector<Level>> per_level(size_t(cfg.depth) + 1);
  std::vector<double> xyz;
  for (size_t b = 0; b < B; ++b) {
    const auto cloud = clustered_cloud(M, seed + 100 + b);
    Box root{1e30, 1e30, 1e30, -1e30, -1e30, -1e30};
    for (const auto& p : cloud)
      for (size_t a = 0; a < 3; ++a) root[a] = std::min(root[a], p[a]), root[3 + a] = std::max(root[3 + a], p[a]);
    ExpandedTree t = tree_forward(cfg, cloud, root, s.params);
    const double g = 2 * t.normalised / top_normaliser(cfg.cost, double(M)) / double(B);
    tree_backward(cfg, cloud, t, g, 1.0 / double(B), s.params, &s.grads);
    for (size_t k = 0; k < t.levels.size(); ++k) per_level[k].push_back(std::move(t.levels[k]));
    for (const auto& p : cloud) xyz.insert(xyz.end(), p.begin(), p.end());
  }
  for (auto& l : per_level) s.lv.push_back(join_batch(l));
  s.pts = Host().points(xyz, B, M);
  return s;
}

ops::DeviceParams device_params(ops::Device& x, const EncoderConfig& c, const std::vector<double>& flat) {
  ops::DeviceParams p;
  for (const EncoderLayer& l : encoder_layers(c)) {
    p.w.push_back(x.reals(size_t(l.in * l.out)));
    p.b.push_back(x.reals(size_t(l.out)));
    x.put(p.w.back(), std::vector<double>(flat.begin() + long(l.w), flat.begin() + long(l.w + size_t(l.in * l.out))));
    x.put(p.b.back(), std::vector<double>(flat.begin() + long(l.b), flat.begin() + long(l.b + size_t(l.out))));
  }
  return p;
}

std::vector<double> host_params(ops::Device& x, const EncoderConfig& c, const ops::DeviceParams& p) {
  std::vector<double> flat(c.parameter_count());
  const std::vector<EncoderLayer> layers = encoder_layers(c);
  for (size_t i = 0; i < layers.size(); ++i) {
    const EncoderLayer& l = layers[i];
    const std::vector<double> w = x.get(p.w[i], size_t(l.in * l.out)), b = x.get(p.b[i], size_t(l.out));
    std::copy(w.begin(), w.end(), flat.begin() + long(l.w));
    std::copy(b.begin(), b.end(), flat.begin() + long(l.b));
  }
  return flat;
}

DeviceState upload_state(ops::Device& x, const State& s) {
  DeviceState d;
  d.pts = x.points(s.pts.xyz, s.pts.batch, s.pts.count);
  for (const auto& p : s.params) d.params.push_back(device_params(x, s.cfg.encoder, p));
  return d;
}

std::vector<OpCase> tree_op_cases(const NeuralConfig& cfg) {
  const int d = cfg.depth, k = d - 1;  // the last inner level: its child level is the leaves
  const double gamma = level_loop::bound_gamma(d, k);
  std::vector<OpCase> v;
  v.push_back(
      make_case("node_tight_bounds", 0, {"tight"}, {},
                [](auto& x, const auto& pts, auto& L, auto&, const NeuralConfig&) { node_tight_bounds(x, pts, L); }));
  v.push_back(make_case("split_forward", k, {"split", "lambda", "clamped"}, {},
                        [](auto& x, const auto&, auto& L, auto&, const NeuralConfig&) { split_forward(x, false, L); }));
  v.push_back(make_case(
      "propagate_forward", 1, {"C.box", "C.first", "C.count", "C.list"}, {},
      [](auto& x, const auto& pts, auto& L, auto& C, const NeuralConfig&) { propagate_forward(x, pts, L, C, true); }));
  if (cfg.surface_radius > 0)
    v.push_back(make_case("surface_weight_forward", k, {"surface"}, {},
                          [](auto& x, const auto& pts, auto& L, auto&, const NeuralConfig& c) {
                            surface_weight_forward(x, c, pts, L);
                          }));
  v.push_back(make_case("bound_penalty_forward", 1, {"penalty"}, {},
                        [d](auto& x, const auto&, auto& L, auto&, const NeuralConfig& c) {
                          bound_penalty_forward(x, c.bound_weight * level_loop::bound_gamma(d, 1), c.huber_delta, L);
                        }));
  v.push_back(
      make_case("leaf_cost_forward", d, {"cost"}, {},
                [](auto& x, const auto&, auto& L, auto&, const NeuralConfig& c) { leaf_cost_forward(x, c.cost, L); }));
  v.push_back(
      make_case("tree_cost_forward", k, {"option_cost", "weight", "cost"}, {},
                [](auto& x, const auto&, auto& L, auto& C, const NeuralConfig& c) { tree_cost_forward(x, c, L, C); }));
  v.push_back(make_case(
      "tree_cost_backward", 1, {"grad_count", "C.grad_cost"}, {},
      [](auto& x, const auto&, auto& L, auto& C, const NeuralConfig& c) { tree_cost_backward(x, c, L, C); }));
  v.push_back(
      make_case("leaf_cost_backward", d, {"grad_count", "grad_box"}, {},
                [](auto& x, const auto&, auto& L, auto&, const NeuralConfig& c) { leaf_cost_backward(x, c.cost, L); }));
  v.back().later = {"grad_box"};
  if (cfg.count_gradient == CountGradient::kMarginal) {
    v.push_back(make_case("leaf_marginal_backward", d, {"marginal"}, {},
                          [](auto& x, const auto& pts, auto& L, auto&, const NeuralConfig& c) {
                            leaf_marginal_backward(x, c.cost, pts, L);
                          }));
    v.push_back(make_case("point_marginal_backward", k, {"marginal"}, {},
                          [](auto& x, const auto& pts, auto& L, auto& C, const NeuralConfig&) {
                            point_marginal_backward(x, pts, L, C);
                          }));
  }
  // The children's grad_box before level k's op: leaf_cost_backward's (zero under the linear leaf
  // term), plus the numerators this op adds.
  v.push_back(make_case("split_backward", k, {"grad_box", "grad_split", "grad_lambda_local"}, {"C.grad_box"},
                        [gamma](auto& x, const auto& pts, auto& L, auto& C, const NeuralConfig& c) {
                          split_backward(x, c, (1.0 / double(L.batch)) * c.bound_weight * gamma, pts, L, C);
                        }));
  v.back().later = {"grad_box"};
  v.back().before = [](const State& s, Level&, Level& C) {
    Host h;
    leaf_cost_backward(h, s.cfg.cost, C);
  };
  return v;
}

namespace {
template <class T>
void poison(std::vector<T>& v) {
  if constexpr (std::is_same_v<T, double>)
    std::fill(v.begin(), v.end(), std::numeric_limits<double>::quiet_NaN());
  else
    std::fill(v.begin(), v.end(), std::numeric_limits<T>::max());
}
// Calls f on the array `name` ("C.x": of C) of L or C.
template <class F>
void with_array(Level& L, Level& C, const std::string& name, F f) {
  Level& lvl = name.rfind("C.", 0) == 0 ? C : L;
  const std::string n = name.rfind("C.", 0) == 0 ? name.substr(2) : name;
  bool found = false;
  if (n == "penalty") f(lvl.penalty), found = true;
  for_each_array(lvl, lvl, [&](const ArrayShape& s, auto& a, auto&) {
    if (n == s.name) f(a), found = true;
  });
  if (!found) throw InvalidArgument("op case: no array " + name);
}
}  // namespace

void prepare(const OpCase& c, const State& s, Level& L, Level& C) {
  L = s.lv[size_t(c.level)];
  C = c.level < s.cfg.depth ? s.lv[size_t(c.level) + 1] : L;
  for (const std::string& o : c.outputs) with_array(L, C, o, [](auto& a) { poison(a); });
  for (const std::string& o : c.accumulates) with_array(L, C, o, [](auto& a) { std::fill(a.begin(), a.end(), 0); });
  if (c.before) c.before(s, L, C);
}

Level download_all(ops::Device& x, const ops::DeviceLevel& L, bool inner) {
  Level h = x.download(L, inner, true);
  if (inner) {
    h.penalty = x.get(L.penalty, L.batch * L.nodes * 3);
    h.lambda_in = x.get(L.lambda_in, L.batch * L.nodes * 3);
  }
  return h;
}

}  // namespace nkd::ref::cases
