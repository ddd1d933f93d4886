// SPDX-License-Identifier: MIT
// CPU reference of the neural builder. See neural_ref.h; paper §4.1-4.2, §5.
#include "neural_ref.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nkd/core/error.h"

namespace nkd::ref {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// One epsilon for every division by an extent or a measure (kernels: NKD_SAFE_EPS in nkd_common.clh).

double safe_div(double a, double b) { return std::abs(b) > kSafeEps ? a / b : 0.0; }

// Dense layer over `rows` rows: out[r, o] = act(b[o] + sum_i in[r, i] W[i, o]).
void dense_forward(const EncoderLayer& l, const double* p, const std::vector<double>& in, size_t rows,
                   std::vector<double>& out) {
  out.assign(rows * size_t(l.out), 0.0);
  for (size_t r = 0; r < rows; ++r)
    for (int o = 0; o < l.out; ++o) {
      double s = p[l.b + size_t(o)];
      for (int i = 0; i < l.in; ++i)
        s += in[r * size_t(l.in) + size_t(i)] * p[l.w + size_t(i) * size_t(l.out) + size_t(o)];
      out[r * size_t(l.out) + size_t(o)] = l.relu ? std::max(0.0, s) : s;
    }
}

// Backward of dense_forward given grad wrt its (post-activation) output and that output:
// grad_params += (accumulated), grad_in = (overwritten).
void dense_backward(const EncoderLayer& l, const double* p, const std::vector<double>& in,
                    const std::vector<double>& out, size_t rows, std::vector<double> grad_out, double* grad_params,
                    std::vector<double>& grad_in) {
  if (l.relu)
    for (size_t i = 0; i < grad_out.size(); ++i)
      if (out[i] <= 0) grad_out[i] = 0;  // ReLU'(0) = 0
  grad_in.assign(rows * size_t(l.in), 0.0);
  for (size_t r = 0; r < rows; ++r)
    for (int o = 0; o < l.out; ++o) {
      double g = grad_out[r * size_t(l.out) + size_t(o)];
      grad_params[l.b + size_t(o)] += g;
      for (int i = 0; i < l.in; ++i) {
        grad_params[l.w + size_t(i) * size_t(l.out) + size_t(o)] += in[r * size_t(l.in) + size_t(i)] * g;
        grad_in[r * size_t(l.in) + size_t(i)] += p[l.w + size_t(i) * size_t(l.out) + size_t(o)] * g;
      }
    }
}

}  // namespace

void encoder_summary_compact(int bins, const std::vector<double>& t, double* out) {
  std::fill(out, out + bins, 0.0);
  if (t.empty()) return;
  for (double x : t) {
    int k = std::clamp(int(std::floor(x * bins)), 0, bins - 1);
    out[k] += 1.0;
  }
  for (int k = 0; k < bins; ++k) out[k] /= double(t.size());
}

std::array<double, 4> context_inputs(const Box& box, const Box& tight, int axis) {
  const size_t a = size_t(axis);
  const double ext = box[3 + a] - box[a];
  auto rel = [&](size_t b) {
    double r = std::log2((box[3 + b] - box[b] + 1e-9) / (ext + 1e-9));
    return std::clamp(r, -8.0, 8.0) / 8.0;
  };
  double r1 = rel((a + 1) % 3), r2 = rel((a + 2) % 3);
  return {safe_div(tight[a] - box[a], ext), safe_div(box[3 + a] - tight[3 + a], ext), std::min(r1, r2),
          std::max(r1, r2)};
}

