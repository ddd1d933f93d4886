// SPDX-License-Identifier: MIT
// Forward pass of the 6-way expanded tree (paper Fig. 1, §4.2, Eq. 4), one level at a time.
//   node_tight_bounds  [B, N]:    tight bounds of each node's points               -> tight [B, N, 6]
//   split_forward      [B, N, A]: lambda' (or a given lambda) -> b clamped into the box (Eqs. 7, 14)
//   propagate_forward  [B, N, A]: child boxes (Eqs. 15-16), counts and compact point lists
//   propagate_count_forward:      the same without the lists (last level of an inference)
//   surface_weight_forward [B, N, A]: the surface weights of the children and their derivatives
//   leaf_cost_forward  [B, N]:    level d: C = ci n, or the expansion leaf term (leaf_term.h)
//   tree_cost_forward  [B, N]:    C = min(leaf?, ct + wL C(L) + wR C(R) per axis), soft-min weights
// Layouts: points [B, M, 3]; list [B, S] (S = 3^k M ids per cloud); box [B, N, 6]; first, count
// [B, N]; per-axis arrays [B, N, A]; children of node n on axis a: 6n + 2a (left), 6n + 2a + 1.
// Outputs are overwritten; one work-item per output row, no atomics: bit-reproducible.
#include "nkd_common.clh"

__kernel void node_tight_bounds(const uint N, const uint M, const uint S, __global const real* points,
                                __global const uint* list, __global const uint* first, __global const uint* count,
                                __global real* tight) {
  const uint bn = get_global_id(0), b = bn / N;
  real lo[3] = {INFINITY, INFINITY, INFINITY}, hi[3] = {-INFINITY, -INFINITY, -INFINITY};
  const uint c = count[bn];
  __global const uint* ids = list + (size_t)b * S + first[bn];
  for (uint j = 0; j < c; ++j) {
    __global const real* p = points + ((size_t)b * M + ids[j]) * 3u;
    for (int a = 0; a < 3; ++a) lo[a] = fmin(lo[a], p[a]), hi[a] = fmax(hi[a], p[a]);
  }
  for (int a = 0; a < 3; ++a) {
    tight[bn * 6u + a] = c ? lo[a] : (real)0;
    tight[bn * 6u + 3u + a] = c ? hi[a] : (real)0;
  }
}

// use_lambda = 0: raw = tight_lo + lambda' (tight extent) (the encoders); 1: raw = lo + lambda ext
// with lambda given in `lambda_in` (tests). Empty nodes split in the middle and carry no gradient.
__kernel void split_forward(const uint use_lambda, __global const real* box, __global const real* tight,
                            __global const uint* count, __global const real* lambda_local,
                            __global const real* lambda_in, __global real* split, __global real* lambda,
                            __global uchar* clamped) {
  const uint i = get_global_id(0), bn = i / 3u, a = i % 3u;
  const real lo = box[bn * 6u + a], hi = box[bn * 6u + 3u + a], ext = hi - lo;
  real raw;
  if (count[bn] == 0u)
    raw = (real)0.5 * (lo + hi);
  else if (use_lambda)
    raw = lo + lambda_in[i] * ext;
  else
    raw = tight[bn * 6u + a] + lambda_local[i] * (tight[bn * 6u + 3u + a] - tight[bn * 6u + a]);
  clamped[i] = (count[bn] == 0u || raw < lo || raw > hi) ? 1 : 0;
  const real s = clamp(raw, lo, hi);
  split[i] = s;
  lambda[i] = ext > NKD_SAFE_EPS ? (s - lo) / ext : (real)0.5;
}

