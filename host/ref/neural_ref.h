// SPDX-License-Identifier: MIT
// CPU reference of the neural top-tree builder, in double, plain loops (STYLE §3): one function per
// device op (nkd/neural/ops.h), with the op's name and arguments, run by the same level loop
// (nkd/neural/level_loop.h): the encoder forward/backward, propagation of points into the 6-way
// expanded tree (compact per-node lists), the recursive cost (Eq. 4, hard min forward, soft-min
// backward §5.1), the replacement count gradient (§5.3), the re-parameterised bounds (Eqs. 14-16),
// the bound penalty (Eqs. 9-10) and Adam. The kernels compute the same quantities in the same
// layout and are tested against it, op by op and pass by pass.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include "nkd/neural/config.h"
#include "nkd/neural/level.h"
#include "nkd/neural/shapes.h"

namespace nkd::ref {

using Box = std::array<double, 6>;  // lo x y z, hi x y z

/// Summary of one row (a node's coordinates along one axis, t in [0, 1]) for the compact
/// encoder: the H-bin histogram as fractions of the row's points (zeros for an empty row).
void encoder_summary_compact(int bins, const std::vector<double>& t, double* out);

/// EncoderConfig::context's 4 inputs of a row: node box, tight bounds of its points, axis.
std::array<double, 4> context_inputs(const Box& box, const Box& tight, int axis);

/// The row encoder: lambda_local[r] = 0.5 + encoder(rows[r]) for every row (Eq. 7's lambda'),
/// each row a node's coordinates along one axis relative to its tight bounds. `context` [R]: the
/// rows' context inputs, required when c.context. The op encoder_forward runs it on a level.
void encoder_rows_forward(const EncoderConfig& c, const double* params, const std::vector<std::vector<double>>& rows,
                          std::vector<double>& lambda_local, EncoderCache& cache,
                          const std::vector<std::array<double, 4>>* context = nullptr);
/// grad_params += d(sum_r grad_lambda_local[r] lambda_local[r]) / d params.
void encoder_rows_backward(const EncoderConfig& c, const double* params, const EncoderCache& cache,
                           const std::vector<double>& grad_lambda_local, double* grad_params);

/// The host path of the level loop (nkd/neural/level_loop.h): the ops below, one per device op
/// of the same name and arguments (nkd/neural/ops.h), in plain loops over double.
struct Host {
  using Level = HostLevel;
  using Points = PointsT<HostArrays>;
  using Params = std::vector<double>;  ///< one level's encoder, flat (EncoderConfig layout)
  using Real = std::vector<double>;
  /// A level's arrays for B clouds of N nodes and S list entries each (zeros); `inner` adds the
  /// splits'.
  void alloc_level(Level& L, size_t B, size_t N, size_t S, bool inner) const;
  /// Points [B, M, 3].
  Points points(const std::vector<double>& xyz, size_t B, size_t M) const;
};
using Level = HostLevel;
using Points = Host::Points;

// The ops; each is documented at its device twin in nkd/neural/ops.h.
void node_tight_bounds(Host& x, const Points& pts, Level& L);
void encoder_forward(Host& x, const EncoderConfig& c, const Host::Params& p, const Points& pts, Level& L);
void split_forward(Host& x, bool use_lambda, Level& L);
void propagate_forward(Host& x, const Points& pts, const Level& L, Level& C, bool lists);
void surface_weight_forward(Host& x, const NeuralConfig& cfg, const Points& pts, Level& L);
void bound_penalty_forward(Host& x, double scale, double huber_delta, Level& L);
void leaf_cost_forward(Host& x, const CostParams& cost, Level& L);
void tree_cost_forward(Host& x, const NeuralConfig& cfg, Level& L, const Level& C);
void dense_forward(Host& x, const EncoderLayer& layer, size_t rows, const Host::Real& in, const Host::Real& w,
                   const Host::Real& b, Host::Real& out);
void tree_cost_backward(Host& x, const NeuralConfig& cfg, Level& L, Level& C);
void leaf_cost_backward(Host& x, const CostParams& cost, Level& L);
void leaf_marginal_backward(Host& x, const CostParams& cost, const Points& pts, Level& L);
void point_marginal_backward(Host& x, const Points& pts, Level& L, const Level& C);
void split_backward(Host& x, const NeuralConfig& cfg, double penalty_scale, const Points& pts, Level& L, Level& C);
void encoder_backward(Host& x, const EncoderConfig& c, const Host::Params& p, Level& L, Host::Params& g);
void dense_backward(Host& x, const EncoderLayer& layer, size_t rows, const Host::Real& in, const Host::Real& out,
                    const Host::Real& grad_out, const Host::Real& w, Host::Real& grad_w, Host::Real& grad_b,
                    Host::Real* grad_in);
void adam_step(Host& x, const AdamStep& s, Host::Real& param, const Host::Real& grad, Host::Real& m, Host::Real& v);

/// One-cloud levels as one level of that many clouds (every array is batch-major; the encoders'
/// activations are not joined: run encoder_forward on the joined level to have them).
Level join_batch(const std::vector<Level>& clouds);

struct ExpandedTree {
  std::vector<Level> levels;  ///< d + 1 levels, one cloud each
  double root_cost = 0;       ///< C(root)
  double normalised = 0;      ///< C(root) / (ci M)
  double loss_bound = 0;      ///< Eq. 10 for this cloud (before the batch mean)
  bool fixed_splits = false;  ///< the splits came from fixed lambda, not the encoders
};

/// Forward pass over one cloud. points: [M] root-space coordinates; root: their box.
/// params[k]: the level-k encoder. With `fixed_lambda` ([d][N*A], tests), the splits come from
/// lambda relative to each node box (b = lo + lambda ext) instead of the encoders.
ExpandedTree tree_forward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, const Box& root,
                          const std::vector<std::vector<double>>& params,
                          const std::vector<std::vector<double>>* fixed_lambda = nullptr);