void encoder_forward(const EncoderConfig& c, const double* params, const std::vector<std::vector<double>>& rows,
                     std::vector<double>& lambda_local, EncoderCache& cache,
                     const std::vector<std::array<double, 4>>* context) {
  std::vector<EncoderLayer> layers = encoder_layers(c);
  size_t R = rows.size();
  cache = EncoderCache();
  std::vector<double> x;  // input of the first dense (non per-point) layer, [R, summary]
  size_t li = 0;
  if (c.arch == "paper") {
    // Per-point layers on t mapped to [1, 2] (paper §4.1), then the mean over the row's points.
    cache.row_first.assign(R + 1, 0);
    for (size_t r = 0; r < R; ++r) cache.row_first[r + 1] = cache.row_first[r] + rows[r].size();
    size_t P = cache.row_first[R];
    std::vector<double> h(P);
    for (size_t r = 0, j = 0; r < R; ++r)
      for (double t : rows[r]) h[j++] = 1.0 + t;
    for (; li < layers.size() && layers[li].per_point; ++li) {
      cache.point_in.push_back(h);
      std::vector<double> o;
      dense_forward(layers[li], params, h, P, o);
      h.swap(o);
    }
    int w = c.summary_width();
    x.assign(R * size_t(w), 0.0);
    for (size_t r = 0; r < R; ++r) {
      size_t n = cache.row_first[r + 1] - cache.row_first[r];
      for (size_t j = cache.row_first[r]; j < cache.row_first[r + 1]; ++j)
        for (int q = 0; q < w; ++q) x[r * size_t(w) + size_t(q)] += h[j * size_t(w) + size_t(q)] / double(n);
    }
    cache.point_in.push_back(h);  // last per-point output, for the mean's backward
  } else {
    const size_t w = size_t(c.summary_width()), H = size_t(c.hist_bins);
    if (c.context && (!context || context->size() != R)) throw InvalidArgument("encoder: context inputs missing");
    x.assign(R * w, 0.0);
    for (size_t r = 0; r < R; ++r) {
      encoder_summary_compact(c.hist_bins, rows[r], &x[r * w]);
      if (c.context && !rows[r].empty())
        for (size_t q = 0; q < 4; ++q) x[r * w + H + q] = (*context)[r][q];
    }
  }
  for (; li < layers.size(); ++li) {
    cache.dense_in.push_back(x);
    std::vector<double> o;
    dense_forward(layers[li], params, x, R, o);
    x.swap(o);
  }
  cache.y = x;
  lambda_local.resize(R);
  for (size_t r = 0; r < R; ++r) lambda_local[r] = 0.5 + x[r];  // start near the middle of the tight bounds
}

void encoder_backward(const EncoderConfig& c, const double* params, const EncoderCache& cache,
                      const std::vector<double>& grad_lambda_local, double* grad_params) {
  std::vector<EncoderLayer> layers = encoder_layers(c);
  size_t R = grad_lambda_local.size();
  size_t first_dense = 0;
  while (first_dense < layers.size() && layers[first_dense].per_point) ++first_dense;
  // Dense layers, last to first.
  std::vector<double> g = grad_lambda_local, gin;
  std::vector<double> out = cache.y;
  for (size_t li = layers.size(); li-- > first_dense;) {
    const std::vector<double>& in = cache.dense_in[li - first_dense];
    dense_backward(layers[li], params, in, out, R, g, grad_params, gin);
    g.swap(gin);
    out = in;
  }
  if (c.arch != "paper") return;
  // Mean over points: each point gets the row's gradient / n.
  int w = c.summary_width();
  size_t P = cache.row_first[R];
  std::vector<double> gp(P * size_t(w));
  for (size_t r = 0; r < R; ++r) {
    size_t n = cache.row_first[r + 1] - cache.row_first[r];
    for (size_t j = cache.row_first[r]; j < cache.row_first[r + 1]; ++j)
      for (int q = 0; q < w; ++q) gp[j * size_t(w) + size_t(q)] = g[r * size_t(w) + size_t(q)] / double(n);
  }
  out = cache.point_in.back();
  for (size_t li = first_dense; li-- > 0;) {
    const std::vector<double>& in = cache.point_in[li];
    dense_backward(layers[li], params, in, out, P, gp, grad_params, gin);
    gp.swap(gin);
    out = in;
  }
}

double bound_penalty(double x, double delta) {
  auto huber = [delta](double v) {
    double a = std::abs(v);
    return a <= delta ? 0.5 * v * v : delta * (a - 0.5 * delta);
  };
  if (x < 0) return huber(x);
  if (x > 1) return huber(1 - x);
  return 0.0;
}

