// SPDX-License-Identifier: MIT
// CPU reference of the neural builder. See neural_ref.h; paper §4.1-4.2, §5.
#include "neural_ref.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "nkd/core/error.h"
#include "nkd/neural/level_loop.h"

namespace nkd::ref {
namespace {

constexpr double kInf = std::numeric_limits<double>::infinity();
// One epsilon for every division by an extent or a measure (kernels: NKD_SAFE_EPS in nkd_common.clh).

double safe_div(double a, double b) { return std::abs(b) > kSafeEps ? a / b : 0.0; }

// The layer's W and b from a flat parameter vector (EncoderConfig layout).
std::vector<double> layer_w(const EncoderLayer& l, const double* p) {
  return std::vector<double>(p + l.w, p + l.w + size_t(l.in) * size_t(l.out));
}
std::vector<double> layer_b(const EncoderLayer& l, const double* p) {
  return std::vector<double>(p + l.b, p + l.b + size_t(l.out));
}

Box box_at(const std::vector<double>& v, size_t i) {
  Box b;
  for (size_t q = 0; q < 6; ++q) b[q] = v[i * 6 + q];
  return b;
}

void need(const char* op, const char* array, size_t have, size_t n) {
  if (have < n)
    throw InvalidArgument(std::string("neural reference op ") + op + ": " + array + " holds " + std::to_string(have) +
                          " values, needs " + std::to_string(n));
}
void need_level(const char* op, const Level& L, bool inner) {
  const size_t BN = L.batch * L.nodes;
  need(op, "box", L.box.size(), BN * 6);
  need(op, "count", L.count.size(), BN);
  need(op, "first", L.first.size(), BN);
  if (inner) need(op, "split", L.split.size(), BN * 3);
}
void need_points(const char* op, const Points& pts, const Level& L) {
  if (pts.batch != L.batch) throw InvalidArgument(std::string("neural reference op ") + op + ": batch sizes differ");
  need(op, "points", pts.xyz.size(), pts.batch * pts.count * 3);
  need(op, "list", L.list.size(), L.batch * L.list_per_cloud);
}
void need_children(const char* op, const Level& L, const Level& C) {
  if (C.batch != L.batch || C.nodes != 6 * L.nodes)
    throw InvalidArgument(std::string("neural reference op ") + op + ": the child level has " +
                          std::to_string(C.nodes) + " nodes per cloud, needs 6 x " + std::to_string(L.nodes));
  need_level(op, C, false);
}

// The dense ops on a layer of a flat parameter vector (the row encoder's layout).
void dense_rows_forward(const EncoderLayer& l, const double* p, const std::vector<double>& in, size_t rows,
                        std::vector<double>& out) {
  Host x;
  dense_forward(x, l, rows, in, layer_w(l, p), layer_b(l, p), out);
}
void dense_rows_backward(const EncoderLayer& l, const double* p, const std::vector<double>& in,
                         const std::vector<double>& out, size_t rows, const std::vector<double>& grad_out,
                         double* grad_params, std::vector<double>& grad_in) {
  Host x;
  std::vector<double> gw = layer_w(l, grad_params), gb = layer_b(l, grad_params);
  dense_backward(x, l, rows, in, out, grad_out, layer_w(l, p), gw, gb, &grad_in);
  std::copy(gw.begin(), gw.end(), grad_params + l.w);
  std::copy(gb.begin(), gb.end(), grad_params + l.b);
}

// Coordinate a of point `id` of cloud b.
double coord(const Points& pts, size_t b, uint32_t id, size_t a) { return pts.xyz[(b * pts.count + id) * 3 + a]; }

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

void encoder_rows_forward(const EncoderConfig& c, const double* params, const std::vector<std::vector<double>>& rows,
                          std::vector<double>& lambda_local, EncoderCache& cache,
                          const std::vector<std::array<double, 4>>* context) {
  std::vector<EncoderLayer> layers = encoder_layers(c);
  size_t R = rows.size();
  cache = EncoderCache();
  std::vector<double> x;  // input of the first dense (non per-point) layer, [R, summary]
  size_t li = 0;
  if (c.arch == EncoderArch::kPaper) {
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
      dense_rows_forward(layers[li], params, h, P, o);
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
    dense_rows_forward(layers[li], params, x, R, o);
    x.swap(o);
  }
  cache.y = x;
  lambda_local.resize(R);
  for (size_t r = 0; r < R; ++r) lambda_local[r] = 0.5 + x[r];  // start near the middle of the tight bounds
}

void encoder_rows_backward(const EncoderConfig& c, const double* params, const EncoderCache& cache,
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
    dense_rows_backward(layers[li], params, in, out, R, g, grad_params, gin);
    g.swap(gin);
    out = in;
  }
  if (c.arch != EncoderArch::kPaper) return;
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
    dense_rows_backward(layers[li], params, in, out, P, gp, grad_params, gin);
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

void node_measure_grad(const CostParams& c, const double* b, double* g) {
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

namespace {
// The two children's weights of node bn on axis a: m(child) / m(node), or the surface weights.
void child_weights(const NeuralConfig& cfg, const Level& L, const Level& C, size_t bn, size_t cl, size_t a,
                   double& wl, double& wr) {
  if (cfg.surface_radius > 0) {
    wl = L.surface[bn * 12 + 4 * a];
    wr = L.surface[bn * 12 + 4 * a + 1];
    return;
  }
  const double mp = box_measure(cfg.cost, &L.box[bn * 6]);
  wl = mp > kSafeEps ? box_measure(cfg.cost, &C.box[cl * 6]) / mp : 1.0;
  wr = mp > kSafeEps ? box_measure(cfg.cost, &C.box[(cl + 1) * 6]) / mp : 1.0;
}
}  // namespace

void Host::alloc_level(Level& L, size_t B, size_t N, size_t S, bool inner) const {
  L = Level();
  L.batch = B;
  L.nodes = N;
  L.list_per_cloud = S;
  const size_t BN = B * N;
  L.box.assign(BN * 6, 0.0);
  L.count.assign(BN, 0);
  L.first.assign(BN, 0);
  L.list.assign(B * S, 0);
  L.cost.assign(BN, 0.0);
  L.grad_cost.assign(BN, 0.0);
  L.grad_count.assign(BN, 0.0);
  L.grad_box.assign(BN * 6, 0.0);
  L.marginal.assign(B * S, 0.0);
  L.tight.assign(BN * 6, 0.0);  // the last level's too: the expansion leaf term reads it
  if (!inner) return;
  for (auto* v : {&L.lambda_local, &L.lambda_in, &L.lambda, &L.split, &L.grad_split, &L.grad_lambda_local, &L.penalty})
    v->assign(BN * 3, 0.0);
  L.clamped.assign(BN * 3, 0);
  L.option_cost.assign(BN * 4, 0.0);
  L.weight.assign(BN * 4, 0.0);
  L.surface.assign(BN * 12, 0.0);
}

Points Host::points(const std::vector<double>& xyz, size_t B, size_t M) const {
  if (xyz.size() != B * M * 3) throw InvalidArgument("neural reference: points need B x M x 3 coordinates");
  Points p;
  p.batch = B;
  p.count = M;
  p.xyz = xyz;
  return p;
}

Level join_batch(const std::vector<Level>& clouds) {
  Level j;
  j.batch = clouds.size();
  j.nodes = clouds.empty() ? 0 : clouds[0].nodes;
  j.list_per_cloud = clouds.empty() ? 0 : clouds[0].list_per_cloud;
  for (const Level& c : clouds) {
    for_each_array(
        j, c, [](const ArrayShape&, auto& dst, const auto& src) { dst.insert(dst.end(), src.begin(), src.end()); });
    j.lambda_in.insert(j.lambda_in.end(), c.lambda_in.begin(), c.lambda_in.end());
    j.penalty.insert(j.penalty.end(), c.penalty.begin(), c.penalty.end());
  }
  return j;
}

void node_tight_bounds(Host&, const Points& pts, Level& L) {
  const char* op = "node_tight_bounds";
  need_level(op, L, false);
  need_points(op, pts, L);
  need(op, "tight", L.tight.size(), L.batch * L.nodes * 6);
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes;
    Box tb{kInf, kInf, kInf, -kInf, -kInf, -kInf};
    for (uint32_t j = 0; j < L.count[bn]; ++j) {
      const uint32_t id = L.list[b * L.list_per_cloud + L.first[bn] + j];
      for (size_t a = 0; a < 3; ++a)
        tb[a] = std::min(tb[a], coord(pts, b, id, a)), tb[3 + a] = std::max(tb[3 + a], coord(pts, b, id, a));
    }
    for (size_t q = 0; q < 6; ++q) L.tight[bn * 6 + q] = L.count[bn] ? tb[q] : 0.0;
  }
}

// Rows (node, axis): the node's coordinates along the axis normalised to its tight bounds.
void encoder_forward(Host&, const EncoderConfig& c, const Host::Params& p, const Points& pts, Level& L) {
  const char* op = "encoder_forward";
  need_level(op, L, false);
  need_points(op, pts, L);
  need(op, "parameters", p.size(), c.parameter_count());
  const size_t BN = L.batch * L.nodes;
  std::vector<std::vector<double>> rows(BN * 3);
  std::vector<std::array<double, 4>> context;
  for (size_t bn = 0; bn < BN; ++bn) {
    const size_t b = bn / L.nodes;
    for (size_t a = 0; a < 3; ++a) {
      auto& row = rows[bn * 3 + a];
      const double lo = L.tight[bn * 6 + a], ext = L.tight[bn * 6 + 3 + a] - lo;
      for (uint32_t j = 0; j < L.count[bn]; ++j)
        row.push_back(safe_div(coord(pts, b, L.list[b * L.list_per_cloud + L.first[bn] + j], a) - lo, ext));
      if (c.context) context.push_back(context_inputs(box_at(L.box, bn), box_at(L.tight, bn), int(a)));
    }
  }
  encoder_rows_forward(c, p.data(), rows, L.lambda_local, L.enc, &context);
}

// lambda' -> b through the tight bounds (Eq. 7), or a given lambda relative to the box; clamped.
void split_forward(Host&, bool use_lambda, Level& L) {
  const char* op = "split_forward";
  need_level(op, L, true);
  const size_t rows = L.batch * L.nodes * 3;
  need(op, use_lambda ? "lambda_in" : "lambda_local", (use_lambda ? L.lambda_in : L.lambda_local).size(), rows);
  need(op, "lambda", L.lambda.size(), rows);
  need(op, "clamped", L.clamped.size(), rows);
  for (size_t i = 0; i < rows; ++i) {
    const size_t bn = i / 3, a = i % 3;
    const double lo = L.box[bn * 6 + a], hi = L.box[bn * 6 + 3 + a], ext = hi - lo;
    double raw;
    if (L.count[bn] == 0) {
      raw = 0.5 * (lo + hi);  // empty node: a leaf in every option; the split is irrelevant
    } else if (use_lambda) {
      raw = lo + L.lambda_in[i] * ext;
    } else {
      const double tlo = L.tight[bn * 6 + a], text = L.tight[bn * 6 + 3 + a] - tlo;
      raw = tlo + L.lambda_local[i] * text;
    }
    L.clamped[i] = L.count[bn] == 0 || raw < lo || raw > hi;
    L.split[i] = std::clamp(raw, lo, hi);
    L.lambda[i] = ext > kSafeEps ? (L.split[i] - lo) / ext : 0.5;
  }
}

// Children: boxes (Eqs. 15-16) and compact lists, each axis's two children in one block of the
// parent's size (left part first), so level k+1 holds 3x the ids of level k.
void propagate_forward(Host&, const Points& pts, const Level& L, Level& C, bool lists) {
  const char* op = "propagate_forward";
  need_level(op, L, true);
  need_points(op, pts, L);
  need_children(op, L, C);
  if (lists) need(op, "child list", C.list.size(), L.batch * 3 * L.list_per_cloud);
  const size_t N = L.nodes, S = L.list_per_cloud;
  for (size_t bn = 0; bn < L.batch * N; ++bn) {
    const size_t b = bn / N, n = bn % N;
    const uint32_t* ids = &L.list[b * S + L.first[bn]];
    for (size_t a = 0; a < 3; ++a) {
      const double s = L.split[bn * 3 + a];
      const size_t cl = b * 6 * N + child_index(n, int(a), 0), cr = cl + 1;
      for (size_t q = 0; q < 6; ++q) C.box[cl * 6 + q] = C.box[cr * 6 + q] = L.box[bn * 6 + q];
      C.box[cl * 6 + 3 + a] = s;
      C.box[cr * 6 + a] = s;
      const size_t base = 3 * size_t(L.first[bn]) + a * L.count[bn];
      size_t w = base;
      uint32_t left = 0;
      for (uint32_t j = 0; j < L.count[bn]; ++j)
        if (coord(pts, b, ids[j], a) < s) {  // on the plane goes right (kdtree.h)
          if (lists) C.list[b * 3 * S + w++] = ids[j];
          ++left;
        }
      for (uint32_t j = 0; lists && j < L.count[bn]; ++j)
        if (!(coord(pts, b, ids[j], a) < s)) C.list[b * 3 * S + w++] = ids[j];
      C.first[cl] = uint32_t(base);
      C.count[cl] = left;
      C.first[cr] = uint32_t(base + left);
      C.count[cr] = L.count[bn] - left;
    }
  }
}

// The surface weights of each split (kernels/tree_forward.cl surface_weight_forward, the same
// math): wL = #{p_a < b + r} / n, wR = #{p_a >= b - r} / n and their replacement derivatives,
// the paper's count gradient at b + r (left) and b - r (right), over n.
void surface_weight_forward(Host&, const NeuralConfig& cfg, const Points& pts, Level& L) {
  const char* op = "surface_weight_forward";
  need_level(op, L, true);
  need_points(op, pts, L);
  need(op, "surface", L.surface.size(), L.batch * L.nodes * 12);
  const double r = cfg.surface_radius;
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes, c = L.count[bn];
    for (size_t a = 0; a < 3; ++a) {
      double* out = &L.surface[bn * 12 + 4 * a];
      std::fill(out, out + 4, 0.0);
      if (c == 0) continue;
      const double s = L.split[bn * 3 + a], up = s + r, down = s - r;
      std::vector<double> coords(c);
      double nl = 0, nr = 0;
      for (size_t j = 0; j < c; ++j) {
        coords[j] = coord(pts, b, L.list[b * L.list_per_cloud + L.first[bn] + j], a);
        nl += coords[j] < up ? 1 : 0;
        nr += coords[j] >= down ? 1 : 0;
      }
      double dl, dr, unused;
      count_gradient_paper(coords, up, cfg.count_eps, dl, unused);
      count_gradient_paper(coords, down, cfg.count_eps, unused, dr);
      out[0] = nl / double(c);
      out[1] = nr / double(c);
      out[2] = dl / double(c);
      out[3] = dr / double(c);
    }
  }
}

void bound_penalty_forward(Host&, double scale, double huber_delta, Level& L) {
  const char* op = "bound_penalty_forward";
  const size_t rows = L.batch * L.nodes * 3;
  need(op, "count", L.count.size(), L.batch * L.nodes);
  need(op, "lambda_local", L.lambda_local.size(), rows);
  need(op, "penalty", L.penalty.size(), rows);
  for (size_t i = 0; i < rows; ++i)
    L.penalty[i] = L.count[i / 3] ? scale * bound_penalty(L.lambda_local[i], huber_delta) : 0.0;
}

void leaf_cost_forward(Host&, const CostParams& cost, Level& L) {
  const char* op = "leaf_cost_forward";
  const size_t BN = L.batch * L.nodes;
  need(op, "cost", L.cost.size(), BN);
  need(op, "box", L.box.size(), BN * 6);
  need(op, "tight", L.tight.size(), BN * 6);
  for (size_t i = 0; i < BN; ++i)
    L.cost[i] = leaf_term_value(cost.leaf, cost.cost_traversal, cost.cost_intersect, cost.radius, L.count[i],
                                &L.box[i * 6], &L.tight[i * 6])
                    .cost;
}

// Eq. 4: the min over the options (leaf, split on x, y, z); the soft-min weights for the backward.
void tree_cost_forward(Host&, const NeuralConfig& cfg, Level& L, const Level& C) {
  const char* op = "tree_cost_forward";
  need_level(op, L, false);
  need_children(op, L, C);
  need(op, "option_cost", L.option_cost.size(), L.batch * L.nodes * 4);
  need(op, "weight", L.weight.size(), L.batch * L.nodes * 4);
  const double ct = cfg.cost.cost_traversal, ci = cfg.cost.cost_intersect;
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes, n = bn % L.nodes;
    double* oc = &L.option_cost[bn * 4];
    for (size_t o = 0; o < 4; ++o) oc[o] = kInf;
    if (L.count[bn] == 0) {
      oc[0] = 0;  // an empty node is a leaf of cost 0
    } else {
      if (cfg.leaf_option) oc[0] = ci * L.count[bn];
      for (int a = 0; a < 3; ++a) {
        const size_t cl = b * 6 * L.nodes + child_index(n, a, 0), cr = cl + 1;
        double wl, wr;
        child_weights(cfg, L, C, bn, cl, size_t(a), wl, wr);
        oc[size_t(a) + 1] = ct + wl * C.cost[cl] + wr * C.cost[cr];
      }
    }
    // Hard min forward (first of equal options wins); soft-min weights for the backward.
    double best = kInf;
    for (size_t o = 0; o < 4; ++o) best = std::min(best, oc[o]);
    L.cost[bn] = best;
    double z = 0;
    for (size_t o = 0; o < 4; ++o) z += oc[o] < kInf ? std::exp(-(oc[o] - best) / cfg.softmin_t) : 0.0;
    for (size_t o = 0; o < 4; ++o)
      L.weight[bn * 4 + o] = oc[o] < kInf ? std::exp(-(oc[o] - best) / cfg.softmin_t) / z : 0.0;
  }
}

