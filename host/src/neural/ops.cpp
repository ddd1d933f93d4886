// SPDX-License-Identifier: MIT
// The neural ops on an OpenCL device (nkd/neural/ops.h): shape checks, kernel arguments, launches.
// No maths here; each kernel's maths is in kernels/ and mirrored by the op of the same name in
// host/ref/neural_ref.cpp.
#include "nkd/neural/ops.h"

#include <cmath>
#include <cstring>
#include <tuple>

#include "nkd/core/error.h"
#include "nkd_constants.h"  // kernels/: the constants the kernels read

namespace nkd::ops {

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

// A kernel argument of type real: fp32 and fp64 builds share the host code.
struct RealArg {
  double v;
  size_t rs;
};
template <class T>
void arg(cl_kernel k, cl_uint i, const T& v) {
  cl::detail::set_arg(k, i, v);
}
void arg(cl_kernel k, cl_uint i, const RealArg& r) {
  if (r.rs == 8) {
    NKD_CL_CHECK(clSetKernelArg(k, i, 8, &r.v));
  } else {
    float f = float(r.v);
    NKD_CL_CHECK(clSetKernelArg(k, i, 4, &f));
  }
}
template <class... T>
void args(cl_kernel k, const T&... a) {
  cl_uint i = 0;
  (arg(k, i++, a), ...);
}

// The shapes every op reads: B clouds, N nodes, S list entries per cloud; M points per cloud.
void need_level(const Device& x, const char* op, const DeviceLevel& L, bool inner) {
  const size_t BN = L.batch * L.nodes;
  x.need_reals(op, "box", L.box, BN * 6);
  Device::need(op, "count", L.count, BN, 4);
  Device::need(op, "first", L.first, BN, 4);
  if (inner) x.need_reals(op, "split", L.split, BN * 3);
}
void need_points(const Device& x, const char* op, const DevicePoints& pts, const DeviceLevel& L) {
  if (pts.batch != L.batch)
    throw InvalidArgument(std::string("neural op ") + op + ": " + std::to_string(pts.batch) + " clouds of points for " +
                          std::to_string(L.batch) + " in the level");
  x.need_reals(op, "points", pts.xyz, pts.batch * pts.count * 3);
  Device::need(op, "list", L.list, L.batch * L.list_per_cloud, 4);
}
void need_children(const Device& x, const char* op, const DeviceLevel& L, const DeviceLevel& C) {
  if (C.batch != L.batch || C.nodes != 6 * L.nodes)
    throw InvalidArgument(std::string("neural op ") + op + ": the child level has " + std::to_string(C.nodes) +
                          " nodes per cloud, needs 6 x " + std::to_string(L.nodes));
  need_level(x, op, C, false);
}

}  // namespace

Device::Device(cl::Context& ctx, bool fp64) : ctx_(ctx), rs_(fp64 ? 8 : 4), opts_(fp64 ? "-DNKD_REAL_DOUBLE" : "") {
  if (fp64 && !ctx.info().fp64) throw InvalidArgument("OpenCL device '" + ctx.info().name + "' has no cl_khr_fp64");
}

void Device::need(const char* op, const char* array, const Buffer& b, size_t n, size_t elem) {
  if (b.bytes() < n * elem)
    throw InvalidArgument(std::string("neural op ") + op + ": " + array + " holds " + std::to_string(b.bytes() / elem) +
                          " values, needs " + std::to_string(n));
}

std::vector<char> Device::pack(const std::vector<double>& v) const {
  std::vector<char> out(v.size() * rs_);
  for (size_t i = 0; i < v.size(); ++i) {
    const float f = float(v[i]);
    std::memcpy(&out[i * rs_], rs_ == 8 ? static_cast<const void*>(&v[i]) : &f, rs_);
  }
  return out;
}

std::vector<double> Device::unpack(const std::vector<char>& bytes) const {
  std::vector<double> v(bytes.size() / rs_);
  for (size_t i = 0; i < v.size(); ++i) {
    if (rs_ == 8) {
      std::memcpy(&v[i], &bytes[i * 8], 8);
    } else {
      float f;
      std::memcpy(&f, &bytes[i * 4], 4);
      v[i] = f;
    }
  }
  return v;
}

