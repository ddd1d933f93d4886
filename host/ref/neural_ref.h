// SPDX-License-Identifier: MIT
// CPU reference of the neural top-tree builder, in double, plain loops (STYLE §3): the encoder
// forward/backward, propagation of points into the 6-way expanded tree (compact per-node lists),
// the recursive cost (Eq. 4, hard min forward, soft-min backward §5.1), the replacement count
// gradient (§5.3), the re-parameterised bounds (Eqs. 14-16), the bound penalty (Eqs. 9-10) and Adam.
// The OpenCL kernels compute the same quantities in the same layout and are tested against it.
#pragma once
#include <array>
#include <cstdint>
#include <vector>

#include "nkd/neural/config.h"
#include "nkd/neural/shapes.h"

namespace nkd::ref {

using Box = std::array<double, 6>;  // lo x y z, hi x y z

/// Activations kept by encoder_forward for the backward pass.
struct EncoderCache {
  std::vector<std::vector<double>> point_in;  ///< per per-point layer: its input [total points, in]
  std::vector<size_t> row_first;              ///< paper: first point of each row; size R + 1
  std::vector<std::vector<double>> dense_in;  ///< per dense layer: its input [R, in]
  std::vector<double> y;                      ///< [R] last layer output
};

/// Summary of one row (a node's coordinates along one axis, t in [0, 1]) for the compact
/// encoder: the H-bin histogram as fractions of the row's points (zeros for an empty row).
void encoder_summary_compact(int bins, const std::vector<double>& t, double* out);

/// EncoderConfig::context's 4 inputs of a row: node box, tight bounds of its points, axis.
std::array<double, 4> context_inputs(const Box& box, const Box& tight, int axis);

/// lambda_local[r] = 0.5 + encoder(rows[r]) for every row (Eq. 7's lambda'). `context` [R]: the
/// rows' context inputs, required when c.context.
void encoder_forward(const EncoderConfig& c, const double* params, const std::vector<std::vector<double>>& rows,
                     std::vector<double>& lambda_local, EncoderCache& cache,
                     const std::vector<std::array<double, 4>>* context = nullptr);
/// grad_params += d(sum_r grad_lambda_local[r] lambda_local[r]) / d params.
void encoder_backward(const EncoderConfig& c, const double* params, const EncoderCache& cache,
                      const std::vector<double>& grad_lambda_local, double* grad_params);

/// One level of the expanded tree. Inner levels (k < d) carry splits and encoder outputs.
struct Level {
  size_t nodes = 0;
  std::vector<Box> box;                            ///< [N] node box, root space
  std::vector<uint32_t> count;                     ///< [N]
  std::vector<uint32_t> first;                     ///< [N] start of the node's list
  std::vector<uint32_t> list;                      ///< point ids, per node contiguous
  std::vector<Box> tight;                          ///< [N] tight bounds of the node's points
  std::vector<double> lambda_local;                ///< [N, A] encoder output (relative to tight bounds)
  std::vector<double> lambda;                      ///< [N, A] relative to the node box (Eq. 14)
  std::vector<double> split;                       ///< [N, A] b, root space, clamped into the box
  std::vector<uint8_t> clamped;                    ///< [N, A] 1: the raw offset left the box (no cost gradient)
  std::vector<double> cost;                        ///< [N] C of the node (Eq. 4)
  std::vector<std::array<double, 4>> option_cost;  ///< [N] leaf, x, y, z (inf when not an option)
  std::vector<std::array<double, 4>> weight;       ///< [N] soft-min weights of the options
  std::vector<double> grad_cost, grad_count;       ///< [N]
  std::vector<double> marginal;           ///< [list] per list entry: dL/d(that point) in the node's expanded subtree
  std::vector<Box> grad_box;              ///< [N]
  std::vector<double> grad_split;         ///< [N, A] dL/db
  std::vector<double> grad_lambda_local;  ///< [N, A] dL/dlambda', penalty included
  EncoderCache enc;
};

struct ExpandedTree {
  std::vector<Level> levels;  ///< d + 1 levels
  double root_cost = 0;       ///< C(root)
  double normalised = 0;      ///< C(root) / (ci M)
  double loss_bound = 0;      ///< Eq. 10 for this cloud (before the batch mean)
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
void node_measure_grad(const CostParams& c, const Box& b, double* g);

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

/// Adam (Kingma & Ba), in place, on grad times grad_scale; step t counts from 1.
void adam_step(std::vector<double>& params, const std::vector<double>& grad, std::vector<double>& m,
               std::vector<double>& v, int t, double lr, double grad_scale = 1.0, double beta1 = 0.9,
               double beta2 = 0.999, double eps = 1e-7);

}  // namespace nkd::ref