void dense_forward(Host&, const EncoderLayer& l, size_t rows, const Host::Real& in, const Host::Real& w,
                   const Host::Real& b, Host::Real& out) {
  const char* op = "dense_forward";
  const size_t I = size_t(l.in), O = size_t(l.out);
  need(op, "in", in.size(), rows * I);
  need(op, "w", w.size(), I * O);
  need(op, "b", b.size(), O);
  out.assign(rows * O, 0.0);
  for (size_t r = 0; r < rows; ++r)
    for (size_t o = 0; o < O; ++o) {
      double s = b[o];
      for (size_t i = 0; i < I; ++i) s += in[r * I + i] * w[i * O + o];
      out[r * O + o] = l.relu ? std::max(0.0, s) : s;
    }
}

// dL/dC top-down through the soft-min weights: each child belongs to one option of one parent.
void tree_cost_backward(Host&, const NeuralConfig& cfg, Level& L, Level& C) {
  const char* op = "tree_cost_backward";
  need_level(op, L, false);
  need_children(op, L, C);
  need(op, "weight", L.weight.size(), L.batch * L.nodes * 4);
  const double ci = cfg.cost.cost_intersect;
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes, n = bn % L.nodes;
    const bool empty = L.count[bn] == 0;
    const double G = L.grad_cost[bn];
    L.grad_count[bn] = empty ? 0.0 : L.weight[bn * 4] * G * ci;  // the leaf option (weight 0 when not allowed)
    for (int a = 0; a < 3; ++a) {
      const size_t cl = b * 6 * L.nodes + child_index(n, a, 0), cr = cl + 1;
      double wl, wr;
      child_weights(cfg, L, C, bn, cl, size_t(a), wl, wr);
      const double ga = empty ? 0.0 : L.weight[bn * 4 + size_t(a) + 1] * G;
      C.grad_cost[cl] = ga * wl;
      C.grad_cost[cr] = ga * wr;
    }
  }
}

