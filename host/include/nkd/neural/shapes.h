// SPDX-License-Identifier: MIT
// Shapes of the 6-way expanded tree (paper Fig. 1, §5.1) and of the encoder's parameters, shared by
// the CPU reference and the OpenCL path. Shape letters (kernels/README.md): B batch, M points per
// cloud, L level, N nodes on a level (6^L), A = 3 axes, C channels, P parameters per encoder.
//
// Level k holds 6^k nodes; node n's candidate split on axis a has children 6n + 2a (left) and
// 6n + 2a + 1 (right) on level k + 1. Levels 0..d-1 carry encoders and splits; level d is leaves.
#pragma once
#include <cstddef>
#include <cstdint>
#include <limits>
#include <vector>

#include "nkd/neural/config.h"

namespace nkd {

inline size_t level_nodes(int k) {
  size_t n = 1;
  for (int i = 0; i < k; ++i) n *= 6;
  return n;
}
inline size_t child_index(size_t n, int axis, int side) { return 6 * n + 2 * size_t(axis) + size_t(side); }

/// The one safe-division epsilon of the neural layer: extents and measures below it are treated as
/// zero. The kernels' NKD_SAFE_EPS_VALUE (kernels/nkd_constants.h); neural_cl.cpp asserts they agree.
constexpr double kSafeEps = 1e-12;

/// Measure (SAH surface area, VVH volume expanded by r) of a root-space box [lo xyz, hi xyz],
/// as the kernels compute it (kernels/nkd_common.clh node_measure).
inline double box_measure(const CostParams& c, const double* b) {
  double e0 = b[3] - b[0] > 0 ? b[3] - b[0] : 0, e1 = b[4] - b[1] > 0 ? b[4] - b[1] : 0,
         e2 = b[5] - b[2] > 0 ? b[5] - b[2] : 0;
  if (c.kind == CostKind::kSah) return 2 * (e0 * e1 + e1 * e2 + e2 * e0);
  double r2 = 2 * c.radius;
  return (e0 + r2) * (e1 + r2) * (e2 + r2);
}

/// The greedy choice of §4.3 at node n: the axis whose inferred offset has the lowest one-level
/// cost (Eq. 4 with leaf children, ct + ci (m(l)/m(n) N(l) + m(r)/m(n) N(r))), or -1 (a leaf) where
/// leaves are allowed (cfg.leaf_option) and ci N(n) costs no more. `box`: the node's [lo, hi];
/// `child_box` and `child_count`: the level below's 6-way arrays (child_index); `surface`: the
/// node's 12 surface weights (NeuralConfig::surface_radius > 0) in place of the measure ratios. Greedy inference
/// and a top read out shallower than trained both choose with it.
inline int greedy_axis(const NeuralConfig& cfg, size_t n, uint32_t count, const double* box, const double* child_box,
                       const uint32_t* child_count, const double* surface = nullptr) {
  const double ct = cfg.cost.cost_traversal, ci = cfg.cost.cost_intersect;
  double mp = box_measure(cfg.cost, box), best = std::numeric_limits<double>::infinity();
  int axis = -1;
  for (int a = 0; a < 3; ++a) {
    size_t cl = child_index(n, a, 0), cr = cl + 1;
    double wl = mp > kSafeEps ? box_measure(cfg.cost, &child_box[cl * 6]) / mp : 1.0,
           wr = mp > kSafeEps ? box_measure(cfg.cost, &child_box[cr * 6]) / mp : 1.0;
    if (surface) wl = surface[4 * a], wr = surface[4 * a + 1];
    double c = ct + ci * (wl * child_count[cl] + wr * child_count[cr]);
    if (c < best) best = c, axis = a;
  }
  if (cfg.leaf_option && ci * count <= best) axis = -1;
  return axis;
}

/// One dense layer of an encoder: y = act(x W + b), W [in, out] row-major at params[w], b at params[b].
struct EncoderLayer {
  int in = 0, out = 0;
  bool relu = true;
  bool per_point = false;  ///< applied to every point before the mean (paper architecture)
  size_t w = 0, b = 0;
};

/// The layers of one encoder in order; the last is linear with out = 1. Offsets add up to
/// EncoderConfig::parameter_count().
std::vector<EncoderLayer> encoder_layers(const EncoderConfig& c);

}  // namespace nkd
