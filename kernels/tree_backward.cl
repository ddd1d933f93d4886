// SPDX-License-Identifier: MIT
// Backward pass of the expanded tree (paper §5): soft-min routing (§5.1), re-parameterised bounds
// (Eqs. 14-16), replacement count gradients (§5.3, Eqs. 18-19), the bound penalty (Eqs. 9-10).
//   tree_cost_backward [B, N] (top-down):  grad_cost of the 6 children (=), grad_count leaf part (=)
//   leaf_cost_backward [B, N] (level d):   grad_count = dC/dn grad_cost, grad_box = dC/dbox grad_cost (=)
//   leaf_marginal_backward / point_marginal_backward [B, N] (bottom-up): per list entry, the
//     marginal dL/d(point) in the node's expanded subtree (=), for the kMarginal count gradient
//   split_backward     [B, N] (bottom-up): adds the weight numerators to the children's grad_box
//     (+=, each child has one parent), writes grad_box of the node (=), grad_split and
//     grad_lambda_local (=, the penalty's gradient included); surface weights add nothing to the
//     boxes, their replacement derivatives in b go to grad_split
// Same layouts as tree_forward.cl. No atomics: bit-reproducible.
#include "nkd_common.clh"

__kernel void tree_cost_backward(const uint N, const int kind, const real radius, const real ci,
                                 __global const uint* count, __global const real* box, __global const real* child_box,
                                 __global const real* surface, __global const real* weight,
                                 __global const real* grad_cost, __global real* grad_count,
                                 __global real* child_grad_cost) {
  const uint bn = get_global_id(0), b = bn / N, n = bn % N;
  const real G = grad_cost[bn];
  const real mp = node_measure(kind, radius, box + bn * 6u);
  const int empty = count[bn] == 0u;
  grad_count[bn] = empty ? (real)0 : weight[bn * 4u] * G * ci;
  for (uint a = 0; a < 3u; ++a) {
    const uint cl = b * 6u * N + child_index(n, a, 0u), cr = cl + 1u;
    real wl, wr;
    child_weights(kind, radius, mp, child_box + cl * 6u, child_box + cr * 6u, surface + (size_t)bn * 12u + 4u * a, &wl,
                  &wr);
    const real ga = empty ? (real)0 : weight[bn * 4u + 1u + a] * G;
    child_grad_cost[cl] = ga * wl;
    child_grad_cost[cr] = ga * wr;
  }
}

__kernel void leaf_cost_backward(const int term, const real ct, const real ci, const real radius, const real a,
                                 const real b0, const real b1, const real b2, const real b3, const real b4,
                                 const real scale, __global const uint* count, __global const real* box,
                                 __global const real* tight, __global const real* grad_cost,
                                 __global real* grad_count, __global real* grad_box) {
  const uint i = get_global_id(0);
  if (term == NKD_LEAF_TERM_LINEAR) {
    grad_count[i] = ci * grad_cost[i];
    for (int q = 0; q < 6; ++q) grad_box[i * 6u + q] = (real)0;  // the box enters through the parent only
    return;
  }
  real d_n, d_box[6];
  leaf_term(term, ct, ci, radius, a, b0, b1, b2, b3, b4, scale, (real)count[i], box + i * 6u, tight + i * 6u, &d_n,
            d_box);
  const real g = grad_cost[i];
  grad_count[i] = d_n * g;
  for (int q = 0; q < 6; ++q) grad_box[i * 6u + q] = d_box[q] * g;
}