void leaf_cost_backward(Host&, const CostParams& cost, Level& L) {
  const char* op = "leaf_cost_backward";
  const size_t BN = L.batch * L.nodes;
  need(op, "grad_count", L.grad_count.size(), BN);
  need(op, "grad_box", L.grad_box.size(), BN * 6);
  need(op, "box", L.box.size(), BN * 6);
  need(op, "tight", L.tight.size(), BN * 6);
  for (size_t i = 0; i < BN; ++i) {
    // ci n: the box enters the cost only through the parent's weights (d_box = 0).
    const LeafTermValue v = leaf_term_value(cost.leaf, cost.cost_traversal, cost.cost_intersect, cost.radius,
                                            L.count[i], &L.box[i * 6], &L.tight[i * 6]);
    L.grad_count[i] = L.grad_cost[i] * v.d_n;
    for (int q = 0; q < 6; ++q) L.grad_box[i * 6 + size_t(q)] = L.grad_cost[i] * v.d_box[q];
  }
}

// Linear term: every point's marginal is the node's count gradient. Expansion term: the exact
// removal marginal, grad_cost (C(n, T) - C(n - 1, T without the point)): a point on a face of the
// tight box moves that face to the next coordinate when it leaves (points off the faces share one
// value).
void leaf_marginal_backward(Host&, const CostParams& cost, const Points& pts, Level& L) {
  const char* op = "leaf_marginal_backward";
  need_level(op, L, false);
  need(op, "marginal", L.marginal.size(), L.batch * L.list_per_cloud);
  const bool linear = cost.leaf.linear();
  if (!linear) {
    need_points(op, pts, L);
    need(op, "tight", L.tight.size(), L.batch * L.nodes * 6);
  }
  const size_t S = L.list_per_cloud;
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes;
    double* out = &L.marginal[b * S + L.first[bn]];
    const uint32_t c = L.count[bn];
    if (linear) {
      for (uint32_t j = 0; j < c; ++j) out[j] = L.grad_count[bn];
      continue;
    }
    const uint32_t* ids = &L.list[b * S + L.first[bn]];
    const double* box = &L.box[bn * 6];
    const double* tight = &L.tight[bn * 6];
    auto C = [&](double n, const double* t) {
      return leaf_term_value(cost.leaf, cost.cost_traversal, cost.cost_intersect, cost.radius, n, box, t).cost;
    };
    // Second smallest and second largest coordinate per axis, counting repeats.
    double lo2[3], hi2[3];
    for (size_t a = 0; a < 3; ++a) {
      double m1 = kInf, m2 = kInf, x1 = -kInf, x2 = -kInf;
      for (uint32_t j = 0; j < c; ++j) {
        const double v = coord(pts, b, ids[j], a);
        if (v < m1)
          m2 = m1, m1 = v;
        else if (v < m2)
          m2 = v;
        if (v > x1)
          x2 = x1, x1 = v;
        else if (v > x2)
          x2 = v;
      }
      lo2[a] = m2, hi2[a] = x2;
    }
    const double all = C(c, tight), g = L.grad_cost[bn], inside = c > 1 ? C(c - 1, tight) : 0.0;
    for (uint32_t j = 0; j < c; ++j) {
      double t[6];
      bool face = false;
      for (size_t a = 0; a < 3; ++a) {
        const double v = coord(pts, b, ids[j], a);
        t[a] = v == tight[a] ? lo2[a] : tight[a];
        t[3 + a] = v == tight[3 + a] ? hi2[a] : tight[3 + a];
        face = face || v == tight[a] || v == tight[3 + a];
      }
      out[j] = g * (all - (face && c > 1 ? C(c - 1, t) : inside));
    }
  }
}