double bound_penalty_grad(double x, double delta) {
  auto dhuber = [delta](double v) { return std::abs(v) <= delta ? v : (v > 0 ? delta : -delta); };
  if (x < 0) return dhuber(x);
  if (x > 1) return -dhuber(1 - x);
  return 0.0;
}

double node_measure(const CostParams& c, const Box& b) { return box_measure(c, b.data()); }

void node_measure_grad(const CostParams& c, const Box& b, double* g) {
  double e[3];
  for (int a = 0; a < 3; ++a) e[a] = std::max(0.0, b[3 + a] - b[a]);
  for (int a = 0; a < 3; ++a) {
    int u = (a + 1) % 3, v = (a + 2) % 3;
    double d = c.kind == CostKind::kSah ? 2 * (e[u] + e[v]) : (e[u] + 2 * c.radius) * (e[v] + 2 * c.radius);
    g[3 + a] = d;
    g[a] = -d;
  }
}

void count_gradient_paper(const std::vector<double>& coords, double b, double e, double& d_left, double& d_right) {
  double up = kInf, down = kInf;
  for (double p : coords) {
    if (p >= b)
      up = std::min(up, p - b);
    else
      down = std::min(down, b - p);
  }
  double nu = 0, nd = 0;
  for (double p : coords) {
    if (p >= b && p - b == up) nu += 1;
    if (p < b && b - p == down) nd += 1;
  }
  d_left = up < kInf ? nu / (up + e) : 0.0;
  d_right = down < kInf ? -nd / (down + e) : 0.0;
}

double count_gradient_marginal(double b, double e, double x_below, double n_below, double m_below, double x_above,
                               double n_above, double m_above) {
  double rho = 0.5 * (n_above / (x_above - b + e) + n_below / (b - x_below + e));
  return (m_below - m_above) * rho;
}