void Device::put(const Buffer& b, const std::vector<double>& v) const {
  const std::vector<char> bytes = pack(v);
  ctx_.write(b, bytes.data(), bytes.size());
}
void Device::put_u32(const Buffer& b, const std::vector<uint32_t>& v) const { ctx_.write(b, v.data(), v.size() * 4); }

std::vector<double> Device::get(const Buffer& b, size_t n) const {
  std::vector<char> bytes(n * rs_);
  ctx_.read(b, bytes.data(), bytes.size());
  return unpack(bytes);
}
std::vector<uint32_t> Device::get_u32(const Buffer& b, size_t n) const {
  std::vector<uint32_t> v(n);
  ctx_.read(b, v.data(), n * 4);
  return v;
}
std::vector<uint8_t> Device::get_u8(const Buffer& b, size_t n) const {
  std::vector<uint8_t> v(n);
  ctx_.read(b, v.data(), n);
  return v;
}

void Device::alloc_level(Level& L, size_t B, size_t N, size_t S, bool inner) const {
  L.batch = B;
  L.nodes = N;
  L.list_per_cloud = S;
  const size_t BN = B * N;
  L.box = reals(BN * 6);
  L.count = ctx_.alloc(BN * 4);
  L.first = ctx_.alloc(BN * 4);
  L.list = ctx_.alloc(B * S * 4);
  L.cost = reals(BN);
  L.grad_cost = reals(BN);
  L.grad_count = reals(BN);
  L.grad_box = reals(BN * 6);
  L.marginal = reals(B * S);
  L.tight = reals(BN * 6);  // the last level's too: the expansion leaf term reads it
  if (!inner) return;
  for (Buffer* b :
       {&L.lambda_local, &L.lambda_in, &L.lambda, &L.split, &L.grad_split, &L.grad_lambda_local, &L.penalty})
    *b = reals(BN * 3);
  L.clamped = ctx_.alloc(BN * 3);
  L.option_cost = reals(BN * 4);
  L.weight = reals(BN * 4);
  L.surface = reals(BN * 12);
  ctx_.fill_zero(L.surface);  // zero unless surface_weight_forward runs, as the reference's
}

DevicePoints Device::points(const std::vector<double>& xyz, size_t B, size_t M) const {
  if (xyz.size() != B * M * 3) throw InvalidArgument("neural: points need B x M x 3 coordinates");
  DevicePoints p;
  p.batch = B;
  p.count = M;
  p.xyz = reals(xyz.size());
  put(p.xyz, xyz);
  return p;
}

namespace {
// The level's arrays in for_each_array's order, one by one: reals, uints or bytes.
void put_array(const Device& x, const Buffer& b, const std::vector<double>& v) { x.put(b, v); }
void put_array(const Device& x, const Buffer& b, const std::vector<uint32_t>& v) { x.put_u32(b, v); }
void put_array(const Device& x, const Buffer& b, const std::vector<uint8_t>& v) {
  x.context().write(b, v.data(), v.size());
}
size_t elem_bytes(const Device& x, const std::vector<double>&) { return x.real_size(); }
size_t elem_bytes(const Device&, const std::vector<uint32_t>&) { return 4; }
size_t elem_bytes(const Device&, const std::vector<uint8_t>&) { return 1; }
void get_array(const Device& x, const Buffer& b, size_t n, std::vector<double>& v) { v = x.get(b, n); }
void get_array(const Device& x, const Buffer& b, size_t n, std::vector<uint32_t>& v) { v = x.get_u32(b, n); }
void get_array(const Device& x, const Buffer& b, size_t n, std::vector<uint8_t>& v) { v = x.get_u8(b, n); }
}  // namespace

