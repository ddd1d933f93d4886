// SPDX-License-Identifier: MIT
// The neural builder on an OpenCL device: per-level encoders and the 6-way expanded tree for a
// batch of clouds, forward and backward, and Adam. It runs the level loop (nkd/neural/level_loop.h)
// over the device ops (nkd/neural/ops.h); the maths is in the kernels and mirrored by the CPU
// reference (host/ref/neural_ref.h), against which tests compare every array.
#pragma once
#include <array>
#include <memory>
#include <string>
#include <vector>

#include "nkd/cl/context.h"
#include "nkd/neural/config.h"
#include "nkd/neural/level.h"
#include "nkd/neural/shapes.h"

namespace nkd {

using Cloud = std::vector<std::array<double, 3>>;  ///< root-space points of one cloud
using Box6 = std::array<double, 6>;                ///< lo x y z, hi x y z

struct LossParts {
  std::vector<double> normalised;  ///< [B] C(root) / (ci M)
  double tree = 0;                 ///< Eq. 8: mean of normalised^2
  double bound = 0;                ///< Eq. 10: batch mean
  double total() const { return tree + bound; }
};

/// One node of a greedy descent: axis -1 for a leaf; left/right index the next level's nodes.
struct GreedyNode {
  int axis = -1;
  double split = 0;  ///< root space
  int left = -1, right = -1;
};

class NeuralCl {
 public:
  /// fp64: build the kernels with -DNKD_REAL_DOUBLE (the device must report cl_khr_fp64).
  /// Which programs the constructor builds: kInference only the forward ones (encoder_forward.cl,
  /// tree_forward.cl); the others then build on first use.
  enum class Programs { kAll, kInference };
  NeuralCl(cl::Context& ctx, const NeuralConfig& cfg, bool fp64 = false, Programs programs = Programs::kAll);
  ~NeuralCl();

  const NeuralConfig& config() const { return cfg_; }
  /// The primitives each sample stands for under the expansion leaf term (N / M of the build at
  /// hand; training uses the config's); no effect under the linear term.
  void set_leaf_scale(double scale) {
    if (!cfg_.cost.leaf.linear()) cfg_.cost.leaf.scale = scale;
  }
  bool fp64() const { return fp64_; }

  /// Parameters per level (flat, EncoderConfig layout: W [in, out] then b per layer).
  void set_params(const std::vector<std::vector<double>>& p);
  std::vector<std::vector<double>> params();
  std::vector<std::vector<double>> grads();
  /// Adam's first and second moments (for checkpoints), same layout as params().
  std::vector<std::vector<double>> adam_m();
  std::vector<std::vector<double>> adam_v();
  void set_adam_state(const std::vector<std::vector<double>>& m, const std::vector<std::vector<double>>& v);
  void zero_grads();

  /// Forward pass over a batch of clouds of equal size M (root space) with their root boxes.
  /// With fixed_lambda ([d][N*A], shared by the batch) the splits ignore the encoders (tests).
  LossParts forward(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots,
                    const std::vector<std::vector<double>>* fixed_lambda = nullptr);
  /// The forward of inference: the same costs, options and splits as forward() for one cloud
  /// (root normalised cost returned), without the bound penalty and without the last level's point
  /// lists (its counts and boxes only). backward() and level(k, full = true) refuse to follow it.
  double forward_inference(const Cloud& cloud, const Box6& root);
  /// Backward of the loss of the last forward (Eq. 11, batch mean); parameter gradients are
  /// accumulated (+=) until zero_grads(). count_gradient / softmin come from the config.
  void backward();
  /// Backward with given dL/dC(root) per cloud and dL/dLbound (tests).
  void backward(const std::vector<double>& grad_root, double bound_scale);
  /// One Adam step over all parameters (step t from 1) on the gradients times grad_scale (the
  /// global-norm clip's factor; 1 leaves them as they are, bit for bit).
  void adam(double lr, int t, double grad_scale = 1.0, double beta1 = 0.9, double beta2 = 0.999, double eps = 1e-7);

  /// Level k's arrays; full = false reads only box, count, split and option_cost (inference).
  LevelArrays level(int k, bool full = true);
  /// Greedy inference (§4.3) of one cloud: the encoders run level by level on the chosen nodes
  /// only (<= 2^k per level instead of 6^k). Result [level][node].
  std::vector<std::vector<GreedyNode>> infer_greedy(const Cloud& cloud, const Box6& root, int depth);
  /// Milliseconds of the last forward and backward (device time including transfers).
  double ms_forward = 0, ms_backward = 0;
  /// Milliseconds the constructor spent building the OpenCL programs.
  double ms_setup = 0;

 private:
  LossParts forward_impl(const std::vector<Cloud>& clouds, const std::vector<Box6>& roots,
                         const std::vector<std::vector<double>>* fixed_lambda, bool training);
  enum class Which { kParams, kGrads, kM, kV };
  std::vector<std::vector<double>> gather(Which which);
  void scatter(Which which, const std::vector<std::vector<double>>& p);
  struct Impl;
  std::unique_ptr<Impl> impl_;
  cl::Context& ctx_;
  NeuralConfig cfg_;
  bool fp64_;
};

}  // namespace nkd
