// SPDX-License-Identifier: MIT
// The forward and backward passes of the 6-way expanded tree as one short loop over levels and
// ops, written once for both paths: X is ops::Device (the OpenCL kernels, nkd/neural/ops.h) or
// ref::Host (the CPU reference, host/ref/neural_ref.h). Each op is found by argument-dependent
// lookup in X's namespace, so the two paths cannot order or choose their ops differently.
#pragma once
#include <cmath>
#include <vector>

#include "nkd/neural/config.h"

namespace nkd::level_loop {

/// gamma of Eq. 10 on level k of a depth-d tree.
inline double bound_gamma(int d, int k) { return std::pow(2.0, d - k) - 1; }

/// One inner level, L -> C: tight bounds, the encoder (none: the splits come from L.lambda_in),
/// splits, their surface weights (cfg.surface_radius > 0), children (with their point lists unless
/// !lists).
template <class X>
void level_forward(X& x, const NeuralConfig& cfg, const typename X::Points& pts, const typename X::Params* params,
                   typename X::Level& L, typename X::Level& C, bool lists) {
  node_tight_bounds(x, pts, L);
  if (params) encoder_forward(x, cfg.encoder, *params, pts, L);
  split_forward(x, params == nullptr, L);
  if (cfg.surface_radius > 0) surface_weight_forward(x, cfg, pts, L);
  propagate_forward(x, pts, L, C, lists);
}

/// The forward pass over d + 1 levels whose level 0 holds the roots: every inner level, the bound
/// penalty's terms when `penalty` (and encoders), then the cost bottom-up (Eq. 4). params null: fixed
/// splits from each level's lambda_in. !last_lists: the last level gets counts but no lists.
template <class X>
void tree_forward(X& x, const NeuralConfig& cfg, const typename X::Points& pts, std::vector<typename X::Level>& lv,
                  const std::vector<typename X::Params>* params, bool penalty, bool last_lists) {
  const int d = cfg.depth;
  for (int k = 0; k < d; ++k) {
    typename X::Level& L = lv[size_t(k)];
    level_forward(x, cfg, pts, params ? &(*params)[size_t(k)] : nullptr, L, lv[size_t(k) + 1], last_lists || k + 1 < d);
    if (params && penalty) bound_penalty_forward(x, cfg.bound_weight * bound_gamma(d, k), cfg.huber_delta, L);
  }
  // The last level's tight bounds, where it has lists: the expansion leaf term reads them (its
  // callers ask for the lists then), and both paths then hold the same arrays on every level.
  if (last_lists) node_tight_bounds(x, pts, lv[size_t(d)]);
  leaf_cost_forward(x, cfg.cost, lv[size_t(d)]);
  for (int k = d - 1; k >= 0; --k) tree_cost_forward(x, cfg, lv[size_t(k)], lv[size_t(k) + 1]);
}

/// The backward pass of the last forward, from the roots' grad_cost (set by the caller): dL/dC
/// top-down, then boxes, splits and encoders bottom-up. params null: fixed splits (no penalty, no
/// encoder); grads null: no encoder backward. bound_scale = dL/dL_bound.
template <class X>
void tree_backward(X& x, const NeuralConfig& cfg, const typename X::Points& pts, std::vector<typename X::Level>& lv,
                   const std::vector<typename X::Params>* params, std::vector<typename X::Params>* grads,
                   double bound_scale) {
  const int d = cfg.depth;
  const bool marginal = cfg.count_gradient == CountGradient::kMarginal;
  for (int k = 0; k < d; ++k) tree_cost_backward(x, cfg, lv[size_t(k)], lv[size_t(k) + 1]);
  leaf_cost_backward(x, cfg.cost, lv[size_t(d)]);
  if (marginal) leaf_marginal_backward(x, cfg.cost, pts, lv[size_t(d)]);
  for (int k = d - 1; k >= 0; --k) {
    typename X::Level& L = lv[size_t(k)];
    typename X::Level& C = lv[size_t(k) + 1];
    if (marginal) point_marginal_backward(x, pts, L, C);
    const double penalty_scale = params ? bound_scale * cfg.bound_weight * bound_gamma(d, k) : 0.0;
    split_backward(x, cfg, penalty_scale, pts, L, C);
    if (params && grads) encoder_backward(x, cfg.encoder, (*params)[size_t(k)], L, (*grads)[size_t(k)]);
  }
}

}  // namespace nkd::level_loop