// Work-item i = (b, n, a): writes the boxes of the two children of node bn on axis a (the node's
// box cut at its split) and returns the left child's index.
inline uint child_boxes(const uint N, const uint i, __global const real* box, __global const real* split,
                        __global real* child_box) {
  const uint bn = i / 3u, a = i % 3u, b = bn / N, n = bn % N;
  const uint cl = b * 6u * N + child_index(n, a, 0u), cr = cl + 1u;
  for (int q = 0; q < 6; ++q) child_box[cl * 6u + q] = child_box[cr * 6u + q] = box[bn * 6u + q];
  child_box[cl * 6u + 3u + a] = split[i];
  child_box[cr * 6u + a] = split[i];
  return cl;
}

// The two children of node bn on axis a take one block of the parent's size at
// 3 first + a count (left part first, stable order); a point on the plane goes right.
// Counting the left part first lets one pass write both parts.
__kernel void propagate_forward(const uint N, const uint M, const uint S, __global const real* points,
                                __global const uint* list, __global const uint* first, __global const uint* count,
                                __global const real* box, __global const real* split, __global real* child_box,
                                __global uint* child_first, __global uint* child_count, __global uint* child_list) {
  const uint i = get_global_id(0), bn = i / 3u, a = i % 3u, b = bn / N;
  const real s = split[i];
  const uint cl = child_boxes(N, i, box, split, child_box), cr = cl + 1u;
  const uint c = count[bn];
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global const real* pa = points + (size_t)b * M * 3u + a;  // coordinate a of point 0
  uint left = 0;
  for (uint j = 0; j < c; ++j) left += pa[(size_t)ids[j] * 3u] < s ? 1u : 0u;
  const uint base = 3u * first[bn] + a * c;
  __global uint* out = child_list + (size_t)b * 3u * S;
  uint wl = base, wr = base + left;
  for (uint j = 0; j < c; ++j) {
    const uint id = ids[j];
    if (pa[(size_t)id * 3u] < s)
      out[wl++] = id;
    else
      out[wr++] = id;
  }
  child_first[cl] = base;
  child_count[cl] = left;
  child_first[cr] = base + left;
  child_count[cr] = c - left;
}

// propagate_forward for the last level of an inference: child boxes, counts and firsts as
// propagate_forward writes them, no lists (nothing reads them there); one pass.
__kernel void propagate_count_forward(const uint N, const uint M, const uint S, __global const real* points,
                                      __global const uint* list, __global const uint* first, __global const uint* count,
                                      __global const real* box, __global const real* split, __global real* child_box,
                                      __global uint* child_first, __global uint* child_count) {
  const uint i = get_global_id(0), bn = i / 3u, a = i % 3u, b = bn / N;
  const real s = split[i];
  const uint cl = child_boxes(N, i, box, split, child_box), cr = cl + 1u;
  const uint c = count[bn];
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global const real* pa = points + (size_t)b * M * 3u + a;
  uint left = 0;
  for (uint j = 0; j < c; ++j) left += pa[(size_t)ids[j] * 3u] < s ? 1u : 0u;
  const uint base = 3u * first[bn] + a * c;
  child_first[cl] = base;
  child_count[cl] = left;
  child_first[cr] = base + left;
  child_count[cr] = c - left;
}