void Device::upload(const HostLevel& host, Level& L) const {
  for_each_array(L, host, [&](const ArrayShape& s, Buffer& b, const auto& v) {
    if (v.empty()) return;
    need("upload", s.name, b, v.size(), elem_bytes(*this, v));
    put_array(*this, b, v);
  });
  for (auto [name, mine, theirs] :
       {std::tuple{"lambda_in", &L.lambda_in, &host.lambda_in}, std::tuple{"penalty", &L.penalty, &host.penalty}}) {
    if (theirs->empty()) continue;
    need_reals("upload", name, *mine, theirs->size());
    put(*mine, *theirs);
  }
}

HostLevel Device::download(const Level& L, bool inner, bool backward) const {
  HostLevel h;
  h.batch = L.batch;
  h.nodes = L.nodes;
  h.list_per_cloud = L.list_per_cloud;
  for_each_array(L, h, [&](const ArrayShape& s, const Buffer& b, auto& v) {
    if ((s.inner && !inner) || (s.backward && !backward)) return;
    get_array(*this, b, array_size(s, L.batch, L.nodes, L.list_per_cloud), v);
  });
  return h;
}

void node_tight_bounds(Device& x, const DevicePoints& pts, DeviceLevel& L) {
  const char* op = "node_tight_bounds";
  need_level(x, op, L, false);
  need_points(x, op, pts, L);
  x.need_reals(op, "tight", L.tight, L.batch * L.nodes * 6);
  cl_kernel k = x.kernel("tree_forward.cl", op);
  args(k, u32(L.nodes), u32(pts.count), u32(L.list_per_cloud), pts.xyz, L.list, L.first, L.count, L.tight);
  x.launch(k, L.batch * L.nodes);
}

void dense_forward(Device& x, const EncoderLayer& El, size_t rows, const Buffer& in, const Buffer& w, const Buffer& b,
                   Buffer& out) {
  const char* op = "dense_forward";
  x.need_reals(op, "in", in, rows * size_t(El.in));
  x.need_reals(op, "w", w, size_t(El.in) * size_t(El.out));
  x.need_reals(op, "b", b, size_t(El.out));
  x.need_reals(op, "out", out, rows * size_t(El.out));
  if (El.out % 16 == 0) {  // 4 rows x 16 outputs per work-item in registers
    cl_kernel k = x.kernel("encoder_forward.cl", "dense_forward_tiled");
    args(k, u32(rows), u32(El.in), u32(El.out), u32(El.relu), u32(1), in, w, b, out);
    x.launch(k, (rows + 3) / 4 * size_t(El.out / 16));
  } else {
    cl_kernel k = x.kernel("encoder_forward.cl", op);
    args(k, u32(El.in), u32(El.out), u32(El.relu), in, w, b, out);
    x.launch(k, rows * size_t(El.out));
  }
}

