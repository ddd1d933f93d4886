// SPDX-License-Identifier: MIT
// Configuration of the neural top-tree builder (paper §4-5) and its encoder, shared by the CPU
// reference (host/ref), the OpenCL path (host/src/neural) and the trainer. Read from JSON.
#pragma once
#include <string>
#include <vector>

#include "nkd/kdtree/cost.h"

namespace nkd {

/// The encoder architectures (EncoderConfig::arch); JSON "compact" and "paper".
enum class EncoderArch { kCompact, kPaper };
const char* to_string(EncoderArch a);
/// InvalidArgument naming the accepted names for any other.
EncoderArch parse_encoder_arch(const std::string& s);

struct EncoderConfig {
  /// "compact" (default): an H-bin histogram of the node's coordinates along the axis, normalised
  /// to the node's tight bounds, then dense layers. "paper": per-point dense layers 1 -> 128 ->
  /// 128 -> 128 (the authors' 1x1 convolutions, input t in [1, 2]), a mean over the node's points,
  /// then dense 128 -> 128 -> 64 -> 1.
  EncoderArch arch = EncoderArch::kCompact;
  int hist_bins = 32;                  ///< compact: histogram bins H
  std::vector<int> point_widths;       ///< paper: per-point widths after the input (128,128,128)
  std::vector<int> hidden = {32, 32};  ///< widths of the dense layers after the summary
  /// compact: 4 more inputs per row after the histogram, what the histogram cannot see and the
  /// greedy builder uses: the node box's empty space below and above the tight bounds along the
  /// axis (fractions of the box extent), and the other two box extents relative to this one
  /// (log2, clamped to [-8, 8], divided by 8; smaller first). JSON "context"; absent: false.
  bool context = false;
  static constexpr int kContextInputs = 4;
  /// Parameters of one encoder (weights and biases of every layer).
  size_t parameter_count() const;
  /// Input width of the first dense layer after the summary (H, or the last point width).
  int summary_width() const;
};

/// Gradient of the piecewise-constant point counts with respect to a split (§5.3).
/// kPaper: dN_L/db = n / (e + eps) towards the nearest point above b and dN_R/db = -n' / (e' + eps')
/// towards the nearest below, each multiplied by its child's count gradient; below the last level
/// that child gradient is zero for complete trees, so splits above it see no point crossing them.
/// kMarginal (default): a point crossing the plane changes the cost by its marginal cost in the
/// subtree it enters minus that in the subtree it leaves (dL/d(point) summed over the leaves of the
/// expanded subtree that hold it, taken from the nearest point on either side), times one density
/// rho = (n / (e + eps) + n' / (e' + eps')) / 2 shared by both sides (dN_L = -dN_R). At the last
/// level the marginals are the children's count gradients, so it differs from kPaper only in the
/// symmetric density there. kNone drops the count gradient (finite-difference tests).
enum class CountGradient { kNone, kPaper, kMarginal };
const char* to_string(CountGradient g);

struct NeuralConfig {
  int depth = 5;              ///< levels of the top tree (encoders), 1..7
  CostParams cost;            ///< SAH or VVH, ct, ci, r (normalised units)
  bool leaf_option = false;   ///< inner nodes may also be leaves (authors' default: complete trees)
  double softmin_t = 1.0;     ///< nLSE sharpness; softmax weights exp(-C/t) over Eq. 4's options, C in units of ci
  double count_eps = 1e-3;    ///< e in dN/db = n / (eps + e), root units (§5.3)
  double huber_delta = 0.1;   ///< Eq. 9's Huber parameter
  double bound_weight = 1.0;  ///< extra factor on Eq. 10 (gamma = 2^(d-k) - 1 is applied inside)
  CountGradient count_gradient = CountGradient::kMarginal;  ///< JSON "count_gradient"; absent: "paper" (older files)
  /// The surface VVH in the top's cost (issue 20 item 2; VVH only): > 0 replaces each child's
  /// weight m(child) / m(node) by the share of its parent's points within this radius of the
  /// child's box along the split axis (the queries drawn like the points: nkd/kdtree/build_svh.h),
  /// with the count gradient's replacement derivatives (kernels/tree_forward.cl
  /// surface_weight_forward). Root units (the root's largest extent 1), as cost.radius. JSON
  /// "surface_radius"; absent or 0: the measure weights.
  double surface_radius = 0;
  /// The kind the tree kernels are given: NKD_COST_SURFACE with surface weights, else cost.kind.
  int top_kind() const;
  EncoderConfig encoder;

  static NeuralConfig paper_architecture();
  /// Throws InvalidArgument naming the field for out-of-range values.
  void validate() const;
};

/// One Adam (Kingma & Ba) step: rate, step t from 1, the factor on the gradient (the global-norm
/// clip's; 1 leaves it as it is, bit for bit) and Adam's constants.
struct AdamStep {
  double lr = 1e-3;
  int t = 1;
  double grad_scale = 1.0, beta1 = 0.9, beta2 = 0.999, eps = 1e-7;
};

NeuralConfig neural_config_from_json(const std::string& text, const std::string& path);
std::string neural_config_to_json(const NeuralConfig& c);

}  // namespace nkd