// The surface VVH's child weights (issue 20 item 2; the greedy form: nkd/kdtree/build_svh.h) for
// the split at b on axis a over the node's n points: the share of them whose query ball of radius r
// meets the child's box along the axis, the queries drawn like the points,
//   wL = #{p_a < b + r} / n,   wR = #{p_a >= b - r} / n   (r = 0: the count shares),
// and their replacement derivatives in b, the paper's count gradient (count_gradient_paper) at the
// shifted planes: dwL/db from the nearest coordinate at or above b + r, dwR/db from the nearest
// below b - r, each divided by n. surface [B, N, 12]: per axis a at 4a: wL, wR, dwL/db, dwR/db
// (0 for an empty node, which is a leaf of cost 0).
__kernel void surface_weight_forward(const uint N, const uint M, const uint S, const real radius,
                                     const real count_eps, __global const real* points, __global const uint* list,
                                     __global const uint* first, __global const uint* count,
                                     __global const real* split, __global real* surface) {
  const uint i = get_global_id(0), bn = i / 3u, a = i % 3u, b = bn / N;
  const uint c = count[bn];
  __global real* out = surface + (size_t)bn * 12u + 4u * a;
  if (c == 0u) {
    for (int q = 0; q < 4; ++q) out[q] = (real)0;
    return;
  }
  const real s = split[i], up = s + radius, down = s - radius;
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global const real* pa = points + (size_t)b * M * 3u + a;
  uint nl = 0, nr = 0;
  for (uint j = 0; j < c; ++j) {
    const real p = pa[(size_t)ids[j] * 3u];
    nl += p < up ? 1u : 0u;
    nr += p >= down ? 1u : 0u;
  }
  real dl, dr, unused;
  count_gradient_paper(up, count_eps, pa, ids, c, &dl, &unused);
  count_gradient_paper(down, count_eps, pa, ids, c, &unused, &dr);
  const real n = (real)c;
  out[0] = (real)nl / n;
  out[1] = (real)nr / n;
  out[2] = dl / n;
  out[3] = dr / n;
}

// The leaf term (nkd_common.clh leaf_term): ci n, or the expansion's cost from count, box, tight.
__kernel void leaf_cost_forward(const int term, const real ct, const real ci, const real radius, const real a,
                                const real b0, const real b1, const real b2, const real b3, const real b4,
                                const real scale, __global const uint* count, __global const real* box,
                                __global const real* tight, __global real* cost) {
  const uint i = get_global_id(0);
  if (term == NKD_LEAF_TERM_LINEAR) {
    cost[i] = ci * (real)count[i];
    return;
  }
  real d_n, d_box[6];
  cost[i] = leaf_term(term, ct, ci, radius, a, b0, b1, b2, b3, b4, scale, (real)count[i], box + i * 6u, tight + i * 6u,
                      &d_n, d_box);
}

// option_cost / weight [B, N, 4]: leaf, x, y, z; surface: surface_weight_forward's, read only when
// kind is NKD_COST_SURFACE. Infinite options get weight 0; the hard min
// keeps the first of equal options.
__kernel void tree_cost_forward(const uint N, const int kind, const real radius, const real ct, const real ci,
                                const uint leaf_option, const real softmin_t, __global const uint* count,
                                __global const real* box, __global const real* child_box,
                                __global const real* child_cost, __global const real* surface,
                                __global real* option_cost, __global real* weight, __global real* cost) {
  const uint bn = get_global_id(0), b = bn / N, n = bn % N;
  real oc[4] = {INFINITY, INFINITY, INFINITY, INFINITY};
  if (count[bn] == 0u) {
    oc[0] = (real)0;  // an empty node is a leaf of cost 0
  } else {
    if (leaf_option == NKD_LEAF_OPTION_ON) oc[0] = ci * (real)count[bn];
    const real mp = node_measure(kind, radius, box + bn * 6u);
    for (uint a = 0; a < 3u; ++a) {
      const uint cl = b * 6u * N + child_index(n, a, 0u), cr = cl + 1u;
      real wl, wr;
      child_weights(kind, radius, mp, child_box + cl * 6u, child_box + cr * 6u, surface + (size_t)bn * 12u + 4u * a,
                    &wl, &wr);
      oc[a + 1u] = ct + wl * child_cost[cl] + wr * child_cost[cr];
    }
  }
  real best = INFINITY;
  for (int o = 0; o < 4; ++o) best = fmin(best, oc[o]);
  real e[4], z = (real)0;
  for (int o = 0; o < 4; ++o) {
    e[o] = isinf(oc[o]) ? (real)0 : exp(-(oc[o] - best) / softmin_t);
    z += e[o];
  }
  for (int o = 0; o < 4; ++o) {
    option_cost[bn * 4u + o] = oc[o];
    weight[bn * 4u + o] = e[o] / z;
  }
  cost[bn] = best;
}