void encoder_forward(Device& x, const EncoderConfig& c, const DeviceParams& p, const DevicePoints& pts,
                     DeviceLevel& L) {
  const char* op = "encoder_forward";
  const std::vector<EncoderLayer> layers = encoder_layers(c);
  if (p.w.size() != layers.size() || p.b.size() != layers.size())
    throw InvalidArgument("neural op encoder_forward: " + std::to_string(p.w.size()) + " layers of parameters, the " +
                          "encoder has " + std::to_string(layers.size()));
  need_level(x, op, L, false);
  need_points(x, op, pts, L);
  const size_t B = L.batch, N = L.nodes, S = L.list_per_cloud, M = pts.count, rows = B * N * 3;
  DeviceEncoder& E = L.enc;
  E.act.clear();
  E.point_act.clear();
  E.act.reserve(layers.size());  // x points into these vectors: no reallocation
  E.point_act.reserve(layers.size());
  // Layer li over n rows of `in`: appends its output to `outs` and returns it.
  auto dense = [&](size_t li, const Buffer& in, size_t n, std::vector<Buffer>& outs) -> const Buffer& {
    outs.push_back(x.reals(n * size_t(layers[li].out)));
    dense_forward(x, layers[li], n, in, p.w[li], p.b[li], outs.back());
    return outs.back();
  };
  const Buffer* in = nullptr;
  size_t li = 0;
  if (c.arch == EncoderArch::kPaper) {
    const size_t P = B * 3 * S, Cw = size_t(c.summary_width());
    E.point_rows = x.reals(P);
    cl_kernel kp = x.kernel("encoder_forward.cl", "encoder_point_input");
    args(kp, u32(N), u32(M), u32(S), pts.xyz, L.list, L.first, L.count, L.tight, E.point_rows);
    x.launch(kp, rows);
    in = &E.point_rows;
    for (; li < layers.size() && layers[li].per_point; ++li) in = &dense(li, *in, P, E.point_act);
    E.pooled = x.reals(rows * Cw);
    cl_kernel kpool = x.kernel("encoder_forward.cl", "mean_pool_forward");
    args(kpool, u32(N), u32(S), u32(Cw), L.first, L.count, *in, E.pooled);
    x.launch(kpool, rows * Cw);
    in = &E.pooled;
  } else {
    const size_t H = size_t(c.hist_bins), W = size_t(c.summary_width());
    E.features = x.reals(rows * W);
    cl_kernel ks = x.kernel("encoder_forward.cl", "encoder_summary_compact");
    args(ks, u32(N), u32(M), u32(S), u32(H), u32(W), pts.xyz, L.list, L.first, L.count, L.box, L.tight, E.features);
    x.launch(ks, rows);
    in = &E.features;
  }
  for (; li < layers.size(); ++li) in = &dense(li, *in, rows, E.act);
  x.need_reals(op, "lambda_local", L.lambda_local, rows);
  cl_kernel ko = x.kernel("encoder_forward.cl", "encoder_output_forward");
  args(ko, *in, L.lambda_local);
  x.launch(ko, rows);
}

void split_forward(Device& x, bool use_lambda, DeviceLevel& L) {
  const char* op = "split_forward";
  need_level(x, op, L, true);
  const size_t rows = L.batch * L.nodes * 3;
  x.need_reals(op, "tight", L.tight, rows * 2);
  x.need_reals(op, use_lambda ? "lambda_in" : "lambda_local", use_lambda ? L.lambda_in : L.lambda_local, rows);
  x.need_reals(op, "lambda", L.lambda, rows);
  Device::need(op, "clamped", L.clamped, rows, 1);
  cl_kernel k = x.kernel("tree_forward.cl", op);
  args(k, u32(use_lambda ? 1 : 0), L.box, L.tight, L.count, L.lambda_local, L.lambda_in, L.split, L.lambda, L.clamped);
  x.launch(k, rows);
}

void propagate_forward(Device& x, const DevicePoints& pts, const DeviceLevel& L, DeviceLevel& C, bool lists) {
  const char* op = "propagate_forward";
  need_level(x, op, L, true);
  need_points(x, op, pts, L);
  need_children(x, op, L, C);
  const size_t N = L.nodes, S = L.list_per_cloud, M = pts.count, rows = L.batch * N * 3;
  if (lists) {
    Device::need(op, "child list", C.list, L.batch * 3 * S, 4);
    cl_kernel k = x.kernel("tree_forward.cl", op);
    args(k, u32(N), u32(M), u32(S), pts.xyz, L.list, L.first, L.count, L.box, L.split, C.box, C.first, C.count, C.list);
    x.launch(k, rows);
  } else {
    cl_kernel k = x.kernel("tree_forward.cl", "propagate_count_forward");
    args(k, u32(N), u32(M), u32(S), pts.xyz, L.list, L.first, L.count, L.box, L.split, C.box, C.first, C.count);
    x.launch(k, rows);
  }
}

void surface_weight_forward(Device& x, const NeuralConfig& cfg, const DevicePoints& pts, DeviceLevel& L) {
  const char* op = "surface_weight_forward";
  need_level(x, op, L, true);
  need_points(x, op, pts, L);
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  x.need_reals(op, "surface", L.surface, BN * 12);
  cl_kernel k = x.kernel("tree_forward.cl", op);
  args(k, u32(L.nodes), u32(pts.count), u32(L.list_per_cloud), RealArg{cfg.surface_radius, rs},
       RealArg{cfg.count_eps, rs}, pts.xyz, L.list, L.first, L.count, L.split, L.surface);
  x.launch(k, BN * 3);
}