/// Backward pass. grad_root = dL/dC(root); bound_scale = dL/dL_bound of this cloud. Fills the
/// tree's gradient fields; grad_params[k] += the level-k encoder's parameter gradients (skipped
/// when grad_params is null, e.g. with fixed lambda).
void tree_backward(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points, ExpandedTree& t,
                   double grad_root, double bound_scale, const std::vector<std::vector<double>>& params,
                   std::vector<std::vector<double>>* grad_params);

/// Eq. 9 and its derivative.
double bound_penalty(double x, double delta);
double bound_penalty_grad(double x, double delta);

/// Node measure (SA or expanded volume) and its gradient wrt the 6 box coordinates.
double node_measure(const CostParams& c, const Box& b);
void node_measure_grad(const CostParams& c, const double* b, double* g);

/// Replacement count gradients of one split (§5.3): dN_L/db = n / (eps + e) with eps the distance
/// from b up to the nearest coordinate >= b and n the points there; dN_R/db = -n' / (eps' + e)
/// towards the nearest coordinate < b. Zero where no such point exists.
void count_gradient_paper(const std::vector<double>& coords, double b, double e, double& d_left, double& d_right);

/// The kMarginal count gradient of one split (CountGradient): the nearest points below b (at
/// x_below, n_below of them, mean marginal m_below in the left child) and above (x_above, n_above,
/// m_above in the right child): (m_below - m_above) (n_above / (x_above - b + e) + n_below /
/// (b - x_below + e)) / 2.
double count_gradient_marginal(double b, double e, double x_below, double n_below, double m_below, double x_above,
                               double n_above, double m_above);

/// Gradient descent on the split parameters themselves (no encoder): every lambda of the expanded
/// tree a free parameter (relative to its node box, 0.5 to start), Adam at `lr` on the normalised
/// cost through tree_backward, `iters` forward passes. Diagnostic of the gradients
/// (nkd_bench_descent, tests): start, lowest and last normalised cost.
struct DescentResult {
  double start = 0, best = 0, last = 0;
};
DescentResult descend_split_parameters(const NeuralConfig& cfg, const std::vector<std::array<double, 3>>& points,
                                       const Box& root, int iters, double lr);

}  // namespace nkd::ref
