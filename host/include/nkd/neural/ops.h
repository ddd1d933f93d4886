// SPDX-License-Identifier: MIT
// The neural builder's ops on an OpenCL device, one function per op. Each checks the shapes of the
// buffers it is given, launches its kernels (named as the op in kernels/*.cl) and returns; none
// waits unless it must release a temporary. The CPU reference has a function of the same name and
// the same arguments for each (host/ref/neural_ref.h, namespace nkd::ref), the tests compare the
// two op by op (tests/neural/test_ops.cpp), and nkd_bench_ops times each. Both paths run the same
// level loop over these ops (nkd/neural/level_loop.h). The paper's equations per op:
// docs/EQUATIONS.md.
#pragma once
#include <string>
#include <vector>

#include "nkd/cl/context.h"
#include "nkd/neural/config.h"
#include "nkd/neural/level.h"
#include "nkd/neural/shapes.h"

namespace nkd::ops {

/// The device path's encoder activations, kept for the backward pass.
struct DeviceEncoder {
  cl::Buffer features;                ///< compact: summaries [B N 3, W]
  cl::Buffer point_rows;              ///< paper: per-point inputs [B 3 S]
  std::vector<cl::Buffer> point_act;  ///< paper: per per-point layer, its output
  cl::Buffer pooled;                  ///< paper: mean over the row's points [B N 3, C]
  std::vector<cl::Buffer> act;        ///< per dense layer, its output
};

/// Storage of the device path: OpenCL buffers of `real` (float, or double with fp64), uint, uchar.
struct DeviceArrays {
  using Real = cl::Buffer;
  using U32 = cl::Buffer;
  using U8 = cl::Buffer;
  using Encoder = DeviceEncoder;
};

using DeviceLevel = LevelT<DeviceArrays>;
using DevicePoints = PointsT<DeviceArrays>;

/// One level's encoder parameters (or their gradients, or Adam's moments): per layer W [in, out]
/// and b [out] (EncoderLayer order).
struct DeviceParams {
  std::vector<cl::Buffer> w, b;
};

/// An OpenCL context as the ops use it: the kernels' real type (float, or double with fp64) and
/// the launch size.
class Device {
 public:
  using Level = DeviceLevel;
  using Points = DevicePoints;
  using Params = DeviceParams;
  using Real = cl::Buffer;

  Device(cl::Context& ctx, bool fp64);
  cl::Context& context() const { return ctx_; }
  size_t real_size() const { return rs_; }
  const std::string& options() const { return opts_; }
  /// Work-group size of every launch (0: the runtime's choice; 1 for inference on a CPU device,
  /// see NeuralCl::launch in neural_cl.cpp).
  size_t local = 0;

  cl::Buffer reals(size_t n) const { return ctx_.alloc(n * rs_); }
  /// Values as the kernels' reals (float or double), and back: for asynchronous transfers, whose
  /// host memory must outlive the call.
  std::vector<char> pack(const std::vector<double>& v) const;
  std::vector<double> unpack(const std::vector<char>& bytes) const;
  void put(const cl::Buffer& b, const std::vector<double>& v) const;
  void put_u32(const cl::Buffer& b, const std::vector<uint32_t>& v) const;
  std::vector<double> get(const cl::Buffer& b, size_t n) const;
  std::vector<uint32_t> get_u32(const cl::Buffer& b, size_t n) const;
  std::vector<uint8_t> get_u8(const cl::Buffer& b, size_t n) const;
  cl_kernel kernel(const char* file, const char* name) const { return ctx_.kernel(file, name, opts_); }
  void launch(cl_kernel k, size_t global) const { ctx_.run(k, global, local); }
  void zero(const cl::Buffer& b) const { ctx_.fill_zero(b); }
  void finish() const { ctx_.finish(); }

  /// A level's buffers for B clouds of N nodes and S list entries each; `inner` adds the splits'.
  void alloc_level(Level& L, size_t B, size_t N, size_t S, bool inner) const;
  /// Points [B, M, 3] on the device.
  Points points(const std::vector<double>& xyz, size_t B, size_t M) const;
  /// Level arrays in and out (tests, read-backs): those of for_each_array that `host` holds.
  void upload(const HostLevel& host, Level& L) const;
  HostLevel download(const Level& L, bool inner, bool backward) const;

  /// Throws InvalidArgument naming the op and the array when `b` holds fewer than n values of
  /// `elem` bytes.
  static void need(const char* op, const char* array, const cl::Buffer& b, size_t n, size_t elem);
  void need_reals(const char* op, const char* array, const cl::Buffer& b, size_t n) const {
    need(op, array, b, n, rs_);
  }