// Linear term: every point's marginal is the node's count gradient. Expansion term: the removal
// marginal grad_cost (C(n, T) - C(n - 1, T without the point)); a point on a face of T moves it to
// the second coordinate of that side (repeats counted).
__kernel void leaf_marginal_backward(const uint N, const uint M, const uint S, const int term, const real ct,
                                     const real ci, const real radius, const real a, const real b0, const real b1,
                                     const real b2, const real b3, const real b4, const real scale,
                                     __global const real* points, __global const uint* list, __global const uint* first,
                                     __global const uint* count, __global const real* box, __global const real* tight,
                                     __global const real* grad_cost, __global const real* grad_count,
                                     __global real* marginal) {
  const uint bn = get_global_id(0), b = bn / N, c = count[bn];
  __global real* out = marginal + (size_t)b * S + first[bn];
  if (term == NKD_LEAF_TERM_LINEAR) {
    const real g = grad_count[bn];
    for (uint j = 0; j < c; ++j) out[j] = g;
    return;
  }
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global const real* pb = points + (size_t)b * M * 3u;
  real bx[6], tb[6];
  for (int q = 0; q < 6; ++q) {
    bx[q] = box[bn * 6u + q];
    tb[q] = tight[bn * 6u + q];
  }
  real lo2[3], hi2[3];
  for (int q = 0; q < 3; ++q) {
    real m1 = INFINITY, m2 = INFINITY, x1 = -INFINITY, x2 = -INFINITY;
    for (uint j = 0; j < c; ++j) {
      const real v = pb[(size_t)ids[j] * 3u + q];
      if (v < m1) {
        m2 = m1;
        m1 = v;
      } else if (v < m2) {
        m2 = v;
      }
      if (v > x1) {
        x2 = x1;
        x1 = v;
      } else if (v > x2) {
        x2 = v;
      }
    }
    lo2[q] = m2;
    hi2[q] = x2;
  }
  real d_n, d_box[6];
  const real all = leaf_term_v(term, ct, ci, radius, a, b0, b1, b2, b3, b4, scale, (real)c, bx, tb, &d_n, d_box);
  const real g = grad_cost[bn];
  // A point off every face of T leaves T as it is: one value for all of them.
  const real inside =
      c > 1u ? leaf_term_v(term, ct, ci, radius, a, b0, b1, b2, b3, b4, scale, (real)(c - 1u), bx, tb, &d_n, d_box)
             : (real)0;
  for (uint j = 0; j < c; ++j) {
    real t[6];
    int face = 0;
    for (int q = 0; q < 3; ++q) {
      const real v = pb[(size_t)ids[j] * 3u + q];
      t[q] = v == tb[q] ? lo2[q] : tb[q];
      t[3 + q] = v == tb[3 + q] ? hi2[q] : tb[3 + q];
      face |= v == tb[q] || v == tb[3 + q];
    }
    const real rest =
        !face || c < 2u
            ? inside
            : leaf_term_v(term, ct, ci, radius, a, b0, b1, b2, b3, b4, scale, (real)(c - 1u), bx, t, &d_n, d_box);
    out[j] = g * (all - rest);
  }
}

// A point's own count term plus its entries in the three children it went to (the children's
// lists keep the parent's order, left part first: see propagate_forward).
__kernel void point_marginal_backward(const uint N, const uint M, const uint S, __global const real* points,
                                      __global const uint* list, __global const uint* first, __global const uint* count,
                                      __global const real* split, __global const real* grad_count,
                                      __global const uint* child_first, __global const real* child_marginal,
                                      __global real* marginal) {
  const uint bn = get_global_id(0), b = bn / N, n = bn % N;
  const uint c = count[bn];
  __global const uint* ids = list + (size_t)b * S + first[bn];
  __global real* out = marginal + (size_t)b * S + first[bn];
  __global const real* cm = child_marginal + (size_t)b * 3u * S;
  const real g = grad_count[bn];
  // The next entry of each child per axis; the sum in the order g, then axes 0, 1, 2.
  uint kl[3], kr[3];
  real s[3];
  for (uint a = 0; a < 3u; ++a) {
    const uint cl = b * 6u * N + child_index(n, a, 0u);
    kl[a] = child_first[cl];
    kr[a] = child_first[cl + 1u];
    s[a] = split[bn * 3u + a];
  }
  __global const real* pb = points + (size_t)b * M * 3u;
  for (uint j = 0; j < c; ++j) {
    __global const real* p = pb + (size_t)ids[j] * 3u;
    real v = g;
    for (uint a = 0; a < 3u; ++a) {
      const uint left = p[a] < s[a] ? 1u : 0u;
      v += cm[left ? kl[a] : kr[a]];
      kl[a] += left;
      kr[a] += 1u - left;
    }
    out[j] = v;
  }
}