// A point's own count term plus its entries in the children it went to, one per axis (the
// children's lists keep the parent's order, left part first).
void point_marginal_backward(Host&, const Points& pts, Level& L, const Level& C) {
  const char* op = "point_marginal_backward";
  need_level(op, L, true);
  need_points(op, pts, L);
  need_children(op, L, C);
  need(op, "child marginal", C.marginal.size(), L.batch * 3 * L.list_per_cloud);
  const size_t N = L.nodes, S = L.list_per_cloud;
  for (size_t bn = 0; bn < L.batch * N; ++bn) {
    const size_t b = bn / N, n = bn % N;
    double* out = &L.marginal[b * S + L.first[bn]];
    const uint32_t* ids = &L.list[b * S + L.first[bn]];
    const double* cm = &C.marginal[b * 3 * S];
    for (uint32_t j = 0; j < L.count[bn]; ++j) out[j] = L.grad_count[bn];
    for (int a = 0; a < 3; ++a) {
      const size_t cl = b * 6 * N + child_index(n, a, 0);
      uint32_t at[2] = {C.first[cl], C.first[cl + 1]};
      for (uint32_t j = 0; j < L.count[bn]; ++j) {
        const int side = coord(pts, b, ids[j], size_t(a)) < L.split[bn * 3 + size_t(a)] ? 0 : 1;
        out[j] += cm[at[side]++];
      }
    }
  }
}