ExpandedTree tree_forward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, const Box& root,
                          const std::vector<std::vector<double>>& params,
                          const std::vector<std::vector<double>>* fixed_lambda) {
  const int d = cfg.depth;
  const double ct = cfg.cost.cost_traversal, ci = cfg.cost.cost_intersect;
  const size_t M = points.size();
  if (M == 0) throw InvalidArgument("neural reference: no points");
  if (!fixed_lambda && params.size() != size_t(d))
    throw InvalidArgument("neural reference: need one encoder per level");
  ExpandedTree t;
  t.levels.resize(size_t(d) + 1);
  Level& l0 = t.levels[0];
  l0.nodes = 1;
  l0.box = {root};
  l0.count = {uint32_t(M)};
  l0.first = {0};
  l0.list.resize(M);
  for (size_t i = 0; i < M; ++i) l0.list[i] = uint32_t(i);

  for (int k = 0; k < d; ++k) {
    Level& L = t.levels[size_t(k)];
    Level& C = t.levels[size_t(k) + 1];
    size_t N = L.nodes;
    // Tight bounds of each node's points.
    L.tight.assign(N, Box{0, 0, 0, 0, 0, 0});
    for (size_t n = 0; n < N; ++n) {
      if (L.count[n] == 0) continue;
      Box tb{kInf, kInf, kInf, -kInf, -kInf, -kInf};
      for (uint32_t j = 0; j < L.count[n]; ++j) {
        const auto& p = points[L.list[L.first[n] + j]];
        for (int a = 0; a < 3; ++a)
          tb[size_t(a)] = std::min(tb[size_t(a)], p[size_t(a)]),
          tb[3 + size_t(a)] = std::max(tb[3 + size_t(a)], p[size_t(a)]);
      }
      L.tight[n] = tb;
    }
    // Encoder rows: each node's coordinates along each axis, normalised to its tight bounds.
    L.lambda_local.assign(N * 3, 0.5);
    if (!fixed_lambda) {
      std::vector<std::vector<double>> rows(N * 3);
      for (size_t n = 0; n < N; ++n)
        for (int a = 0; a < 3; ++a) {
          auto& row = rows[n * 3 + size_t(a)];
          double lo = L.tight[n][size_t(a)], ext = L.tight[n][3 + size_t(a)] - lo;
          for (uint32_t j = 0; j < L.count[n]; ++j)
            row.push_back(safe_div(points[L.list[L.first[n] + j]][size_t(a)] - lo, ext));
        }
      std::vector<std::array<double, 4>> context;
      if (cfg.encoder.context)
        for (size_t n = 0; n < N; ++n)
          for (int a = 0; a < 3; ++a) context.push_back(context_inputs(L.box[n], L.tight[n], a));
      encoder_forward(cfg.encoder, params[size_t(k)].data(), rows, L.lambda_local, L.enc, &context);
    }
    // Splits: lambda' -> b through the tight bounds (Eq. 7), clamped into the node box.
    L.lambda.assign(N * 3, 0.5);
    L.split.assign(N * 3, 0.0);
    L.clamped.assign(N * 3, 1);
    for (size_t n = 0; n < N; ++n)
      for (int a = 0; a < 3; ++a) {
        size_t i = n * 3 + size_t(a);
        double lo = L.box[n][size_t(a)], hi = L.box[n][3 + size_t(a)], ext = hi - lo;
        double raw;
        if (L.count[n] == 0) {
          raw = 0.5 * (lo + hi);  // empty node: a leaf in every option; the split is irrelevant
        } else if (fixed_lambda) {
          raw = lo + (*fixed_lambda)[size_t(k)][i] * ext;
        } else {
          double tlo = L.tight[n][size_t(a)], text = L.tight[n][3 + size_t(a)] - tlo;
          raw = tlo + L.lambda_local[i] * text;
        }
        L.clamped[i] = L.count[n] == 0 || raw < lo || raw > hi;
        L.split[i] = std::clamp(raw, lo, hi);
        L.lambda[i] = ext > kSafeEps ? (L.split[i] - lo) / ext : 0.5;
      }
    // Children: boxes (Eqs. 15-16) and compact lists, each axis's two children in one block of
    // the parent's size (left part first), so level k+1 holds 3x the ids of level k.
    C.nodes = N * 6;
    C.box.resize(C.nodes);
    C.count.assign(C.nodes, 0);
    C.first.assign(C.nodes, 0);
    C.list.resize(L.list.size() * 3);
    for (size_t n = 0; n < N; ++n)
      for (int a = 0; a < 3; ++a) {
        double b = L.split[n * 3 + size_t(a)];
        size_t cl = child_index(n, a, 0), cr = child_index(n, a, 1);
        C.box[cl] = L.box[n];
        C.box[cl][3 + size_t(a)] = b;
        C.box[cr] = L.box[n];
        C.box[cr][size_t(a)] = b;
        size_t base = 3 * size_t(L.first[n]) + size_t(a) * L.count[n];
        size_t w = base;
        for (uint32_t j = 0; j < L.count[n]; ++j) {
          uint32_t id = L.list[L.first[n] + j];
          if (points[id][size_t(a)] < b) C.list[w++] = id;  // on the plane goes right (kdtree.h)
        }
        C.first[cl] = uint32_t(base);
        C.count[cl] = uint32_t(w - base);
        C.first[cr] = uint32_t(w);
        for (uint32_t j = 0; j < L.count[n]; ++j) {
          uint32_t id = L.list[L.first[n] + j];
          if (!(points[id][size_t(a)] < b)) C.list[w++] = id;
        }
        C.count[cr] = uint32_t(w - C.first[cr]);
      }
  }

  // Cost bottom-up (Eq. 4): leaves at level d, then the min over the options of every node.
  Level& last = t.levels[size_t(d)];
  last.cost.resize(last.nodes);
  for (size_t n = 0; n < last.nodes; ++n) last.cost[n] = ci * last.count[n];
  for (int k = d - 1; k >= 0; --k) {
    Level& L = t.levels[size_t(k)];
    const Level& C = t.levels[size_t(k) + 1];
    L.cost.assign(L.nodes, 0.0);
    L.option_cost.assign(L.nodes, {kInf, kInf, kInf, kInf});
    L.weight.assign(L.nodes, {0, 0, 0, 0});
    for (size_t n = 0; n < L.nodes; ++n) {
      auto& oc = L.option_cost[n];
      if (L.count[n] == 0) {
        oc[0] = 0;  // an empty node is a leaf of cost 0
      } else {
        if (cfg.leaf_option) oc[0] = ci * L.count[n];
        double mp = node_measure(cfg.cost, L.box[n]);
        for (int a = 0; a < 3; ++a) {
          size_t cl = child_index(n, a, 0), cr = child_index(n, a, 1);
          double wl = mp > kSafeEps ? node_measure(cfg.cost, C.box[cl]) / mp : 1.0;
          double wr = mp > kSafeEps ? node_measure(cfg.cost, C.box[cr]) / mp : 1.0;
          oc[size_t(a) + 1] = ct + wl * C.cost[cl] + wr * C.cost[cr];
        }
      }
      // Hard min forward (first of equal options wins); soft-min weights for the backward.
      double best = kInf;
      for (double c : oc) best = std::min(best, c);
      L.cost[n] = best;
      double z = 0;
      for (size_t o = 0; o < 4; ++o) z += oc[o] < kInf ? std::exp(-(oc[o] - best) / cfg.softmin_t) : 0.0;
      for (size_t o = 0; o < 4; ++o)
        L.weight[n][o] = oc[o] < kInf ? std::exp(-(oc[o] - best) / cfg.softmin_t) / z : 0.0;
    }
  }
  t.root_cost = t.levels[0].cost[0];
  t.normalised = t.root_cost / (ci * double(M));
  // Bound penalty (Eq. 10) over every non-empty node of the inner levels.
  t.loss_bound = 0;
  if (!fixed_lambda)
    for (int k = 0; k < d; ++k) {
      double gamma = std::pow(2.0, d - k) - 1;
      const Level& L = t.levels[size_t(k)];
      for (size_t n = 0; n < L.nodes; ++n)
        if (L.count[n] > 0)
          for (int a = 0; a < 3; ++a)
            t.loss_bound +=
                cfg.bound_weight * gamma * bound_penalty(L.lambda_local[n * 3 + size_t(a)], cfg.huber_delta);
    }
  return t;
}