inline real bound_penalty_grad(real x, real delta) {
  // Eq. 9: Huber(x) below 0, Huber(1 - x) above 1; dHuber(v) = v inside delta, else delta sign(v).
  if (x < (real)0) return fabs(x) <= delta ? x : -delta;
  if (x > (real)1) {
    real v = (real)1 - x;
    return -(fabs(v) <= delta ? v : -delta);
  }
  return (real)0;
}

// The marginal count gradient (§5.3, our form) of a split at s with two non-empty children (their
// lists at cids[fl..fl+nl_all), cids[fr..fr+nr_all) with the points' marginal costs cm): the cost's
// change as the nearest point of either child crosses s, (mean marginal left - right) times the
// crossing density rho, added to g and returned (one expression, so the compiler fuses the
// multiply-add as it did when this was inline in split_backward: trained parameters unchanged to
// the bit). host/ref/neural_ref.cpp count_gradient_marginal is the same gradient.
inline real count_gradient_marginal(const real g, const real s, const real count_eps, __global const real* pa,
                                    __global const uint* cids, __global const real* cm, const uint fl,
                                    const uint nl_all, const uint fr, const uint nr_all) {
  // One pass per child: the extreme coordinate and the marginals of the points at it, summed in
  // list order (restarted at each new extreme: the same sum as a second pass would give).
  real xl = -INFINITY, xr = INFINITY, ml = (real)0, mr = (real)0, nl = (real)0, nr = (real)0;
  for (uint j = 0; j < nl_all; ++j) {
    const real p = pa[(size_t)cids[fl + j] * 3u];
    if (p > xl) xl = p, ml = (real)0, nl = (real)0;
    if (p == xl) ml += cm[fl + j], nl += (real)1;
  }
  for (uint j = 0; j < nr_all; ++j) {
    const real p = pa[(size_t)cids[fr + j] * 3u];
    if (p < xr) xr = p, mr = (real)0, nr = (real)0;
    if (p == xr) mr += cm[fr + j], nr += (real)1;
  }
  const real rho = (real)0.5 * (nr / (xr - s + count_eps) + nl / (s - xl + count_eps));
  return g + (ml / nl - mr / nr) * rho;
}

// The measure weights m(child) / m(node) of one axis's children cl, cl + 1 with dL/d(option) ga:
// their numerators to the children's boxes (+= : the children's own terms are already there), the
// denominator to the node's (gbox, with gmp = dm/dbox of the node).
inline void measure_weight_backward(const int kind, const real radius, const real mp, const real* gmp, const real ga,
                                    __global const real* child_box, __global const real* child_cost, const uint cl,
                                    __global real* child_grad_box, real* gbox) {
  const uint cr = cl + 1u;
  real lb[6], rb[6], gl[6], gr[6];
  for (int q = 0; q < 6; ++q) lb[q] = child_box[cl * 6u + q], rb[q] = child_box[cr * 6u + q];
  const real ml = node_measure_p(kind, radius, lb), mr = node_measure_p(kind, radius, rb);
  node_measure_grad(kind, radius, lb, gl);
  node_measure_grad(kind, radius, rb, gr);
  const real dml = ga * child_cost[cl] / mp, dmr = ga * child_cost[cr] / mp;
  const real dmp = -ga * (ml * child_cost[cl] + mr * child_cost[cr]) / (mp * mp);
  for (int q = 0; q < 6; ++q) {
    child_grad_box[cl * 6u + q] += dml * gl[q];
    child_grad_box[cr * 6u + q] += dmr * gr[q];
    gbox[q] += dmp * gmp[q];
  }
}