namespace {

// The count gradient of node bn's split on axis a (§5.3): dL/db through the children's counts.
double split_count_gradient(const NeuralConfig& cfg, const Points& pts, const Level& L, const Level& C, size_t bn,
                            size_t a) {
  const size_t b = bn / L.nodes, n = bn % L.nodes, S = L.list_per_cloud;
  const size_t cl = b * 6 * L.nodes + child_index(n, int(a), 0), cr = cl + 1;
  const uint32_t* clist = &C.list[b * 3 * S];
  const double* cm = &C.marginal[b * 3 * S];
  const double s = L.split[bn * 3 + a];
  if (cfg.count_gradient == CountGradient::kMarginal && C.count[cl] && C.count[cr]) {
    // The nearest points on either side: the largest coordinate left, the smallest right.
    double xl = -kInf, xr = kInf, ml = 0, mr = 0, nl = 0, nr = 0;
    for (uint32_t j = 0; j < C.count[cl]; ++j) xl = std::max(xl, coord(pts, b, clist[C.first[cl] + j], a));
    for (uint32_t j = 0; j < C.count[cr]; ++j) xr = std::min(xr, coord(pts, b, clist[C.first[cr] + j], a));
    for (uint32_t j = 0; j < C.count[cl]; ++j)
      if (coord(pts, b, clist[C.first[cl] + j], a) == xl) ml += cm[C.first[cl] + j], nl += 1;
    for (uint32_t j = 0; j < C.count[cr]; ++j)
      if (coord(pts, b, clist[C.first[cr] + j], a) == xr) mr += cm[C.first[cr] + j], nr += 1;
    return count_gradient_marginal(s, cfg.count_eps, xl, nl, ml / nl, xr, nr, mr / nr);
  }
  if (cfg.count_gradient == CountGradient::kNone) return 0.0;
  // The paper's form; also the marginal one's when a child is empty (one side only).
  std::vector<double> coords(L.count[bn]);
  for (uint32_t j = 0; j < L.count[bn]; ++j) coords[j] = coord(pts, b, L.list[b * S + L.first[bn] + j], a);
  double dl, dr;
  count_gradient_paper(coords, s, cfg.count_eps, dl, dr);
  return C.grad_count[cl] * dl + C.grad_count[cr] * dr;
}

}  // namespace