void bound_penalty_forward(Device& x, double scale, double huber_delta, DeviceLevel& L) {
  const char* op = "bound_penalty_forward";
  const size_t rows = L.batch * L.nodes * 3;
  Device::need(op, "count", L.count, L.batch * L.nodes, 4);
  x.need_reals(op, "lambda_local", L.lambda_local, rows);
  x.need_reals(op, "penalty", L.penalty, rows);
  cl_kernel k = x.kernel("loss.cl", op);
  args(k, RealArg{scale, x.real_size()}, RealArg{huber_delta, x.real_size()}, L.count, L.lambda_local, L.penalty);
  x.launch(k, rows);
}

void leaf_cost_forward(Device& x, const CostParams& cost, DeviceLevel& L) {
  const char* op = "leaf_cost_forward";
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  Device::need(op, "count", L.count, BN, 4);
  x.need_reals(op, "box", L.box, BN * 6);
  x.need_reals(op, "tight", L.tight, BN * 6);
  x.need_reals(op, "cost", L.cost, BN);
  const LeafTerm& t = cost.leaf;
  cl_kernel k = x.kernel("tree_forward.cl", op);
  args(k, cl_int(t.code()), RealArg{cost.cost_traversal, rs}, RealArg{cost.cost_intersect, rs}, RealArg{cost.radius, rs},
       RealArg{t.a, rs}, RealArg{t.b[0], rs}, RealArg{t.b[1], rs}, RealArg{t.b[2], rs}, RealArg{t.b[3], rs},
       RealArg{t.b[4], rs}, RealArg{t.scale, rs}, L.count, L.box, L.tight, L.cost);
  x.launch(k, BN);
}

void tree_cost_forward(Device& x, const NeuralConfig& cfg, DeviceLevel& L, const DeviceLevel& C) {
  const char* op = "tree_cost_forward";
  need_level(x, op, L, false);
  need_children(x, op, L, C);
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  x.need_reals(op, "child cost", C.cost, BN * 6);
  x.need_reals(op, "option_cost", L.option_cost, BN * 4);
  x.need_reals(op, "weight", L.weight, BN * 4);
  x.need_reals(op, "cost", L.cost, BN);
  cl_kernel k = x.kernel("tree_forward.cl", op);
  x.need_reals(op, "surface", L.surface, BN * 12);
  args(k, u32(L.nodes), cl_int(cfg.top_kind()), RealArg{cfg.cost.radius, rs}, RealArg{cfg.cost.cost_traversal, rs},
       RealArg{cfg.cost.cost_intersect, rs}, u32(cfg.leaf_option), RealArg{cfg.softmin_t, rs}, L.count, L.box, C.box,
       C.cost, L.surface, L.option_cost, L.weight, L.cost);
  x.launch(k, BN);
}

void tree_cost_backward(Device& x, const NeuralConfig& cfg, DeviceLevel& L, DeviceLevel& C) {
  const char* op = "tree_cost_backward";
  need_level(x, op, L, false);
  need_children(x, op, L, C);
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  x.need_reals(op, "weight", L.weight, BN * 4);
  x.need_reals(op, "grad_cost", L.grad_cost, BN);
  x.need_reals(op, "grad_count", L.grad_count, BN);
  x.need_reals(op, "child grad_cost", C.grad_cost, BN * 6);
  x.need_reals(op, "surface", L.surface, BN * 12);
  const CostParams& cost = cfg.cost;
  cl_kernel k = x.kernel("tree_backward.cl", op);
  args(k, u32(L.nodes), cl_int(cfg.top_kind()), RealArg{cost.radius, rs}, RealArg{cost.cost_intersect, rs}, L.count,
       L.box, C.box, L.surface, L.weight, L.grad_cost, L.grad_count, C.grad_cost);
  x.launch(k, BN);
}