__kernel void split_backward(const uint N, const uint M, const uint S, const int kind, const real radius,
                             const uint count_gradient, const real count_eps, const real penalty_scale,
                             const real huber_delta, __global const real* points, __global const uint* list,
                             __global const uint* first, __global const uint* count, __global const real* box,
                             __global const real* tight, __global const real* split, __global const real* lambda,
                             __global const uchar* clamped, __global const real* lambda_local,
                             __global const real* surface, __global const real* weight,
                             __global const real* grad_cost, __global const real* child_box, __global const real* child_cost,
                             __global const real* child_grad_count, __global const uint* child_list,
                             __global const uint* child_first, __global const uint* child_count,
                             __global const real* child_marginal, __global real* child_grad_box,
                             __global real* grad_box, __global real* grad_split, __global real* grad_lambda_local) {
  const uint bn = get_global_id(0), b = bn / N, n = bn % N;
  real gbox[6] = {0, 0, 0, 0, 0, 0};
  const uint c = count[bn];
  if (c == 0u) {
    for (int q = 0; q < 6; ++q) grad_box[bn * 6u + q] = (real)0;
    for (uint a = 0; a < 3u; ++a) grad_split[bn * 3u + a] = grad_lambda_local[bn * 3u + a] = (real)0;
    return;
  }
  real pb[6], gmp[6];
  for (int q = 0; q < 6; ++q) pb[q] = box[bn * 6u + q];
  const real G = grad_cost[bn];
  const real mp = node_measure_p(kind, radius, pb);
  node_measure_grad(kind, radius, pb, gmp);
  __global const uint* ids = list + (size_t)b * S + first[bn];
  for (uint a = 0; a < 3u; ++a) {
    const uint i = bn * 3u + a;
    const uint cl = b * 6u * N + child_index(n, a, 0u), cr = cl + 1u;
    const real ga = weight[bn * 4u + 1u + a] * G;
    // Surface weights do not depend on the boxes: their derivatives in b are added below.
    if (kind != NKD_COST_SURFACE && mp > NKD_SAFE_EPS && ga != (real)0)
      measure_weight_backward(kind, radius, mp, gmp, ga, child_box, child_cost, cl, child_grad_box, gbox);
    // The children's boxes are ours except the split face, which is b.
    real gb = (real)0;
    for (uint q = 0; q < 6u; ++q) {
      if (q == 3u + a)
        gb += child_grad_box[cl * 6u + q];
      else
        gbox[q] += child_grad_box[cl * 6u + q];
      if (q == a)
        gb += child_grad_box[cr * 6u + q];
      else
        gbox[q] += child_grad_box[cr * 6u + q];
    }
    // Replacement count gradient (§5.3): distance to the nearest coordinate that changes a count.
    const real s = split[i];
    if (count_gradient == NKD_COUNT_GRADIENT_MARGINAL && child_count[cl] && child_count[cr]) {
      gb = count_gradient_marginal(gb, s, count_eps, points + (size_t)b * M * 3u + a, child_list + (size_t)b * 3u * S,
                                   child_marginal + (size_t)b * 3u * S, child_first[cl], child_count[cl],
                                   child_first[cr], child_count[cr]);
    } else if (count_gradient != NKD_COUNT_GRADIENT_NONE) {
      // The paper's form; also the marginal one's when a child is empty (one side only).
      real dl, dr;
      count_gradient_paper(s, count_eps, points + (size_t)b * M * 3u + a, ids, c, &dl, &dr);
      gb += child_grad_count[cl] * dl + child_grad_count[cr] * dr;
    }
    // The surface weights' replacement derivatives (surface_weight_forward), with the counts'.
    if (kind == NKD_COST_SURFACE && count_gradient != NKD_COUNT_GRADIENT_NONE) {
      __global const real* sw = surface + (size_t)bn * 12u + 4u * a;
      gb += ga * (child_cost[cl] * sw[2] + child_cost[cr] * sw[3]);
    }
    if (clamped[i]) gb = (real)0;  // an offset outside its node gets no cost gradient
    grad_split[i] = gb;
    const real lam = lambda[i];
    gbox[a] += gb * ((real)1 - lam);
    gbox[3u + a] += gb * lam;
    const real text = tight[bn * 6u + 3u + a] - tight[bn * 6u + a];
    grad_lambda_local[i] = gb * text + penalty_scale * bound_penalty_grad(lambda_local[i], huber_delta);
  }
  for (int q = 0; q < 6; ++q) grad_box[bn * 6u + q] = gbox[q];
}