void tree_backward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, ExpandedTree& t,
                   double grad_root, double bound_scale, const std::vector<std::vector<double>>& params,
                   std::vector<std::vector<double>>* grad_params) {
  const int d = cfg.depth;
  const double ci = cfg.cost.cost_intersect;
  for (auto& L : t.levels) {
    L.grad_cost.assign(L.nodes, 0.0);
    L.grad_count.assign(L.nodes, 0.0);
    L.grad_box.assign(L.nodes, Box{0, 0, 0, 0, 0, 0});
  }
  // dL/dC top-down through the soft-min weights: each child belongs to one option of one parent.
  t.levels[0].grad_cost[0] = grad_root;
  for (int k = 0; k < d; ++k) {
    Level& L = t.levels[size_t(k)];
    Level& C = t.levels[size_t(k) + 1];
    for (size_t n = 0; n < L.nodes; ++n) {
      if (L.count[n] == 0) continue;
      double G = L.grad_cost[n];
      L.grad_count[n] += L.weight[n][0] * G * ci;  // the leaf option, when allowed (weight 0 otherwise)
      double mp = node_measure(cfg.cost, L.box[n]);
      for (int a = 0; a < 3; ++a) {
        size_t cl = child_index(n, a, 0), cr = child_index(n, a, 1);
        double wl = mp > kSafeEps ? node_measure(cfg.cost, C.box[cl]) / mp : 1.0;
        double wr = mp > kSafeEps ? node_measure(cfg.cost, C.box[cr]) / mp : 1.0;
        double ga = L.weight[n][size_t(a) + 1] * G;
        C.grad_cost[cl] = ga * wl;
        C.grad_cost[cr] = ga * wr;
      }
    }
  }
  Level& last = t.levels[size_t(d)];
  for (size_t n = 0; n < last.nodes; ++n) last.grad_count[n] = last.grad_cost[n] * ci;
  // Marginals of the points bottom-up (kMarginal only): a point's own count term plus its entries
  // in the children it went to, one per axis (children's lists keep the parent's order, left first).
  const bool marginal = cfg.count_gradient == CountGradient::kMarginal;
  if (marginal) last.marginal.assign(last.list.size(), 0.0);
  for (size_t n = 0; marginal && n < last.nodes; ++n)
    for (uint32_t j = 0; j < last.count[n]; ++j) last.marginal[last.first[n] + j] = last.grad_count[n];
  for (int k = d - 1; marginal && k >= 0; --k) {
    Level& L = t.levels[size_t(k)];
    const Level& C = t.levels[size_t(k) + 1];
    L.marginal.assign(L.list.size(), 0.0);
    for (size_t n = 0; n < L.nodes; ++n) {
      for (uint32_t j = 0; j < L.count[n]; ++j) L.marginal[L.first[n] + j] = L.grad_count[n];
      for (int a = 0; a < 3; ++a) {
        uint32_t at[2] = {C.first[child_index(n, a, 0)], C.first[child_index(n, a, 1)]};
        for (uint32_t j = 0; j < L.count[n]; ++j) {
          int side = points[L.list[L.first[n] + j]][size_t(a)] < L.split[n * 3 + size_t(a)] ? 0 : 1;
          L.marginal[L.first[n] + j] += C.marginal[at[side]++];
        }
      }
    }
  }

  // Box and split gradients bottom-up: a child box is its parent's with one face at b, and
  // b = lo + lambda (hi - lo) (Eq. 14), so every split collects gradient from its whole subtree.
  for (int k = d - 1; k >= 0; --k) {
    Level& L = t.levels[size_t(k)];
    Level& C = t.levels[size_t(k) + 1];
    L.grad_split.assign(L.nodes * 3, 0.0);
    L.grad_lambda_local.assign(L.nodes * 3, 0.0);
    for (size_t n = 0; n < L.nodes; ++n) {
      if (L.count[n] == 0) continue;
      double G = L.grad_cost[n];
      double mp = node_measure(cfg.cost, L.box[n]);
      double gmp[6];
      node_measure_grad(cfg.cost, L.box[n], gmp);
      std::vector<double> coords(L.count[n]);
      for (int a = 0; a < 3; ++a) {
        size_t i = n * 3 + size_t(a);
        size_t cl = child_index(n, a, 0), cr = child_index(n, a, 1);
        double ga = L.weight[n][size_t(a) + 1] * G;
        // Weights m(child) / m(node): numerators to the children's boxes, denominator to ours.
        if (mp > kSafeEps && ga != 0) {
          double ml = node_measure(cfg.cost, C.box[cl]), mr = node_measure(cfg.cost, C.box[cr]);
          double gl[6], gr[6];
          node_measure_grad(cfg.cost, C.box[cl], gl);
          node_measure_grad(cfg.cost, C.box[cr], gr);
          double dml = ga * C.cost[cl] / mp, dmr = ga * C.cost[cr] / mp;
          double dmp = -ga * (ml * C.cost[cl] + mr * C.cost[cr]) / (mp * mp);
          for (size_t q = 0; q < 6; ++q) {
            C.grad_box[cl][q] += dml * gl[q];
            C.grad_box[cr][q] += dmr * gr[q];
            L.grad_box[n][q] += dmp * gmp[q];
          }
        }
        // The children's boxes share our faces except the split face, which is b.
        double gb = 0;
        for (size_t q = 0; q < 6; ++q) {
          if (q == 3 + size_t(a))
            gb += C.grad_box[cl][q];
          else
            L.grad_box[n][q] += C.grad_box[cl][q];
          if (q == size_t(a))
            gb += C.grad_box[cr][q];
          else
            L.grad_box[n][q] += C.grad_box[cr][q];
        }
        // Replacement gradient of the children's counts (§5.3).
        if (marginal && C.count[cl] && C.count[cr]) {
          // The nearest points on either side: the largest coordinate left, the smallest right.
          double xl = -kInf, xr = kInf, ml = 0, mr = 0, nl = 0, nr = 0;
          for (uint32_t j = 0; j < C.count[cl]; ++j) xl = std::max(xl, points[C.list[C.first[cl] + j]][size_t(a)]);
          for (uint32_t j = 0; j < C.count[cr]; ++j) xr = std::min(xr, points[C.list[C.first[cr] + j]][size_t(a)]);
          for (uint32_t j = 0; j < C.count[cl]; ++j)
            if (points[C.list[C.first[cl] + j]][size_t(a)] == xl) ml += C.marginal[C.first[cl] + j], nl += 1;
          for (uint32_t j = 0; j < C.count[cr]; ++j)
            if (points[C.list[C.first[cr] + j]][size_t(a)] == xr) mr += C.marginal[C.first[cr] + j], nr += 1;
          gb += count_gradient_marginal(L.split[i], cfg.count_eps, xl, nl, ml / nl, xr, nr, mr / nr);
        } else if (cfg.count_gradient != CountGradient::kNone) {
          // The paper's form; also the marginal one's when a child is empty (one side only).
          for (uint32_t j = 0; j < L.count[n]; ++j) coords[j] = points[L.list[L.first[n] + j]][size_t(a)];
          double dl, dr;
          count_gradient_paper(coords, L.split[i], cfg.count_eps, dl, dr);
          gb += C.grad_count[cl] * dl + C.grad_count[cr] * dr;
        }
        // An offset outside its node gets no cost gradient (§5.3); only the penalty moves it.
        if (L.clamped[i]) gb = 0;
        L.grad_split[i] = gb;
        L.grad_box[n][size_t(a)] += gb * (1 - L.lambda[i]);
        L.grad_box[n][3 + size_t(a)] += gb * L.lambda[i];
        double text = L.tight[n][3 + size_t(a)] - L.tight[n][size_t(a)];
        L.grad_lambda_local[i] = gb * text;  // b = lo + lambda ext, dlambda/dlambda' = text / ext
        double gamma = std::pow(2.0, d - k) - 1;
        L.grad_lambda_local[i] +=
            bound_scale * cfg.bound_weight * gamma * bound_penalty_grad(L.lambda_local[i], cfg.huber_delta);
      }
    }
    if (grad_params)
      encoder_backward(cfg.encoder, params[size_t(k)].data(), L.enc, L.grad_lambda_local,
                       (*grad_params)[size_t(k)].data());
  }
}