void leaf_cost_backward(Device& x, const CostParams& cost, DeviceLevel& L) {
  const char* op = "leaf_cost_backward";
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  Device::need(op, "count", L.count, BN, 4);
  x.need_reals(op, "box", L.box, BN * 6);
  x.need_reals(op, "tight", L.tight, BN * 6);
  x.need_reals(op, "grad_cost", L.grad_cost, BN);
  x.need_reals(op, "grad_count", L.grad_count, BN);
  x.need_reals(op, "grad_box", L.grad_box, BN * 6);
  const LeafTerm& t = cost.leaf;
  cl_kernel k = x.kernel("tree_backward.cl", op);
  args(k, cl_int(t.code()), RealArg{cost.cost_traversal, rs}, RealArg{cost.cost_intersect, rs}, RealArg{cost.radius, rs},
       RealArg{t.a, rs}, RealArg{t.b[0], rs}, RealArg{t.b[1], rs}, RealArg{t.b[2], rs}, RealArg{t.b[3], rs},
       RealArg{t.b[4], rs}, RealArg{t.scale, rs}, L.count, L.box, L.tight, L.grad_cost, L.grad_count, L.grad_box);
  x.launch(k, BN);
}

void leaf_marginal_backward(Device& x, const CostParams& cost, const DevicePoints& pts, DeviceLevel& L) {
  const char* op = "leaf_marginal_backward";
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  need_level(x, op, L, false);
  x.need_reals(op, "grad_count", L.grad_count, BN);
  x.need_reals(op, "marginal", L.marginal, L.batch * L.list_per_cloud);
  const LeafTerm& t = cost.leaf;
  if (!t.linear()) {
    need_points(x, op, pts, L);
    x.need_reals(op, "tight", L.tight, BN * 6);
    x.need_reals(op, "grad_cost", L.grad_cost, BN);
  }
  cl_kernel k = x.kernel("tree_backward.cl", op);
  args(k, u32(L.nodes), u32(pts.count), u32(L.list_per_cloud), cl_int(t.code()), RealArg{cost.cost_traversal, rs},
       RealArg{cost.cost_intersect, rs}, RealArg{cost.radius, rs}, RealArg{t.a, rs}, RealArg{t.b[0], rs},
       RealArg{t.b[1], rs}, RealArg{t.b[2], rs}, RealArg{t.b[3], rs}, RealArg{t.b[4], rs}, RealArg{t.scale, rs},
       pts.xyz, L.list, L.first, L.count, L.box, L.tight, L.grad_cost, L.grad_count, L.marginal);
  x.launch(k, BN);
}

void point_marginal_backward(Device& x, const DevicePoints& pts, DeviceLevel& L, const DeviceLevel& C) {
  const char* op = "point_marginal_backward";
  need_level(x, op, L, true);
  need_points(x, op, pts, L);
  need_children(x, op, L, C);
  const size_t S = L.list_per_cloud;
  x.need_reals(op, "grad_count", L.grad_count, L.batch * L.nodes);
  x.need_reals(op, "child marginal", C.marginal, L.batch * 3 * S);
  x.need_reals(op, "marginal", L.marginal, L.batch * S);
  cl_kernel k = x.kernel("tree_backward.cl", op);
  args(k, u32(L.nodes), u32(pts.count), u32(S), pts.xyz, L.list, L.first, L.count, L.split, L.grad_count, C.first,
       C.marginal, L.marginal);
  x.launch(k, L.batch * L.nodes);
}