 private:
  cl::Context& ctx_;
  size_t rs_;
  std::string opts_;
};

// Forward (kernels/tree_forward.cl, encoder_forward.cl, loss.cl).

/// Tight bounds of each node's points: L.tight [B, N, 6] (0 for an empty node).
void node_tight_bounds(Device& x, const DevicePoints& pts, DeviceLevel& L);
/// The encoder on every (node, axis) row of L (§4.1): L.lambda_local = 0.5 + encoder(row), the
/// activations in L.enc.
void encoder_forward(Device& x, const EncoderConfig& c, const DeviceParams& p, const DevicePoints& pts, DeviceLevel& L);
/// Splits (Eqs. 7, 14): b from lambda' through the tight bounds, or (use_lambda) from L.lambda_in
/// relative to the box; clamped into the box: L.split, L.lambda, L.clamped.
void split_forward(Device& x, bool use_lambda, DeviceLevel& L);
/// Children (Eqs. 15-16): C.box, C.first, C.count and, with `lists`, C.list.
void propagate_forward(Device& x, const DevicePoints& pts, const DeviceLevel& L, DeviceLevel& C, bool lists);
/// The surface weights of L's splits (cfg.surface_radius > 0): L.surface [B, N, 12]
/// (kernels/tree_forward.cl surface_weight_forward).
void surface_weight_forward(Device& x, const NeuralConfig& cfg, const DevicePoints& pts, DeviceLevel& L);
/// L.penalty = scale Lb(lambda') (Eq. 9) on non-empty nodes; scale = bound weight x gamma (Eq. 10).
void bound_penalty_forward(Device& x, double scale, double huber_delta, DeviceLevel& L);
/// Level d: L.cost = the leaf term of cost.leaf (leaf_term.h): ci count, or the expansion's cost
/// from count, L.box and L.tight.
void leaf_cost_forward(Device& x, const CostParams& cost, DeviceLevel& L);
/// Eq. 4 from the children's costs (the surface weights L.surface with cfg.surface_radius > 0): L.option_cost, L.weight (soft-min, §5.1), L.cost (hard min).
void tree_cost_forward(Device& x, const NeuralConfig& cfg, DeviceLevel& L, const DeviceLevel& C);
/// One dense layer: y [rows, out] = act(x W + b) (encoder_layers).
void dense_forward(Device& x, const EncoderLayer& layer, size_t rows, const cl::Buffer& in, const cl::Buffer& w,
                   const cl::Buffer& b, cl::Buffer& out);

// Backward (kernels/tree_backward.cl, encoder_backward.cl, adam.cl).

/// dL/dC top-down through the soft-min weights: C.grad_cost (=), L.grad_count's leaf part (=).
void tree_cost_backward(Device& x, const NeuralConfig& cfg, DeviceLevel& L, DeviceLevel& C);
/// Level d: L.grad_count = dC/dn L.grad_cost, L.grad_box = dC/dbox L.grad_cost (0 for ci n).
void leaf_cost_backward(Device& x, const CostParams& cost, DeviceLevel& L);
/// Level d, kMarginal: every list entry's marginal dL/d(point) is its node's grad_count.
void leaf_marginal_backward(Device& x, const CostParams& cost, const DevicePoints& pts, DeviceLevel& L);
/// Inner level, kMarginal: L.marginal per list entry = grad_count + its entries in the children.
void point_marginal_backward(Device& x, const DevicePoints& pts, DeviceLevel& L, const DeviceLevel& C);
/// Boxes and splits (Eqs. 14-16, §5.3, Eqs. 9-10): C.grad_box (+= the weights' numerators),
/// L.grad_box, L.grad_split, L.grad_lambda_local (=), with the count gradient of cfg and the bound
/// penalty's gradient times penalty_scale.
void split_backward(Device& x, const NeuralConfig& cfg, double penalty_scale, const DevicePoints& pts, DeviceLevel& L,
                    DeviceLevel& C);
/// The encoder's parameter gradients from L.grad_lambda_local (+= into g).
void encoder_backward(Device& x, const EncoderConfig& c, const DeviceParams& p, DeviceLevel& L, DeviceParams& g);
/// One dense layer backward: grad_w, grad_b (+=) and, unless null, grad_in (=) from grad_out and
/// the layer's output `out` (the ReLU mask). Summation orders fixed: bit-reproducible.
void dense_backward(Device& x, const EncoderLayer& layer, size_t rows, const cl::Buffer& in, const cl::Buffer& out,
                    const cl::Buffer& grad_out, const cl::Buffer& w, cl::Buffer& grad_w, cl::Buffer& grad_b,
                    cl::Buffer* grad_in);
/// Adam (Kingma & Ba) in place on param, m, v from grad times s.grad_scale.
void adam_step(Device& x, const AdamStep& s, cl::Buffer& param, const cl::Buffer& grad, cl::Buffer& m, cl::Buffer& v);

}  // namespace nkd::ops