// A child box is its parent's with one face at b, and b = lo + lambda (hi - lo) (Eq. 14), so every
// split collects gradient from its whole subtree.
void split_backward(Host&, const NeuralConfig& cfg, double penalty_scale, const Points& pts, Level& L, Level& C) {
  const char* op = "split_backward";
  need_level(op, L, true);
  need_points(op, pts, L);
  need_children(op, L, C);
  need(op, "child grad_box", C.grad_box.size(), L.batch * L.nodes * 36);
  for (size_t bn = 0; bn < L.batch * L.nodes; ++bn) {
    const size_t b = bn / L.nodes, n = bn % L.nodes;
    double* gbox = &L.grad_box[bn * 6];
    std::fill(gbox, gbox + 6, 0.0);
    for (size_t a = 0; a < 3; ++a) L.grad_split[bn * 3 + a] = L.grad_lambda_local[bn * 3 + a] = 0.0;
    if (L.count[bn] == 0) continue;
    const double G = L.grad_cost[bn], mp = box_measure(cfg.cost, &L.box[bn * 6]);
    double gmp[6];
    node_measure_grad(cfg.cost, &L.box[bn * 6], gmp);
    for (size_t a = 0; a < 3; ++a) {
      const size_t i = bn * 3 + a;
      const size_t cl = b * 6 * L.nodes + child_index(n, int(a), 0), cr = cl + 1;
      double* gcl = &C.grad_box[cl * 6];
      double* gcr = &C.grad_box[cr * 6];
      const double ga = L.weight[bn * 4 + a + 1] * G;
      // Weights m(child) / m(node): numerators to the children's boxes, denominator to ours.
      // Surface weights do not depend on the boxes: their derivatives in b are added below.
      if (!(cfg.surface_radius > 0) && mp > kSafeEps && ga != 0) {
        const double ml = box_measure(cfg.cost, &C.box[cl * 6]), mr = box_measure(cfg.cost, &C.box[cr * 6]);
        double gl[6], gr[6];
        node_measure_grad(cfg.cost, &C.box[cl * 6], gl);
        node_measure_grad(cfg.cost, &C.box[cr * 6], gr);
        const double dml = ga * C.cost[cl] / mp, dmr = ga * C.cost[cr] / mp;
        const double dmp = -ga * (ml * C.cost[cl] + mr * C.cost[cr]) / (mp * mp);
        for (size_t q = 0; q < 6; ++q) {
          gcl[q] += dml * gl[q];
          gcr[q] += dmr * gr[q];
          gbox[q] += dmp * gmp[q];
        }
      }
      // The children's boxes share our faces except the split face, which is b.
      double gb = 0;
      for (size_t q = 0; q < 6; ++q) {
        if (q == 3 + a)
          gb += gcl[q];
        else
          gbox[q] += gcl[q];
        if (q == a)
          gb += gcr[q];
        else
          gbox[q] += gcr[q];
      }
      gb += split_count_gradient(cfg, pts, L, C, bn, a);  // replacement gradient of the counts (§5.3)
      // The surface weights' replacement derivatives (surface_weight_forward), with the counts'.
      if (cfg.surface_radius > 0 && cfg.count_gradient != CountGradient::kNone)
        gb += ga * (C.cost[cl] * L.surface[bn * 12 + 4 * a + 2] + C.cost[cr] * L.surface[bn * 12 + 4 * a + 3]);
      // An offset outside its node gets no cost gradient (§5.3); only the penalty moves it.
      if (L.clamped[i]) gb = 0;
      L.grad_split[i] = gb;
      gbox[a] += gb * (1 - L.lambda[i]);
      gbox[3 + a] += gb * L.lambda[i];
      const double text = L.tight[bn * 6 + 3 + a] - L.tight[bn * 6 + a];
      L.grad_lambda_local[i] = gb * text;  // b = lo + lambda ext, dlambda/dlambda' = text / ext
      L.grad_lambda_local[i] += penalty_scale * bound_penalty_grad(L.lambda_local[i], cfg.huber_delta);
    }
  }
}