void split_backward(Device& x, const NeuralConfig& cfg, double penalty_scale, const DevicePoints& pts, DeviceLevel& L,
                    DeviceLevel& C) {
  const char* op = "split_backward";
  need_level(x, op, L, true);
  need_points(x, op, pts, L);
  need_children(x, op, L, C);
  const size_t BN = L.batch * L.nodes, rs = x.real_size();
  for (const Buffer* b : {&L.lambda, &L.lambda_local, &L.grad_split, &L.grad_lambda_local})
    x.need_reals(op, "per-axis arrays", *b, BN * 3);
  x.need_reals(op, "weight", L.weight, BN * 4);
  x.need_reals(op, "grad_box", L.grad_box, BN * 6);
  x.need_reals(op, "child grad_box", C.grad_box, BN * 36);
  Device::need(op, "child list", C.list, L.batch * 3 * L.list_per_cloud, 4);
  cl_kernel k = x.kernel("tree_backward.cl", op);
  x.need_reals(op, "surface", L.surface, BN * 12);
  args(k, u32(L.nodes), u32(pts.count), u32(L.list_per_cloud), cl_int(cfg.top_kind()), RealArg{cfg.cost.radius, rs},
       u32(size_t(cfg.count_gradient)), RealArg{cfg.count_eps, rs}, RealArg{penalty_scale, rs},
       RealArg{cfg.huber_delta, rs}, pts.xyz, L.list, L.first, L.count, L.box, L.tight, L.split, L.lambda, L.clamped,
       L.lambda_local, L.surface, L.weight, L.grad_cost, C.box, C.cost, C.grad_count, C.list, C.first, C.count, C.marginal,
       C.grad_box, L.grad_box, L.grad_split, L.grad_lambda_local);
  x.launch(k, BN);
}

// The ReLU mask once (relu_backward), the parameter gradients (one pass for few rows, a blocked
// two-stage sum for many, in register tiles where the width allows) and the input gradient
// grad W^T (tiled: W transposed, then dense_forward_tiled).
void dense_backward(Device& x, const EncoderLayer& El, size_t rows, const Buffer& in, const Buffer& out,
                    const Buffer& grad_out, const Buffer& w, Buffer& grad_w, Buffer& grad_b, Buffer* grad_in) {
  const char* op = "dense_backward";
  const size_t I = size_t(El.in), O = size_t(El.out), P = I * O + O, block = 256;
  x.need_reals(op, "in", in, rows * I);
  x.need_reals(op, "out", out, rows * O);
  x.need_reals(op, "grad_out", grad_out, rows * O);
  x.need_reals(op, "w", w, I * O);
  x.need_reals(op, "grad_w", grad_w, I * O);
  x.need_reals(op, "grad_b", grad_b, O);
  const Buffer* g = &grad_out;
  Buffer masked;
  if (El.relu) {
    masked = x.reals(rows * O);
    cl_kernel kr = x.kernel("encoder_backward.cl", "relu_backward");
    args(kr, out, grad_out, masked);
    x.launch(kr, rows * O);
    g = &masked;
  }
  if (rows <= 4 * block) {
    cl_kernel kp = x.kernel("encoder_backward.cl", "dense_backward_params");
    args(kp, u32(rows), u32(I), u32(O), in, *g, grad_w, grad_b);
    x.launch(kp, P);
  } else {
    const size_t blocks = (rows + block - 1) / block;
    Buffer partial = x.reals(blocks * P);
    if (O % 16 == 0) {
      cl_kernel k1 = x.kernel("encoder_backward.cl", "dense_backward_params_partial_tiled");
      args(k1, u32(rows), u32(I), u32(O), u32(block), in, *g, partial);
      x.launch(k1, blocks * ((I + 3) / 4 * (O / 16) + O / 16));
    } else {
      cl_kernel k1 = x.kernel("encoder_backward.cl", "dense_backward_params_partial");
      args(k1, u32(rows), u32(I), u32(O), u32(block), in, *g, partial);
      x.launch(k1, blocks * P);
    }
    cl_kernel k2 = x.kernel("encoder_backward.cl", "dense_backward_params_reduce");
    args(k2, u32(I), u32(O), u32(blocks), partial, grad_w, grad_b);
    x.launch(k2, P);
    x.finish();  // `partial` is released when this returns
  }
  Buffer wt;
  if (grad_in) {
    *grad_in = x.reals(rows * I);
    if (I % 16 == 0) {
      wt = x.reals(I * O);
      cl_kernel kt = x.kernel("encoder_backward.cl", "transpose");
      args(kt, u32(I), u32(O), w, wt);
      x.launch(kt, I * O);
      cl_kernel kd = x.kernel("encoder_forward.cl", "dense_forward_tiled");
      args(kd, u32(rows), u32(O), u32(I), u32(0), u32(0), *g, wt, wt, *grad_in);  // no bias: not read
      x.launch(kd, (rows + 3) / 4 * (I / 16));
    } else {
      cl_kernel ki = x.kernel("encoder_backward.cl", "dense_backward_input");
      args(ki, u32(I), u32(O), *g, w, *grad_in);
      x.launch(ki, rows * I);
    }
  }
  x.finish();  // `masked` and `wt` are released when this returns
}