DescentResult descend_split_parameters(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points,
                                       const Box& root, int iters, double lr) {
  const size_t d = size_t(cfg.depth);
  std::vector<std::vector<double>> lam(d), m(d), v(d);
  for (size_t k = 0; k < d; ++k) {
    lam[k].assign(level_nodes(int(k)) * 3, 0.5);
    m[k].assign(lam[k].size(), 0.0);
    v[k] = m[k];
  }
  DescentResult r;
  r.best = kInf;
  for (int it = 1; it <= iters; ++it) {
    ExpandedTree t = tree_forward(cfg, points, root, {}, &lam);
    if (it == 1) r.start = t.normalised;
    r.best = std::min(r.best, t.normalised);
    r.last = t.normalised;
    if (it == iters) break;
    tree_backward(cfg, points, t, 1.0 / (cfg.cost.cost_intersect * double(points.size())), 0.0, {}, nullptr);
    for (size_t k = 0; k < d; ++k) {
      const Level& L = t.levels[k];
      std::vector<double> g(lam[k].size(), 0.0);
      for (size_t i = 0; i < g.size(); ++i)
        if (L.count[i / 3]) g[i] = L.grad_split[i] * (L.box[i / 3][3 + i % 3] - L.box[i / 3][i % 3]);  // dC/dlambda
      adam_step(lam[k], g, m[k], v[k], it, lr);
      for (double& x : lam[k]) x = std::clamp(x, 0.0, 1.0);
    }
  }
  return r;
}

void adam_step(std::vector<double>& params, const std::vector<double>& grad, std::vector<double>& m,
               std::vector<double>& v, int t, double lr, double grad_scale, double beta1, double beta2, double eps) {
  double c1 = 1 - std::pow(beta1, t), c2 = 1 - std::pow(beta2, t);
  for (size_t i = 0; i < params.size(); ++i) {
    const double g = grad[i] * grad_scale;
    m[i] = beta1 * m[i] + (1 - beta1) * g;
    v[i] = beta2 * v[i] + (1 - beta2) * g * g;
    params[i] -= lr * (m[i] / c1) / (std::sqrt(v[i] / c2) + eps);
  }
}

}  // namespace nkd::ref