void encoder_backward(Host&, const EncoderConfig& c, const Host::Params& p, Level& L, Host::Params& g) {
  need("encoder_backward", "gradients", g.size(), c.parameter_count());
  encoder_rows_backward(c, p.data(), L.enc, L.grad_lambda_local, g.data());
}

void dense_backward(Host&, const EncoderLayer& l, size_t rows, const Host::Real& in, const Host::Real& out,
                    const Host::Real& grad_out, const Host::Real& w, Host::Real& grad_w, Host::Real& grad_b,
                    Host::Real* grad_in) {
  const char* op = "dense_backward";
  const size_t I = size_t(l.in), O = size_t(l.out);
  need(op, "in", in.size(), rows * I);
  need(op, "out", out.size(), rows * O);
  need(op, "grad_out", grad_out.size(), rows * O);
  need(op, "grad_w", grad_w.size(), I * O);
  need(op, "grad_b", grad_b.size(), O);
  if (grad_in) grad_in->assign(rows * I, 0.0);
  for (size_t r = 0; r < rows; ++r)
    for (size_t o = 0; o < O; ++o) {
      const double g = l.relu && out[r * O + o] <= 0 ? 0.0 : grad_out[r * O + o];  // ReLU'(0) = 0
      grad_b[o] += g;
      for (size_t i = 0; i < I; ++i) {
        grad_w[i * O + o] += in[r * I + i] * g;
        if (grad_in) (*grad_in)[r * I + i] += w[i * O + o] * g;
      }
    }
}