// Dense layers last to first (dL/dy = dL/dlambda' as lambda' = 0.5 + y), then the mean and the
// per-point layers for the paper architecture.
void encoder_backward(Device& x, const EncoderConfig& c, const DeviceParams& p, DeviceLevel& L, DeviceParams& g) {
  const char* op = "encoder_backward";
  const std::vector<EncoderLayer> layers = encoder_layers(c);
  if (p.w.size() != layers.size() || g.w.size() != layers.size())
    throw InvalidArgument("neural op encoder_backward: parameters or gradients for another encoder");
  const size_t rows = L.batch * L.nodes * 3;
  x.need_reals(op, "grad_lambda_local", L.grad_lambda_local, rows);
  const DeviceEncoder& E = L.enc;
  const bool paper = c.arch == EncoderArch::kPaper;
  size_t first_dense = 0;
  while (first_dense < layers.size() && layers[first_dense].per_point) ++first_dense;
  if (E.act.size() != layers.size() - first_dense)
    throw InvalidArgument("neural op encoder_backward: the level has no encoder forward");
  Buffer g_cur = x.reals(rows);
  x.context().copy(L.grad_lambda_local, g_cur, rows * x.real_size());
  for (size_t li = layers.size(); li-- > first_dense;) {
    const Buffer& in = li == first_dense ? (paper ? E.pooled : E.features) : E.act[li - first_dense - 1];
    const bool last = li == first_dense && !paper;  // no gradient into the histogram
    Buffer g_in;
    dense_backward(x, layers[li], rows, in, E.act[li - first_dense], g_cur, p.w[li], g.w[li], g.b[li],
                   last ? nullptr : &g_in);
    if (last) break;
    g_cur = std::move(g_in);
  }
  if (paper) {
    const size_t P = L.batch * 3 * L.list_per_cloud, Cw = size_t(c.summary_width());
    Buffer gp = x.reals(P * Cw);
    cl_kernel kpool = x.kernel("encoder_backward.cl", "mean_pool_backward");
    args(kpool, u32(L.nodes), u32(L.list_per_cloud), u32(Cw), L.first, L.count, g_cur, gp);
    x.launch(kpool, rows * Cw);
    for (size_t li = first_dense; li-- > 0;) {
      const Buffer& in = li == 0 ? E.point_rows : E.point_act[li - 1];
      Buffer g_in;
      dense_backward(x, layers[li], P, in, E.point_act[li], gp, p.w[li], g.w[li], g.b[li], li == 0 ? nullptr : &g_in);
      if (li == 0) break;
      gp = std::move(g_in);
    }
  }
  x.finish();
}

void adam_step(Device& x, const AdamStep& s, Buffer& param, const Buffer& grad, Buffer& m, Buffer& v) {
  const char* op = "adam_step";
  const size_t n = param.bytes() / x.real_size(), rs = x.real_size();
  x.need_reals(op, "grad", grad, n);
  x.need_reals(op, "m", m, n);
  x.need_reals(op, "v", v, n);
  const double c1 = 1 - std::pow(s.beta1, s.t), c2 = 1 - std::pow(s.beta2, s.t);
  cl_kernel k = x.kernel("adam.cl", op);
  args(k, RealArg{s.lr, rs}, RealArg{s.beta1, rs}, RealArg{s.beta2, rs}, RealArg{s.eps, rs}, RealArg{c1, rs},
       RealArg{c2, rs}, RealArg{s.grad_scale, rs}, grad, m, v, param);
  x.launch(k, n);
}

}  // namespace nkd::ops