ExpandedTree tree_forward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, const Box& root,
                          const std::vector<std::vector<double>>& params,
                          const std::vector<std::vector<double>>* fixed_lambda) {
  const int d = cfg.depth;
  const size_t M = points.size();
  if (M == 0) throw InvalidArgument("neural reference: no points");
  if (!fixed_lambda && params.size() != size_t(d))
    throw InvalidArgument("neural reference: need one encoder per level");
  Host x;
  std::vector<double> xyz;
  for (const auto& p : points) xyz.insert(xyz.end(), p.begin(), p.end());
  const Points pts = x.points(xyz, 1, M);
  ExpandedTree t;
  t.fixed_splits = fixed_lambda != nullptr;
  t.levels.resize(size_t(d) + 1);
  for (int k = 0; k <= d; ++k) x.alloc_level(t.levels[size_t(k)], 1, level_nodes(k), M * size_t(std::pow(3, k)), k < d);
  Level& l0 = t.levels[0];
  l0.box.assign(root.begin(), root.end());
  l0.count = {uint32_t(M)};
  for (size_t i = 0; i < M; ++i) l0.list[i] = uint32_t(i);
  if (fixed_lambda)
    for (int k = 0; k < d; ++k) t.levels[size_t(k)].lambda_in = (*fixed_lambda)[size_t(k)];
  level_loop::tree_forward(x, cfg, pts, t.levels, fixed_lambda ? nullptr : &params, true, true);
  t.root_cost = l0.cost[0];
  t.normalised = t.root_cost / (cfg.cost.cost_intersect * double(M));
  t.loss_bound = 0;
  if (!fixed_lambda)
    for (int k = 0; k < d; ++k)
      for (double p : t.levels[size_t(k)].penalty) t.loss_bound += p;
  return t;
}

void tree_backward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, ExpandedTree& t,
                   double grad_root, double bound_scale, const std::vector<std::vector<double>>& params,
                   std::vector<std::vector<double>>* grad_params) {
  Host x;
  std::vector<double> xyz;
  for (const auto& p : points) xyz.insert(xyz.end(), p.begin(), p.end());
  const Points pts = x.points(xyz, 1, points.size());
  t.levels[0].grad_cost[0] = grad_root;
  level_loop::tree_backward(x, cfg, pts, t.levels, t.fixed_splits ? nullptr : &params, grad_params, bound_scale);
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
        if (L.count[i / 3])
          g[i] = L.grad_split[i] * (L.box[i / 3 * 6 + 3 + i % 3] - L.box[i / 3 * 6 + i % 3]);  // dC/dlambda
      Host x;
      adam_step(x, AdamStep{lr, it}, lam[k], g, m[k], v[k]);
      for (double& l : lam[k]) l = std::clamp(l, 0.0, 1.0);
    }
  }
  return r;
}

void adam_step(Host&, const AdamStep& s, Host::Real& param, const Host::Real& grad, Host::Real& m, Host::Real& v) {
  const char* op = "adam_step";
  need(op, "grad", grad.size(), param.size());
  need(op, "m", m.size(), param.size());
  need(op, "v", v.size(), param.size());
  const double c1 = 1 - std::pow(s.beta1, s.t), c2 = 1 - std::pow(s.beta2, s.t);
  for (size_t i = 0; i < param.size(); ++i) {
    const double g = grad[i] * s.grad_scale;
    m[i] = s.beta1 * m[i] + (1 - s.beta1) * g;
    v[i] = s.beta2 * v[i] + (1 - s.beta2) * g * g;
    param[i] -= s.lr * (m[i] / c1) / (std::sqrt(v[i] / c2) + s.eps);
  }
}

}  // namespace nkd::ref
